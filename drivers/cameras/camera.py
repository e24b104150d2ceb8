"""A camera the robot's frames can come from instead of its own: what every camera class offers.

``read_latest(max_age_ms)`` gives the newest frame, or raises ``lfp_baxter.core.errors.StaleFrameError`` when
that frame is older than the caller accepts: never old data passed off as new. Frames are RGB,
H x W x 3 uint8, stamped with the time they were captured on ``time.monotonic()``'s clock, so a
frame's age is known (whoever pairs them with a robot's state maps that onto the robot's clock:
``camera_override``).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "CameraImage"]


@dataclass(frozen=True)
class CameraImage:
    """One frame: RGB, the monotonic time it was captured, and its number (from 0)."""

    image: np.ndarray
    captured: float
    sequence: int

    def age_s(self, now: float | None = None) -> float:
        """Seconds since it was captured (at ``now``, ``time.monotonic()``'s clock; default: now)."""
        return (time.monotonic() if now is None else now) - self.captured


class Camera(ABC):
    """A source of frames grabbed in the background; a context manager (``close`` on exit)."""

    @abstractmethod
    def read_latest(self, max_age_ms: float) -> CameraImage:
        """The newest frame; ``StaleFrameError`` if it was captured more than ``max_age_ms`` ago
        (or none has come yet), ``DriverError`` if the camera has failed."""

    @abstractmethod
    def close(self) -> None:
        """Stop grabbing and release the device; never raises."""

    @abstractmethod
    def describe(self) -> dict:
        """What the camera is (for the data it produces)."""

    def __enter__(self) -> Camera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
