"""The stand-in's camera: the sim's overhead camera as a ``lfp_baxter.drivers.cameras.Camera``.

In-process, over the same ``MujocoHardware`` the servos' plant moves: each ``read_latest``
renders the scene as it is now (``MujocoHardware.camera_frame``: an unchanged scene gives its
last render again), stamped when asked. A real deployment has a USB camera over the table
instead (``OpenCvCamera``, ``--camera usb:N``), which knows nothing of the sim.
"""

from __future__ import annotations

import itertools
import time

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.cameras.camera import Camera, CameraImage
from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware

__all__ = ["SimCamera"]


class SimCamera(Camera):
    """Frames of ``sim``'s camera (an opened ``MujocoHardware``)."""

    def __init__(self, sim: MujocoHardware) -> None:
        self.sim = sim
        self._sequence = itertools.count()
        self._closed = False

    def read_latest(self, max_age_ms: float) -> CameraImage:
        if self._closed or self.sim.scene is None:
            raise DriverError("the stand-in's camera is closed")
        captured = time.monotonic()  # the scene as it is now: what the render shows
        frame = self.sim.camera_frame()
        return CameraImage(frame.image, captured, next(self._sequence))

    def close(self) -> None:
        self._closed = True

    def describe(self) -> dict:
        return {"source": "so101 stand-in (the sim's camera)", "robot": self.sim.robot.name}
