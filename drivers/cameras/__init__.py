"""Cameras a robot's frames can come from instead of its own (a USB camera over a real table, a
video file): the camera classes, ``open_camera(spec)`` and ``CameraOverride(hardware, camera)``."""

from lfp_baxter.drivers.cameras.camera import Camera, CameraImage
from lfp_baxter.drivers.cameras.camera_override import CameraOverride
from lfp_baxter.drivers.cameras.registry import CameraSpec, open_camera, parse_camera_spec

__all__ = ["Camera", "CameraImage", "CameraOverride", "CameraSpec", "open_camera", "parse_camera_spec"]
