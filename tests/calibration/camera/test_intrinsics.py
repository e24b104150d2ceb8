"""Calibrating the overhead camera's intrinsics from several sim views of the grid, against the
sim's true camera; and the same views warped as a camera with a known lens distortion sees them."""

import cv2
import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera import intrinsics
from lfp_baxter.calibration.camera.grid_detection import GridIntersections, detect_grid_intersections
from lfp_baxter.calibration.camera.intrinsics import (
    IntrinsicsError,
    calibrate_intrinsics,
    refine_crossings,
)
from lfp_baxter.robots.scene import build_scene
from lfp_baxter.robots.workspace import load_workspace

# Camera poses: (tilt from straight down in degrees, direction of the tilt (azimuth, degrees, from
# base +x towards +y), distance from the aim point in metres, roll about the optical axis in
# degrees, shift of camera and aim point in base x, y). The detector needs the grid's lines
# within about 3 degrees of the image axes, which bounds tilt and roll (see calibration/camera/intrinsics.py);
# each of these views is still detected, undistorted and distorted, 1 degree and 3 cm either way.
VIEWS = [
    (10, 0, 1.40, 0.0, (0.0, 0.0)),
    (10, 180, 1.45, 0.0, (0.02, 0.03)),
    (16, 90, 1.50, 0.0, (0.0, 0.02)),
    (15, 270, 1.50, 0.0, (-0.02, 0.0)),
    (10, 240, 1.40, 0.0, (-0.02, 0.02)),
    (11, 30, 1.45, 0.5, (0.0, -0.03)),
]
DISTORTION = np.array([-0.15, 0.05, 0.0, 0.0, 0.0])  # plumb_bob k1, k2, p1, p2, k3: a mild barrel


def _look_at(ws, tilt_deg, azimuth_deg, distance, roll_deg, shift_xy):
    """MuJoCo cam_pos and cam_quat of a camera aimed at the grid centre (+ shift), image up
    roughly base +x as on the real rig."""
    target = np.array([*(ws.grid_centre_xy + shift_xy), ws.table_top_z])
    tilt, azimuth = np.radians(tilt_deg), np.radians(azimuth_deg)
    back = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    z = back  # a MuJoCo camera looks along its -z, x right, y up
    x = np.cross(-z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    roll = np.radians(roll_deg)
    x, y = np.cos(roll) * x + np.sin(roll) * y, -np.sin(roll) * x + np.cos(roll) * y
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return target + distance * back, quat


def _true_crossings(ws, position, quat, distortion=None) -> np.ndarray:
    """Where the true camera (K of the workspace, at this pose) sees the crossings (N x 2)."""
    frame = np.zeros(9)
    mujoco.mju_quat2Mat(frame, quat)
    frame = frame.reshape(3, 3)
    base_from_optical = np.column_stack([frame[:, 0], -frame[:, 1], -frame[:, 2]])  # x right, y down
    rvec, _ = cv2.Rodrigues(base_from_optical.T)
    points, _ = cv2.projectPoints(ws.grid_line_intersections().reshape(-1, 3), rvec,
                                  -base_from_optical.T @ position, ws.camera.intrinsics, distortion)
    return points.reshape(-1, 2)


@pytest.fixture(scope="module")
def rig():
    """The views of VIEWS as the sim's ideal camera renders them, with their true poses."""
    ws = load_workspace()
    scene = build_scene(ws)
    model = scene.model
    model.vis.quality.offsamples = 4  # read when the render context is made: anti-aliased lines
    data = mujoco.MjData(model)
    data.qpos[scene.puck_qpos_adr:scene.puck_qpos_adr + 3] = (3.0, 3.0, -0.5)  # off the table
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[0] = 1  # table, grid, (puck): no robot, no human
    poses, images = [], []
    with mujoco.Renderer(model, ws.camera.height, ws.camera.width) as renderer:
        for view in VIEWS:
            position, quat = _look_at(ws, *view)
            model.cam_pos[scene.camera], model.cam_quat[scene.camera] = position, quat
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=scene.camera, scene_option=option)
            images.append(renderer.render().copy())
            poses.append((position, quat))
    return ws, images, poses


