"""What differs in a camera's frame from the empty scene, and from the frame before it.

A person demonstrating at the table is seen by the camera alone: their hand is in view while it
holds the puck, and out of view once drawn back. Both are told by difference, measured as the
puck locator measures it (``background_difference``): frame and reference box-filtered 3 x 3,
the colour difference summed over the channels, a pixel changed where it exceeds
``min_contrast`` of the background's own brightness there (a dimmer or brighter room scales both;
a speckled table's speckle is in the background too), at least a few grey levels, and at least
``NOISE_MARGIN`` times the camera's noise as the frame shows it. The whole frame is searched, not
only the table: an arm reaching in crosses the image's edge.

* ``changed_px(image)``: the pixels that differ from the empty scene (the calibration's background,
  or the room as it is now: ``use_background``).
  The puck alone changes about a puck's area; a hand and arm in view many times that.
* ``moved_px(before, after)``: the pixels that differ between two frames; none (or a camera's
  noise, which the threshold holds back) while the scene is still.
* ``hand_in_view(image)``: more changed than ``hand_min_px`` (default: three pucks' areas), so a
  puck, however placed, never counts as a hand.

Nothing here knows a simulator: an image, the background and a threshold are all it uses.
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.calibration.perception.background_difference import (
    NoiseProbe, box_filtered, changed, channel_sum, check_min_contrast, contrast_threshold)

__all__ = ["HAND_PUCKS", "SceneChange"]

HAND_PUCKS = 3.0  # a hand in view changes more than this many pucks' areas


class SceneChange:
    """Differences from ``background`` (H x W x 3 uint8, the empty scene as the frames show it)."""

    def __init__(self, background: np.ndarray, hand_min_px: float, *, min_contrast: float = 0.09) -> None:
        _check(background, None, "background")
        check_min_contrast(min_contrast)
        if not hand_min_px > 0:
            raise ValueError(f"hand_min_px must be positive, got {hand_min_px!r}")
        self.shape = background.shape
        self.hand_min_px = float(hand_min_px)
        self._min_contrast = float(min_contrast)
        self.use_background(background)

    def use_background(self, background: np.ndarray) -> None:
        """Compare the frames from now on with ``background`` (the empty scene as it is now,
        ``lfp_baxter.calibration.perception.room_model``)."""
        _check(background, self.shape, "background")
        self._background = box_filtered(background)
        self._threshold = contrast_threshold(channel_sum(self._background), self._min_contrast)
        self._noise = NoiseProbe(background)  # over the whole frame, as the search

    def changed(self, image: np.ndarray) -> np.ndarray:
        """The pixels of ``image`` that differ from the empty scene (H x W bool)."""
        _check(image, self.shape, "image")
        return self._differs(box_filtered(image), self._background, self._noise.floor(image))

    def changed_px(self, image: np.ndarray) -> int:
        return int(np.count_nonzero(self.changed(image)))

    def hand_in_view(self, image: np.ndarray) -> bool:
        return self.changed_px(image) > self.hand_min_px

    def moved_px(self, before: np.ndarray, after: np.ndarray) -> int:
        """The pixels that differ between two frames of this camera (0 while the scene is still)."""
        _check(before, self.shape, "before")
        _check(after, self.shape, "after")
        # Two noisy frames differ by sqrt(2) times one frame's noise from a clean reference.
        floor = np.sqrt(2.0) * max(self._noise.floor(before), self._noise.floor(after))
        return int(np.count_nonzero(self._differs(box_filtered(after), box_filtered(before), floor)))

    def noise_sigma(self, image: np.ndarray) -> float:
        """The camera noise's sigma (grey levels) in ``image``'s difference from the background:
        1.48 x the median absolute difference over an even spread of pixels (a hand covers too
        few of them to move the median)."""
        return self._noise.sigma(image)

    def _differs(self, a: np.ndarray, b: np.ndarray, floor: float) -> np.ndarray:
        return changed(a, b, self._threshold, floor) > 0


def _check(image, shape, name: str) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must be an H x W x 3 uint8 RGB image, got {getattr(image, 'shape', type(image).__name__)}")
    if shape is not None and image.shape != shape:
        raise ValueError(f"{name} is {image.shape[1]} x {image.shape[0]}, the background {shape[1]} x {shape[0]}")
