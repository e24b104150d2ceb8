"""Changes of the empty table that stay: an object put down and left, one taken away, a stain.

The room model (``room_model``) follows the light; what differs from the light-corrected
background in a few places only is no light, and is left out of its fit. Most such differences
pass (the puck moved by the arm, a hand, a person's sleeve, a shadow); some stay, and would then
count as a change for the rest of the run (the scene-change test would see a hand in view for
ever). A reduced pixel (``room_model.REDUCTION``) is taken into the background once it has
differed from it, steadily (within ``STEADY_LEVELS`` of itself from view to view), for at least
``LASTING_VIEWS`` views and ``LASTING_S`` seconds of frames: far longer than a person holds the
puck still in a demonstration. The caller keeps the puck's place out of it (the puck stays put
between moves for as long as the policy thinks).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["LASTING_S", "LASTING_VIEWS", "STEADY_LEVELS", "LastingChange"]

LASTING_VIEWS = 10  # views a change must be seen steady in to be taken into the background
LASTING_S = 10.0  # ... and seconds of frames (by their stamps), where frames are stamped
STEADY_LEVELS = 6  # grey levels a reduced pixel may vary by from view to view and still be steady


class LastingChange:
    """Tracks, per reduced pixel (``size``: width, height), how long a difference has stayed."""

    def __init__(self, size: tuple[int, int]) -> None:
        self.size = size
        self._views = np.zeros((size[1], size[0]), np.int32)
        self._since = np.zeros((size[1], size[0]), np.float64)
        self._previous: np.ndarray | None = None

    def lasting(self, small: np.ndarray, differs: np.ndarray, stamp: float | None) -> np.ndarray | None:
        """The reduced pixels (H x W bool) whose difference ``differs`` now has lasted long enough,
        with ``small`` the reduced view (H x W x 3 uint8) stamped ``stamp``; None where none has."""
        previous, self._previous = self._previous, small
        if previous is None:
            return None
        moved = cv2.absdiff(small, previous)
        steady = differs & (np.maximum(np.maximum(moved[..., 0], moved[..., 1]), moved[..., 2]) <= STEADY_LEVELS)
        started = steady & (self._views == 0)
        self._views = np.where(steady, self._views + 1, 0)
        if stamp is not None:
            self._since[started] = stamp
        ready = self._views >= LASTING_VIEWS
        if stamp is not None:
            ready &= (stamp - self._since) >= LASTING_S
        if not ready.any():
            return None
        self._views[ready] = 0
        return ready
