"""How a frame differs from a reference image of the same camera: the measure the puck locator
(``puck_locator``) and the scene-change test (``scene_change``) share.

Frame and reference are box-filtered 3 x 3 (a camera's pixel noise drops threefold, an edge stays
where it was: the filter is symmetric) and their colour difference is summed over the channels,
saturating at 255. A pixel has changed where that sum exceeds its threshold: ``min_contrast`` of
the reference's own brightness there (a dimmer or brighter room scales both), at least
``MIN_LEVELS`` grey levels (a reference near black), and, in a noisy frame, at least
``NOISE_MARGIN`` times the camera's noise as the frame shows it (``NoiseProbe``).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["MIN_LEVELS", "NOISE_MARGIN", "NoiseProbe", "box_filtered", "changed", "channel_sum", "check_min_contrast",
           "contrast_threshold"]

MIN_LEVELS = 8  # summed grey levels: the least difference that counts, however dark the background
NOISE_MARGIN = 3.0  # x the frame-background difference's sigma: the least difference that counts
NOISE_SAMPLES = 20000  # pixels the noise is measured on (evenly spread)
_MAD_TO_SIGMA = 1.4826  # a normal distribution's sigma per median absolute deviation


def box_filtered(image: np.ndarray) -> np.ndarray:
    """``image`` box-filtered 3 x 3, as every difference here compares it."""
    return cv2.blur(image, (3, 3))


def channel_sum(image: np.ndarray) -> np.ndarray:
    """Per pixel, ``image``'s channels summed (H x W float32): its brightness, 0..765 for uint8.
    (numpy's sum over a last axis of three is several times slower, and this is made at every
    change of the room's background.)"""
    return cv2.transform(image.astype(np.float32), np.ones((1, 3), np.float32))


def check_min_contrast(min_contrast: float) -> None:
    if not 0.0 < min_contrast < 1.0:
        raise ValueError(f"min_contrast must lie in (0, 1) (a share of the background), got {min_contrast!r}")


def contrast_threshold(level: np.ndarray, min_contrast: float) -> np.ndarray:
    """Per pixel, the summed channel difference above which it has changed (uint8, 8..254):
    ``min_contrast`` of the reference's brightness ``level`` (its channels summed, 0..765), at
    least ``MIN_LEVELS``."""
    return np.clip(np.ceil(np.maximum(level * min_contrast, MIN_LEVELS)), 0, 254).astype(np.uint8)


def changed(filtered: np.ndarray, reference: np.ndarray, threshold: np.ndarray, noise_floor: float) -> np.ndarray:
    """The pixels (uint8, 255 changed, 0 not) where the box-filtered ``filtered`` differs from the
    box-filtered ``reference`` by more than ``threshold``, or than ``noise_floor`` where that is higher."""
    red, green, blue = cv2.split(cv2.absdiff(filtered, reference))
    total = cv2.add(cv2.add(red, green), blue)  # summed over the channels, saturating at 255
    if noise_floor > MIN_LEVELS:  # a noisy camera: its noise alone must not count
        threshold = cv2.max(threshold, min(int(np.ceil(noise_floor)), 254))
    return cv2.compare(total, threshold, cv2.CMP_GT)


class NoiseProbe:
    """A camera's noise as a frame shows it, in its difference from ``background`` (H x W x 3
    uint8, unfiltered) over an even spread of at most ``NOISE_SAMPLES`` of ``pixels`` (flat
    indices; default every pixel): whatever lies in front of the background covers too few of
    them to move the median, and the background's own texture cancels."""

    def __init__(self, background: np.ndarray, pixels: np.ndarray | None = None) -> None:
        flat = background.reshape(-1, 3)
        candidates = np.arange(len(flat)) if pixels is None else pixels
        self._pixels = candidates[np.linspace(0, len(candidates) - 1, min(NOISE_SAMPLES, len(candidates))).astype(int)]
        self._background = flat[self._pixels].astype(np.int16)

    def sigma(self, image: np.ndarray) -> float:
        """The noise's sigma (grey levels) in ``image``'s difference from the background, the
        background's own noise included: 1.48 x the median absolute difference."""
        seen = image.reshape(-1, 3)[self._pixels].astype(np.int16)
        return _MAD_TO_SIGMA * float(np.median(np.abs(seen - self._background)))

    def floor(self, image: np.ndarray) -> float:
        """The least summed channel difference that counts in ``image`` for its noise alone."""
        return NOISE_MARGIN * self.sigma(image)