@pytest.fixture(scope="module")
def distorted(rig):
    """The same views as a camera with K and DISTORTION sees them.

    Each pixel of the distorted image looks along the ray that undistortPoints gives for it, and
    the ideal render shows that ray at K times it: remap the render there (bilinear)."""
    ws, images, _ = rig
    K, h, w = ws.camera.intrinsics, ws.camera.height, ws.camera.width
    pixels = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), axis=-1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pixels, K, DISTORTION, None, None, K,
                                (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10))
    # The map must invert the distortion exactly, or this test measures its own error.
    rays = np.concatenate([(ideal.reshape(-1, 2) - K[:2, 2]) / K[0, 0], np.ones((h * w, 1))], axis=1)
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, DISTORTION)
    assert np.abs(back - pixels).max() < 1e-6
    maps = ideal.reshape(h, w, 2).astype(np.float32)
    return [cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            for image in images]


def _distortion_error_px(info, K_true, true_distortion, pixels) -> float:
    """Largest difference between the fitted and the true distortion's displacement of the rays
    the true camera sees at ``pixels``: the distortion's error where it was observed (K's own
    error, which moves every ray, is left out)."""
    rays = cv2.undistortPoints(pixels.reshape(-1, 1, 2), K_true, true_distortion, None, None, None,
                               (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)).reshape(-1, 2)
    rays = np.column_stack([rays, np.ones(len(rays))])

    def shift(K, D):
        return cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)[0] - cv2.projectPoints(
            rays, np.zeros(3), np.zeros(3), K, None)[0]

    return float(np.abs(shift(info.K, info.D) - shift(K_true, true_distortion)).max())


def _assert_k_close(K, K_true):
    assert abs(K[0, 0] / K_true[0, 0] - 1) < 0.01 and abs(K[1, 1] / K_true[1, 1] - 1) < 0.01, (K, K_true)
    assert abs(K[0, 2] - K_true[0, 2]) < 2.0 and abs(K[1, 2] - K_true[1, 2]) < 2.0, (K, K_true)


def test_the_views_are_tilted_apart_and_show_the_whole_grid(rig):
    ws, images, poses = rig
    for image, (position, quat) in zip(images, poses):
        found = detect_grid_intersections(image, ws.grid).points.reshape(-1, 2)
        assert np.abs(found - _true_crossings(ws, position, quat)).max() < 0.5
    axes = []
    for _, quat in poses:
        frame = np.zeros(9)
        mujoco.mju_quat2Mat(frame, quat)
        axes.append(-frame.reshape(3, 3)[:, 2])  # where the camera looks
    axes = np.array(axes)
    degrees = np.degrees(np.arccos(np.clip(axes @ axes.T, -1, 1)))
    assert len(poses) >= 6 and np.degrees(np.arccos(-axes[:, 2])).min() > 9.99  # none straight down
    assert degrees[~np.eye(len(poses), dtype=bool)].min() >= 5  # nor two alike


def test_intrinsics_of_the_ideal_sim_camera(rig):
    ws, images, poses = rig
    result = calibrate_intrinsics(images, ws)
    info, K_true = result.info, ws.camera.intrinsics
    print(f"ideal: K - K_true = {np.round(info.K - K_true, 3).tolist()}, D = {np.round(info.D, 4).tolist()}, "
          f"rms {result.reprojection_rms_px:.3f} px")
    _assert_k_close(info.K, K_true)
    assert (info.width, info.height, info.camera_name, info.distortion_model) == (640, 480, "overhead", "plumb_bob")
    assert abs(info.D[0]) < 0.02 and np.abs(info.D[2:4]).max() < 1e-3 and info.D[4] == 0.0
    seen = np.vstack([_true_crossings(ws, *pose) for pose in poses])
    assert _distortion_error_px(info, K_true, np.zeros(5), seen) < 0.3
    assert result.reprojection_rms_px < 0.5 and result.views == 6
    assert len(result.view_rms_px) == 6 and max(result.view_rms_px) < 0.5


