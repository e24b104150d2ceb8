"""The overhead camera's intrinsics (K and lens distortion) from several views of the empty grid.

Each view's grid crossings are found (:mod:`lfp_baxter.calibration.camera.grid_detection`), refined locally (below),
and paired one to one with the crossings' known places in the grid's own plane; OpenCV's
``calibrateCamera`` (Zhang's method, then Levenberg-Marquardt over all views) solves for K, the
distortion and each view's pose.

The views must show the whole grid from different tilts: a plane seen only straight on cannot
tell the focal length from the distance. The grid detector finds lines only while they run
within about 3 degrees of the image axes, so in practice, with the camera aimed at the grid
centre and not rolled: tilts up to about 12 degrees in any direction, 15 to 20 degrees sideways
(about the image's vertical axis, where the converging lines are the grid's short side). Past
that it mostly refuses the view, but it can also pair crossings with the wrong lines; such views
are refused here (``_require_plane_view``) rather than let them bend K.

Only the plumb_bob model (k1, k2, p1, p2; k3 = 0) is offered. The grid covers the middle of the
image, where higher radial terms are barely seen: left free, k3 and the rational model's
k1..k6 come out large for a lens with none, terms that cancel over the grid and say nothing
trustworthy about the image outside it (K barely changes either way).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.grid_detection import detect_grid_intersections

# Each view of a plane gives two equations on K (Zhang 2000): two views only just fix fx, fy, cx
# and cy, so three is the least that also leaves room for the distortion.
MIN_VIEWS = 3

# k3 fixed at 0, as ROS's camera_calibration does by default; tangential terms stay free (real
# lenses have a little, and over this grid they cost cx, cy about 0.1 px).
_FLAGS = {"plumb_bob": cv2.CALIB_FIX_K3}
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)

_MAX_PLANE_FIT_RMS_PX = 2.0  # see _require_plane_view
_HALF_WINDOW = 4  # px either side of a line's expected centre: a 3 mm line is 2-3 px wide here
_SEGMENT_MIDDLE = (0.2, 0.8)  # the part of a segment between crossings whose centres are measured


class IntrinsicsError(ValueError):
    """Views that cannot give the camera's intrinsics; the message names the problem (and view)."""


@dataclass(frozen=True)
class IntrinsicsCalibration:
    info: CameraInfo  # K and D of the camera, at the views' image size
    reprojection_rms_px: float  # over all crossings of all views
    view_rms_px: tuple[float, ...]  # each view's own, in the order given: a bad view stands out

    @property
    def views(self) -> int:
        return len(self.view_rms_px)


def calibrate_intrinsics(images, workspace, distortion_model: str = "plumb_bob",
                         camera_name: str = "overhead") -> IntrinsicsCalibration:
    """K and the lens distortion of the camera that took ``images``.

    ``images``: at least ``MIN_VIEWS`` H x W x 3 uint8 views of the whole empty grid, all the
    same size, from different tilts. ``workspace``: a ``lfp_baxter.robots.workspace.Workspace`` (the grid's
    geometry). Raises IntrinsicsError naming the problem: too few views, views of different
    sizes, a view in which the grid is not found (by its index), an unsupported model.
    """
    if distortion_model not in _FLAGS:
        raise IntrinsicsError(f"distortion model {distortion_model!r} is not supported; calibrate_intrinsics "
                              f"fits {sorted(_FLAGS)} (the grid covers too little of the image to fix more terms)")
    images = [np.asarray(image) for image in images]
    if len(images) < MIN_VIEWS:
        raise IntrinsicsError(f"{len(images)} view(s) given; intrinsics need at least {MIN_VIEWS} views "
                              "of the grid from different tilts")
    height, width = images[0].shape[:2]
    for k, image in enumerate(images):
        if image.shape[:2] != (height, width):
            raise IntrinsicsError(f"view {k} is {image.shape[1]} x {image.shape[0]} but view 0 is "
                                  f"{width} x {height}: all views must come from one camera at one size")
    object_points = grid_plane_points(workspace).astype(np.float32)
    image_points = []
    for k, image in enumerate(images):
        try:
            found = detect_grid_intersections(image, workspace.grid)
        except ValueError as exc:  # GridNotFoundError, or not an RGB uint8 image
            raise IntrinsicsError(f"view {k}: {exc}") from exc
        _require_plane_view(k, found.points.reshape(-1, 2), object_points[:, :2])
        image_points.append(refine_crossings(image, found.points).reshape(-1, 1, 2).astype(np.float32))
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
        [object_points] * len(images), image_points, (width, height), None, None,
        flags=_FLAGS[distortion_model], criteria=_CRITERIA)
    view_rms = []
    for points, rvec, tvec in zip(image_points, rvecs, tvecs):
        projected, _ = cv2.projectPoints(object_points, rvec, tvec, K, D)
        view_rms.append(float(np.sqrt(np.mean(np.sum((projected - points) ** 2, axis=2)))))
    info = CameraInfo(width=width, height=height, K=K, D=D.ravel(), distortion_model=distortion_model,
                      camera_name=camera_name)
    return IntrinsicsCalibration(info, float(rms), tuple(view_rms))


