"""``lfp calibrate``: the overhead camera's pose from one capture of the empty grid.

Intrinsics come from, in order: ``--camera-info`` (a ROS camera_info YAML), ``--intrinsics-images``
(a folder of views of the grid from several tilts, calibrated here with OpenCV), else the
workspace config's nominal camera. The driver moves the arm clear and captures the empty scene;
the grid's crossings give the pose; the calibration folder is written whole (see
``lfp_baxter.calibration.camera.camera_calibration``) and the fit is reported.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_calibration import FILES, calibrate_camera
from lfp_baxter.calibration.camera.camera_info import CameraInfo, read_camera_info
from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.calibration.camera.intrinsics import calibrate_intrinsics
from lfp_baxter.core.output_folder import OutputLayout, check_output_folder
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace

# The calibration replaces its folder whole: anything there but a calibration's own files would be lost.
CALIBRATION_OUTPUT = OutputLayout("lfp calibrate", ("*",), lambda path: path.name in FILES)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def read_views(folder: Path) -> list[np.ndarray]:
    """The RGB images in ``folder``, by name; a file that is not an image is named in the error."""
    if not folder.is_dir():
        raise ValueError(f"--intrinsics-images: {folder} is not a folder")
    views = []
    for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"--intrinsics-images: {path} is not a readable image")
        views.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    return views


def _intrinsics(args, workspace) -> tuple[CameraInfo, str]:
    if args.camera_info is not None:
        return read_camera_info(args.camera_info), str(args.camera_info)
    if args.intrinsics_images is not None:
        fit = calibrate_intrinsics(read_views(args.intrinsics_images), workspace)
        print(f"calibrate: intrinsics from {fit.views} views, reprojection RMS {fit.reprojection_rms_px:.3f} px; "
              f"fx {fit.info.K[0, 0]:.1f} fy {fit.info.K[1, 1]:.1f} cx {fit.info.K[0, 2]:.1f} cy {fit.info.K[1, 2]:.1f}")
        return fit.info, f"{fit.views} views in {args.intrinsics_images}"
    info, _ = workspace_camera(workspace.camera)
    return info, f"the nominal camera of {args.workspace}"


def _ask_the_operator(what: str) -> None:
    """A real robot's calibration needs a person at the table: say what to do, wait for Enter."""
    try:
        input(f"calibrate: {what} [Enter] ")
    except EOFError:
        raise SystemExit("lfp calibrate: error: the robot needs an operator at the table "
                         f"({what}), but there is no terminal to ask on") from None


def run_calibrate(args, open_driver) -> int:
    """``open_driver(spec, operator=...)``: a configured driver for ``args.driver`` (the caller
    composes the backends; calibration knows none of them)."""
    check_output_folder(args.out, CALIBRATION_OUTPUT)  # before the operator is asked to clear the table
    with open_driver(args.driver, operator=_ask_the_operator) as driver:
        # The table is the one given, else the robot's own (its robot.toml's workspace, known once
        # connected: an SO-101's table is not Baxter's).
        args.workspace = args.workspace or getattr(driver, "workspace_file", DEFAULT_WORKSPACE_FILE)
        workspace = load_workspace(args.workspace)
        info, source = _intrinsics(args, workspace)
        scene = driver.capture_empty_scene()  # a real robot's bridge asks the operator to clear the table
    if scene.grid_image.shape[:2] != (info.height, info.width):
        raise ValueError(f"the camera gives {scene.grid_image.shape[1]} x {scene.grid_image.shape[0]} images, "
                         f"the intrinsics ({source}) are for {info.width} x {info.height}")
    calibration = calibrate_camera(scene.grid_image, scene.background, info, workspace)
    print(f"calibrate: pose from {calibration.points} grid crossings, reprojection RMS "
          f"{calibration.reprojection_rms_px:.3f} px, max {calibration.reprojection_max_px:.3f} px "
          f"(intrinsics: {source})")
    print(f"calibrate: camera at {np.round(calibration.pose.position, 4).tolist()} m in the base frame; grid corners "
          f"{np.round(calibration.grid_corners_px(workspace), 1).tolist()} px")
    if calibration.reprojection_rms_px > args.max_rms:
        print(f"lfp calibrate: error: the pose fits the grid to {calibration.reprojection_rms_px:.2f} px RMS, more "
              f"than --max-rms {args.max_rms} px; check that the whole grid is in view, flat and unobstructed, and "
              "that the intrinsics are right. Nothing written.", file=sys.stderr)
        return 1
    calibration.save(args.out)
    print(f"calibrate: wrote {args.out}")
    return 0