def test_a_known_lens_distortion_is_recovered(rig, distorted):
    ws, _, poses = rig
    result = calibrate_intrinsics(distorted, ws)
    info, K_true = result.info, ws.camera.intrinsics
    print(f"distorted: K - K_true = {np.round(info.K - K_true, 3).tolist()}, D = {np.round(info.D, 4).tolist()}, "
          f"rms {result.reprojection_rms_px:.3f} px")
    _assert_k_close(info.K, K_true)
    assert abs(info.D[0] - DISTORTION[0]) < 0.02, info.D
    seen = np.vstack([_true_crossings(ws, *pose, DISTORTION) for pose in poses])
    assert _distortion_error_px(info, K_true, DISTORTION, seen) < 0.3
    assert result.reprojection_rms_px < 0.5


def test_local_refinement_finds_crossings_that_distortion_moved(rig, distorted):
    """The detector's whole-line fits straighten bent lines; the local fits follow them."""
    ws, _, poses = rig
    truth = _true_crossings(ws, *poses[0], DISTORTION)
    found = detect_grid_intersections(distorted[0], ws.grid).points
    refined = refine_crossings(distorted[0], found)
    detector_error = np.linalg.norm(found.reshape(-1, 2) - truth, axis=1)
    refined_error = np.linalg.norm(refined.reshape(-1, 2) - truth, axis=1)
    print(f"view 0 through the lens: detector {detector_error.max():.2f} px max, refined {refined_error.max():.2f} px max, "
          f"{np.sqrt(np.mean(refined_error**2)):.3f} px rms")
    assert detector_error.max() > 0.4  # what calibrating from the detector alone would suffer
    assert refined_error.max() < 0.3 and np.sqrt(np.mean(refined_error**2)) < 0.1


def test_too_few_views_are_refused(rig):
    ws, images, _ = rig
    with pytest.raises(IntrinsicsError, match="2 view.*at least 3"):
        calibrate_intrinsics(images[:2], ws)


def test_a_view_without_the_grid_is_named(rig):
    ws, images, _ = rig
    blank = np.full_like(images[0], (120, 100, 80))
    with pytest.raises(IntrinsicsError, match="view 1: found 0 horizontal and 0 vertical"):
        calibrate_intrinsics([images[0], blank, *images[1:3]], ws)


def test_a_view_with_its_lines_paired_wrongly_is_named(rig, monkeypatch):
    """As when the detector misses one line and counts a piece of another: the right number of
    lines, but from column 5 on each crossing sits on the next line's place."""
    ws, images, _ = rig
    detect = intrinsics.detect_grid_intersections

    def misdetect(image, grid):
        found = detect(image, grid)
        if not np.array_equal(image, images[2]):
            return found
        points = found.points.copy()
        points[:, 5:-1] = found.points[:, 6:]
        points[:, -1] += (0.0, 2.0)  # the stray piece, beside the last line
        return GridIntersections(points, found.line_residual_px)

    monkeypatch.setattr(intrinsics, "detect_grid_intersections", misdetect)
    with pytest.raises(IntrinsicsError, match=r"view 2: the crossings found do not lie as the grid's would"):
        calibrate_intrinsics(images[:4], ws)


def test_views_of_different_sizes_are_refused(rig):
    ws, images, _ = rig
    small = cv2.resize(images[2], (320, 240))
    with pytest.raises(IntrinsicsError, match="view 2 is 320 x 240 but view 0 is 640 x 480"):
        calibrate_intrinsics([images[0], images[1], small, images[3]], ws)


@pytest.mark.parametrize("model", ["rational_polynomial", "equidistant", "pinhole"])
def test_an_unsupported_distortion_model_is_refused(rig, model):
    ws, images, _ = rig
    with pytest.raises(IntrinsicsError, match=f"distortion model '{model}' is not supported.*plumb_bob"):
        calibrate_intrinsics(images, ws, distortion_model=model)