def _require_plane_view(k: int, points: np.ndarray, plane_xy: np.ndarray) -> None:
    """Refuse a view whose crossings are not those of a plane seen through a near-pinhole lens.

    The detector can count the right number of lines yet pair them wrongly (a line split in two
    where it runs askew, another missed), and calibrateCamera would silently bend K and D to fit.
    A homography fits every good view to a fraction of a pixel, also through a distorting lens; a
    crossing paired with the wrong line is a whole cell off, and such views fit to several pixels.
    """
    homography, _ = cv2.findHomography(plane_xy.astype(np.float64), points, 0)
    fitted = cv2.perspectiveTransform(plane_xy.reshape(-1, 1, 2).astype(np.float64), homography).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((fitted - points) ** 2, axis=1))))
    if not rms <= _MAX_PLANE_FIT_RMS_PX:
        raise IntrinsicsError(f"view {k}: the crossings found do not lie as the grid's would ({rms:.1f} px rms "
                              f"from the best homography, expected under {_MAX_PLANE_FIT_RMS_PX}): a grid line "
                              "was probably missed or split; retake this view")


def grid_plane_points(workspace) -> np.ndarray:
    """The grid crossings (``(rows + 1) * (columns + 1) x 3``, in the detector's order) in the
    grid's own plane: metres from the grid centre along base x and y, and z = 0, since
    calibrateCamera wants a planar target at z = 0 (every crossing lies at one height)."""
    points = workspace.grid_line_intersections().reshape(-1, 3)
    plane = np.zeros_like(points)
    plane[:, :2] = points[:, :2] - workspace.grid_centre_xy
    return plane


def refine_crossings(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The crossings ``points`` ((rows + 1) x (columns + 1) x 2, from the detector) re-measured
    from the lines next to each one only.

    The detector fits one straight line to each whole grid line, but lens distortion bends the
    lines (the outer ones most), and straightened lines put the crossings where an undistorted
    camera would see them: calibrateCamera then finds too little distortion. Over the cell
    either side of a crossing a line is nearly straight, so two short fits meet at the true
    crossing.
    """
    brightness = image.min(axis=2).astype(float)  # as the detector measures white paint
    background = float(np.median(brightness))
    rows, columns = points.shape[:2]
    along_rows = {(j, i): _segment_centres(brightness, points[j, i], points[j, i + 1], True, background)
                  for j in range(rows) for i in range(columns - 1)}
    along_columns = {(j, i): _segment_centres(brightness, points[j, i], points[j + 1, i], False, background)
                     for j in range(rows - 1) for i in range(columns)}
    refined = points.copy()
    for j in range(rows):
        for i in range(columns):
            h = np.vstack([along_rows[j, k] for k in (i - 1, i) if 0 <= k < columns - 1])
            v = np.vstack([along_columns[k, i] for k in (j - 1, j) if 0 <= k < rows - 1])
            if len(h) < 4 or len(v) < 4:
                continue  # too little of a line to fit: keep the detector's crossing
            a_h, b_h = np.polyfit(h[:, 0], h[:, 1], 1)  # row line: v = a_h u + b_h
            a_v, b_v = np.polyfit(v[:, 1], v[:, 0], 1)  # column line: u = a_v v + b_v
            crossing_v = (a_h * b_v + b_h) / (1.0 - a_h * a_v)
            refined[j, i] = (a_v * crossing_v + b_v, crossing_v)
    return refined


def _segment_centres(brightness: np.ndarray, a: np.ndarray, b: np.ndarray, horizontal: bool,
                     background: float) -> np.ndarray:
    """Points (u, v) on the centre of the line between crossings ``a`` and ``b``: in each whole
    pixel column (row, for a vertical line) of the segment's middle, the brightness-weighted
    mean across the line, as the detector measures it (whole pixels: no interpolation blur)."""
    along, across = (0, 1) if horizontal else (1, 0)  # which of (u, v) runs along the line
    lo, hi = sorted((a[along], b[along]))
    start, stop = lo + _SEGMENT_MIDDLE[0] * (hi - lo), lo + _SEGMENT_MIDDLE[1] * (hi - lo)
    alongs = np.arange(int(np.ceil(start)), int(np.floor(stop)) + 1)
    expected = a[across] + (alongs - a[along]) * (b[across] - a[across]) / (b[along] - a[along])
    offsets = np.rint(expected).astype(int)[:, None] + np.arange(-_HALF_WINDOW, _HALF_WINDOW + 1)
    across_size, along_size = brightness.shape if horizontal else brightness.shape[::-1]
    inside = (offsets[:, 0] >= 0) & (offsets[:, -1] < across_size) & (alongs >= 0) & (alongs < along_size)
    alongs, offsets = alongs[inside], offsets[inside]
    values = brightness[offsets, alongs[:, None]] if horizontal else brightness[alongs[:, None], offsets]
    weights = np.clip(values - background, 0.0, None)
    total = weights.sum(axis=1)
    lit = total > 0
    centres = np.zeros((int(lit.sum()), 2))
    centres[:, along] = alongs[lit]
    centres[:, across] = (offsets * weights).sum(axis=1)[lit] / total[lit]
    return centres
