"""The camera's calibration a grid driver starts with: the one it is given, else one made from
the hardware's empty scene, else none."""

from __future__ import annotations

from pathlib import Path

from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration, calibrate_camera
from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.hardware import Hardware

__all__ = ["start_calibration"]


def start_calibration(hardware: Hardware, workspace, calibration_dir: Path | None) -> CameraCalibration | None:
    """The calibration in ``calibration_dir``; else one made now from the hardware's empty
    scene; else (hardware that cannot clear its table) None: the driver connects, so that
    ``lfp calibrate`` can capture the empty scene with an operator, and refuses to look."""
    cam = workspace.camera
    if calibration_dir is not None:
        calibration = CameraCalibration.load(calibration_dir)
        if (calibration.info.width, calibration.info.height) != (cam.width, cam.height):
            raise DriverError(f"the calibration in {calibration_dir} is for a "
                              f"{calibration.info.width} x {calibration.info.height} camera, "
                              f"this one is {cam.width} x {cam.height}")
        return calibration
    if not hardware.serves("empty_scene"):
        return None
    scene = hardware.empty_scene()
    info, _ = workspace_camera(cam)
    return calibrate_camera(scene.grid_image, scene.background, info, workspace)
