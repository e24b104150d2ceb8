"""What differs in a camera's frame from the empty scene, and from the frame before it.

A person demonstrating at the table is seen by the camera alone: their hand is in view while it
holds the puck, and out of view once drawn back. Both are told by difference, measured as the
puck locator measures it (``lfp_baxter.calibration.perception.puck_locator``): frame and reference box-filtered 3 x 3,
the colour difference summed over the channels, a pixel changed where it exceeds
``min_contrast`` of the background's own brightness there (a dimmer or brighter room scales both;
a speckled table's speckle is in the background too), at least a few grey levels, and at least
``NOISE_MARGIN`` times the camera's noise as the frame shows it. The whole frame is searched, not
only the table: an arm reaching in crosses the image's edge.

* ``changed_px(image)``: the pixels that differ from the empty scene (the calibration's background).
  The puck alone changes about a puck's area; a hand and arm in view many times that.
* ``moved_px(before, after)``: the pixels that differ between two frames; none (or a camera's
  noise, which the threshold holds back) while the scene is still.
* ``hand_in_view(image)``: more changed than ``hand_min_px`` (default: three pucks' areas), so a
  puck, however placed, never counts as a hand.

Nothing here knows a simulator: an image, the background and a threshold are all it uses.
"""

from __future__ import annotations

import cv2
import numpy as np

from lfp_baxter.calibration.perception.puck_locator import NOISE_MARGIN

__all__ = ["HAND_PUCKS", "SceneChange"]

HAND_PUCKS = 3.0  # a hand in view changes more than this many pucks' areas
_MIN_LEVELS = 8  # summed grey levels: the least difference that counts, however dark the background
_NOISE_SAMPLES = 20000  # pixels the noise is measured on (evenly spread)


class SceneChange:
    """Differences from ``background`` (H x W x 3 uint8, the empty scene as the frames show it)."""

    def __init__(self, background: np.ndarray, hand_min_px: float, *, min_contrast: float = 0.09) -> None:
        _check(background, None, "background")
        if not 0.0 < min_contrast < 1.0:
            raise ValueError(f"min_contrast must lie in (0, 1) (a share of the background), got {min_contrast!r}")
        if not hand_min_px > 0:
            raise ValueError(f"hand_min_px must be positive, got {hand_min_px!r}")
        self.shape = background.shape
        self.hand_min_px = float(hand_min_px)
        self._background = cv2.blur(background, (3, 3))
        level = self._background.sum(axis=2, dtype=np.float32)
        self._threshold = np.clip(np.ceil(np.maximum(level * min_contrast, _MIN_LEVELS)), 0, 254).astype(np.uint8)
        flat = background.reshape(-1, 3)
        self._noise_pixels = np.linspace(0, len(flat) - 1, min(_NOISE_SAMPLES, len(flat))).astype(int)
        self._noise_background = flat[self._noise_pixels].astype(np.int16)

    def changed(self, image: np.ndarray) -> np.ndarray:
        """The pixels of ``image`` that differ from the empty scene (H x W bool)."""
        _check(image, self.shape, "image")
        return self._differs(cv2.blur(image, (3, 3)), self._background, self._floor(image))

    def changed_px(self, image: np.ndarray) -> int:
        return int(np.count_nonzero(self.changed(image)))

    def hand_in_view(self, image: np.ndarray) -> bool:
        return self.changed_px(image) > self.hand_min_px

    def moved_px(self, before: np.ndarray, after: np.ndarray) -> int:
        """The pixels that differ between two frames of this camera (0 while the scene is still)."""
        _check(before, self.shape, "before")
        _check(after, self.shape, "after")
        # Two noisy frames differ by sqrt(2) times one frame's noise from a clean reference.
        floor = np.sqrt(2.0) * max(self._floor(before), self._floor(after))
        return int(np.count_nonzero(self._differs(cv2.blur(after, (3, 3)), cv2.blur(before, (3, 3)), floor)))

    def noise_sigma(self, image: np.ndarray) -> float:
        """The camera noise's sigma (grey levels) in ``image``'s difference from the background:
        1.48 x the median absolute difference over an even spread of pixels (a hand covers too
        few of them to move the median)."""
        seen = image.reshape(-1, 3)[self._noise_pixels].astype(np.int16)
        return 1.4826 * float(np.median(np.abs(seen - self._noise_background)))

    def _floor(self, image: np.ndarray) -> float:
        return NOISE_MARGIN * self.noise_sigma(image)

    def _differs(self, a: np.ndarray, b: np.ndarray, floor: float) -> np.ndarray:
        red, green, blue = cv2.split(cv2.absdiff(a, b))
        total = cv2.add(cv2.add(red, green), blue)  # summed over the channels, saturating at 255
        threshold = self._threshold
        if floor > _MIN_LEVELS:  # a noisy camera: its noise alone must not count
            threshold = cv2.max(threshold, min(int(np.ceil(floor)), 254))
        return total > threshold


def _check(image, shape, name: str) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must be an H x W x 3 uint8 RGB image, got {getattr(image, 'shape', type(image).__name__)}")
    if shape is not None and image.shape != shape:
        raise ValueError(f"{name} is {image.shape[1]} x {image.shape[0]}, the background {shape[1]} x {shape[0]}")
