"""Any ``Hardware`` with its camera replaced: the frames come from another camera.

``CameraOverride(hardware, camera)`` is a ``lfp_baxter.drivers.hardware.Hardware`` whose ``camera_frame()``
is the newest frame of ``camera`` (a ``lfp_baxter.drivers.cameras.Camera``: a USB camera over a real table, a
video file), stamped on the hardware's clock and paired with the hardware's joint state as it is
read with it; everything else (joints, trajectories, gripper, stop, faults) is the wrapped
hardware's. So ``GridArmDriver(CameraOverride(hw, cam))`` is a robot that sees through ``cam``, and
``Bridge(CameraOverride(hw, cam))`` serves it over Zenoh.

* **Stamps.** A frame captured ``a`` seconds ago (on the monotonic clock) is stamped
  ``hardware.clock() - a``: the moment it was captured, on the robot's clock.
* **Stale frames** are refused, not served: a frame older than ``max_age_ms`` raises
  ``StaleFrameError`` (a ``DriverError``).
* **Size.** Frames must be ``size`` (width, height; default: the workspace's camera,
  ``robots/workspace.toml``): a camera of another resolution is a ``DriverError`` saying so, unless
  it was opened to resize (``OpenCvCamera(size=...)``, ``open_camera("usb:0?resize=1")``).
* **No empty scene of its own.** The wrapped hardware's ``empty_scene`` (a simulation's render) is
  not what this camera sees, so it is not offered: the empty scene is captured through this camera
  with an operator (``lfp calibrate``), as on a real robot. Other optional queries (``reset_puck``)
  are the hardware's.
"""

from __future__ import annotations

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.cameras.camera import Camera
from lfp_baxter.drivers.cameras.registry import open_camera
from lfp_baxter.drivers.hardware import CameraFrame, Hardware
from lfp_baxter.robots.workspace import load_workspace

__all__ = ["DEFAULT_MAX_AGE_MS", "CameraOverride", "with_camera"]

DEFAULT_MAX_AGE_MS = 500.0  # the protocol's frame age limit (lfp_baxter.drivers.zenoh_remote.conformance)
_NOT_OFFERED = frozenset({"empty_scene"})


class CameraOverride(Hardware):
    def __init__(self, hardware: Hardware, camera: Camera, size: tuple[int, int] | None = None,
                 max_age_ms: float = DEFAULT_MAX_AGE_MS) -> None:
        if not isinstance(hardware, Hardware):
            raise TypeError(f"hardware must be a lfp_baxter.drivers.hardware.Hardware, got {type(hardware).__name__}")
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a lfp_baxter.drivers.cameras.Camera, got {type(camera).__name__}")
        if size is None:
            cam = load_workspace().camera
            size = (cam.width, cam.height)
        self.hardware, self.camera = hardware, camera
        self.size = (int(size[0]), int(size[1]))
        self.max_age_ms = float(max_age_ms)
        self.start_tolerance_rad = hardware.start_tolerance_rad

    # -- the camera ------------------------------------------------------------------------------
    def camera_frame(self) -> CameraFrame:
        latest = self.camera.read_latest(self.max_age_ms)
        height, width = latest.image.shape[:2]
        if (width, height) != self.size:
            raise DriverError(f"the camera ({self.camera.describe().get('source')}) gives {width} x {height} frames, "
                              f"the workspace's camera is {self.size[0]} x {self.size[1]}: open it to resize "
                              f"(e.g. usb:0?resize=1) or set its resolution")
        joint_state = self.hardware.joint_state()
        age = latest.age_s()
        # A clock that starts at 0 (a simulation's) cannot go back before it.
        return CameraFrame(latest.image, max(0.0, self.hardware.clock() - age), joint_state, key=None)

    # -- the rest is the hardware's --------------------------------------------------------------
    @property
    def robot(self):
        return self.hardware.robot

    @property
    def arm_joint_names(self):
        return self.hardware.arm_joint_names

    @property
    def limits(self):
        return self.hardware.limits

    @property
    def recorder(self):
        return self.hardware.recorder

    @recorder.setter
    def recorder(self, value) -> None:
        self.hardware.recorder = value

    def open(self) -> None:
        self.hardware.open()

    def close(self) -> None:
        try:
            self.camera.close()
        finally:
            self.hardware.close()

    def joint_state(self):
        return self.hardware.joint_state()

    def clock(self) -> float:
        return self.hardware.clock()

    def fault(self):
        return self.hardware.fault()

    def follow(self, trajectory, keep_going=None) -> bool:
        return self.hardware.follow(trajectory, keep_going)

    def gripper(self, command) -> bool:
        return self.hardware.gripper(command)

    def stop(self) -> None:
        self.hardware.stop()

    def pick_place(self, motion, keep_going=None):
        return self.hardware.pick_place(motion, keep_going)

    def settle(self) -> None:
        self.hardware.settle()

    def recover(self, rest_position=None) -> None:
        self.hardware.recover(rest_position)

    def robot_urdf(self):
        return self.hardware.robot_urdf()

    def arm_position(self):
        return self.hardware.arm_position()

    def describe(self) -> dict:
        return {**self.hardware.describe(), "camera_source": self.camera.describe()}

    def serves(self, name: str) -> bool:
        return name not in _NOT_OFFERED and self.hardware.serves(name)

    def __getattr__(self, name: str):
        # The optional queries (reset_puck, ...) and a simulation's hooks: the hardware's.
        if name in _NOT_OFFERED or name.startswith("__") or name in ("hardware", "camera"):
            raise AttributeError(name)
        return getattr(self.hardware, name)


def with_camera(hardware: Hardware, spec: str | None) -> Hardware:
    """``hardware`` seeing through the camera ``spec`` names (``usb:0``, ``video:PATH``; see
    ``lfp_baxter.drivers.cameras.registry``), or ``hardware`` itself where ``spec`` is None."""
    if spec is None:
        return hardware
    return CameraOverride(hardware, open_camera(spec))
