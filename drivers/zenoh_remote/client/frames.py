"""Telling the camera's frame of now from an old one: the client's check of every frame a bridge
serves (docs/zenoh_protocol.md §5 frame; ``StaleFrameError``)."""

from __future__ import annotations

import hashlib
from collections import deque

import numpy as np

from lfp_baxter.core.errors import StaleFrameError
from lfp_baxter.core.types import JointState

__all__ = ["FRAMES_REMEMBERED", "MOVED_ARM_RAD", "FramesSeen"]

FRAMES_REMEMBERED = 16  # the newest frames' images (digests) checked against a frame given again
MOVED_ARM_RAD = 0.01  # an arm joint this far from where it was when an image was taken: not an image of now


class FramesSeen:
    """The newest frames fetched: their image's digest, their stamp and the arm's joints then."""

    def __init__(self, arm_joint_names: tuple[str, ...]) -> None:
        self.arm_joint_names = arm_joint_names
        self._seen: deque[tuple[bytes, float, np.ndarray]] = deque(maxlen=FRAMES_REMEMBERED)

    def clear(self) -> None:
        """Forget them (a bridge that restarted starts its clock, and its frames, again)."""
        self._seen.clear()

    def check_new(self, image: np.ndarray, stamp: float, state: JointState) -> None:
        """StaleFrameError for a frame that is not the camera's now: stamped before the frame
        fetched before it, or an image fetched before (the same bytes, another stamp) while an arm
        joint stood more than MOVED_ARM_RAD from where it is now: an old frame re-stamped. (The same bytes
        with the arm where it was are no proof: a simulation renders a puck carried away and put
        back exactly where it was to the same image.)"""
        digest = hashlib.blake2b(np.ascontiguousarray(image).data, digest_size=16).digest()
        index = {name: i for i, name in enumerate(state.names)}
        arm = state.position[[index[name] for name in self.arm_joint_names if name in index]]
        seen = self._seen
        if seen and stamp < seen[-1][1]:
            raise StaleFrameError(f"the camera frame is stamped {stamp:.3f} s, before the frame before it "
                                  f"({seen[-1][1]:.3f} s): the bridge's frame stamps went backwards")
        if any(old_digest == digest and old_stamp == stamp for old_digest, old_stamp, _ in seen):
            return  # the very frame given again (no newer one yet): the state read with it may lag
        for old_digest, old_stamp, old_arm in seen:
            if old_digest != digest:
                continue
            moved = float(np.abs(arm - old_arm).max(initial=0.0)) if old_arm.shape == arm.shape else np.inf
            if moved > MOVED_ARM_RAD:
                raise StaleFrameError(f"the camera frame stamped {stamp:.3f} s is the image already given at "
                                      f"{old_stamp:.3f} s, when the arm stood {moved:.3f} rad (its farthest joint) "
                                      "from where it stands now: the bridge serves an old image re-stamped")
        seen.append((digest, stamp, arm))
