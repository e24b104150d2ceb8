"""Where the puck is on the table, from one of the robot's images and the camera calibration.

The image is what a driver's ``observe()`` gives: the overhead frame with the robot removed and
lens distortion undone, so the scene differs from the empty background only where something lies
on the table. The method, and why:

1. **Dark against the background.** A pixel is the puck's if it is much darker than the
   background at that pixel: darker than ``dark_fraction`` of it *and* by at least
   ``min_contrast`` grey levels. The puck is near-black; the table is brown and the grid lines
   white, so a ratio separates it from both, and it ignores what merely differs from the
   background by a shade (a region the parked arm covered when the background was taken, a
   lighting drift). Only the table's outline in the image is searched. The per-pixel threshold is
   made once from the (undistorted) background, so a frame costs one colour conversion, one
   comparison and one pass of outer-contour tracing (each outer contour is one 8-connected
   blob; labelling every pixel of the frame would cost ten times as much).
2. **Puck-sized blobs.** Each 8-connected dark blob is compared with the puck's own silhouette
   at that place: the camera model projects the cylinder (top and bottom discs, their convex
   hull) there, so the expected area follows the perspective across the table. A blob within
   ``min_area_ratio``..``max_area_ratio`` of it is a candidate.
3. **Sub-pixel centre.** In a small patch around a candidate each pixel is weighted by how much of
   it the puck covers, ``(background - pixel) / (background - puck)`` clipped to 0..1 (the
   linear mixing of an edge pixel), and the weighted centroid is taken: a blurred or antialiased
   edge shifts it by no more than its own share.
4. **Back to the table, bias removed.** The centroid is mapped through the homography of the
   plane of the puck's top face (``table_top_z + puck_height``). Seen obliquely, the silhouette is
   the top face plus the side of the cylinder that faces the camera, so its centroid lies
   nearer the image centre than the top face's centre (up to ~1 px at the table's edge), and the
   top face's projection is not centred on it either. The cylinder model is projected at the
   estimate, the model silhouette's centroid is mapped back through the same homography, and
   the estimate is moved by the difference; twice is enough (the bias changes by far less than
   a pixel across a puck's width).
5. **How puck-like.** ``confidence`` is the intersection over union of the blob and the model
   silhouette at the final estimate: 0.89-0.96 for a whole puck in the sim (the edge pixels of
   an aliased render), at most ~0.5 for one half hidden, low for any other shape of the right
   size. A candidate at or above
   ``min_confidence`` is a puck.

One puck gives "found"; two or more give "ambiguous" (all of them in ``candidates``, no
position); none gives "none". A puck partly hidden (say half of it painted over with the
background, as arm removal does where the arm covers it) is a blob too small for a puck: it
gives "none", its size and confidence in ``detail`` and ``confidence``, never a position biased
towards its visible part. Nothing here reads simulator state: the image, the calibration and
the workspace's geometry (puck size, table height, grid) are all it uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_calibration import CameraCalibration
from calibration.camera_info import CameraInfo
from calibration.camera_pose import project
from calibration.table_view import table_homography, undistort
from lfp.grid import Cell

SIGHTING_STATUSES = ("found", "none", "ambiguous")


@dataclass(frozen=True)
class PuckSighting:
    """What one image says about the puck. "none" and "ambiguous" are answers, not errors."""

    status: str  # one of SIGHTING_STATUSES
    position_xy: np.ndarray | None  # the top face's centre, base frame, metres (None unless found)
    cell: Cell | None  # nearest cell (may lie off the grid: ``Grid.contains`` tells); None unless found
    confidence: float  # 0..1, blob vs the model silhouette (IoU); see ``PuckLocator.locate``
    candidates: tuple[np.ndarray, ...]  # xy of every puck-sized blob (>= 2 when ambiguous)
    detail: str  # one line for a human: blob sizes, why none or ambiguous

    def __post_init__(self) -> None:
        if self.status not in SIGHTING_STATUSES:
            raise ValueError(f"unknown sighting status {self.status!r}; expected one of {SIGHTING_STATUSES}")
        if (self.status == "found") != (self.position_xy is not None and self.cell is not None):
            raise ValueError("a sighting has a position and a cell exactly when its status is 'found'")

    @property
    def found(self) -> bool:
        return self.status == "found"

    def as_dict(self) -> dict:
        """JSON-able (lists and floats), e.g. for an ``ActionOutcome.detail``."""
        return {
            "status": self.status,
            "position_xy": None if self.position_xy is None else [float(v) for v in self.position_xy],
            "cell": None if self.cell is None else self.cell.as_list(),
            "confidence": float(self.confidence),
            "candidates": [[float(v) for v in xy] for xy in self.candidates],
            "detail": self.detail,
        }


@dataclass(frozen=True)
class _Blob:
    area_px: int
    expected_px: float  # the model silhouette's area at this place
    xy: np.ndarray  # refined top-face centre, metres
    confidence: float  # IoU with the model silhouette at xy

    @property
    def area_ratio(self) -> float:
        return self.area_px / self.expected_px

    def describe(self) -> str:
        return (f"{self.area_px} px ({self.area_ratio:.2f} of a puck) at ({self.xy[0]:.3f}, {self.xy[1]:.3f}) m, "
                f"IoU {self.confidence:.2f}")


class PuckLocator:
    """Finds the puck in the robot's images of one calibrated camera (see the module docstring)."""

    def __init__(self, calibration: CameraCalibration, workspace, *, dark_fraction: float = 0.5,
                 min_contrast: int = 30, min_area_ratio: float = 0.7, max_area_ratio: float = 1.5,
                 min_confidence: float = 0.75, refine_iterations: int = 2, outline_points: int = 32) -> None:
        if not 0.0 < dark_fraction < 1.0:
            raise ValueError(f"dark_fraction must lie in (0, 1), got {dark_fraction!r}")
        if not 0 <= min_contrast <= 255:
            raise ValueError(f"min_contrast must be 0..255 grey levels, got {min_contrast!r}")
        if not 0.0 < min_area_ratio < 1.0 < max_area_ratio:
            raise ValueError(f"need 0 < min_area_ratio < 1 < max_area_ratio, got {min_area_ratio!r}, {max_area_ratio!r}")
        if not 0.0 < min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in (0, 1], got {min_confidence!r}")
        if int(refine_iterations) != refine_iterations or refine_iterations < 0 or outline_points < 8:
            raise ValueError("refine_iterations must be a whole number >= 0 and outline_points >= 8")
        info = calibration.info
        self.calibration = calibration
        self.workspace = workspace
        self.shape = (info.height, info.width, 3)
        self.min_area_ratio, self.max_area_ratio = float(min_area_ratio), float(max_area_ratio)
        self.min_confidence = float(min_confidence)
        self.refine_iterations = int(refine_iterations)
        self.radius = workspace.puck_diameter / 2.0
        self.bottom_z = workspace.table_top_z
        self.top_z = workspace.table_top_z + workspace.puck_height
        # The images are undistorted: a pinhole with the calibrated K projects into them.
        self._ideal = CameraInfo(width=info.width, height=info.height, K=info.K, camera_name=info.camera_name)
        self._K = info.K
        self._r_optical_from_base = calibration.pose.rotation_base_from_optical.T
        self._position = calibration.pose.position
        self._from_top = np.linalg.inv(table_homography(info, calibration.pose, self.top_z))
        angles = np.linspace(0.0, 2.0 * np.pi, int(outline_points), endpoint=False)
        self._circle = np.column_stack([np.cos(angles), np.sin(angles)]) * self.radius

        background = cv2.cvtColor(undistort(info, calibration.background), cv2.COLOR_RGB2GRAY).astype(np.float32)
        self._background = background
        table = np.zeros(background.shape, np.uint8)
        outline = project(self._ideal, calibration.pose, workspace.table_top_corners())
        cv2.fillPoly(table, [np.round(outline).astype(np.int32)], 1)
        # dark: below both dark_fraction of the background and the background less min_contrast
        threshold = np.minimum(background * dark_fraction, background - min_contrast)
        self._threshold = np.where(table > 0, np.clip(np.ceil(threshold), 0, 255), 0).astype(np.uint8)
        self._expected_px = self._silhouette(workspace.grid_centre_xy)[1]
        self._noise_px = 0.15 * self._expected_px  # smaller dark blobs are not worth a word
        self._ring = np.ones((3, 3), np.uint8)

    # -- the camera model of the puck ------------------------------------------------------------
    def _silhouette(self, xy) -> tuple[np.ndarray, float, np.ndarray]:
        """The model puck at ``xy``: its image outline (convex polygon, N x 2), area (px^2), centroid."""
        rim = self._circle + np.asarray(xy, dtype=float)[:2]
        n = len(rim)
        points = np.empty((2 * n, 3))
        points[:n, :2], points[n:, :2] = rim, rim
        points[:n, 2], points[n:, 2] = self.top_z, self.bottom_z
        in_camera = (points - self._position) @ self._r_optical_from_base.T
        pixels = (in_camera / in_camera[:, 2:3]) @ self._K.T
        hull = cv2.convexHull(pixels[:, :2].astype(np.float32)).reshape(-1, 2)
        m = cv2.moments(hull)
        return hull, m["m00"], np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])

    def _to_top_plane(self, uv) -> np.ndarray:
        p = self._from_top @ np.array([uv[0], uv[1], 1.0])
        return p[:2] / p[2]

    # -- one frame -------------------------------------------------------------------------------
    def locate(self, image: np.ndarray) -> PuckSighting:
        """The puck in one robot image (``observe().image``: arm removed, undistorted).

        ``confidence`` is the found puck's IoU with the model silhouette; when ambiguous, the best
        of the puck-like blobs'; when none, the most puck-like dark blob's (0 with no dark blob).
        """
        self._check(image)
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        dark = cv2.compare(gray, self._threshold, cv2.CMP_LT)
        # Each outer contour is one 8-connected blob; far cheaper than labelling the whole frame.
        contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        blobs = [blob for contour in contours if (blob := self._measure(gray, dark, contour)) is not None]
        sized = [b for b in blobs if self.min_area_ratio <= b.area_ratio <= self.max_area_ratio]
        pucks = [b for b in sized if b.confidence >= self.min_confidence]
        candidates = tuple(b.xy for b in sized)
        if len(pucks) == 1:
            puck = pucks[0]
            cell, _ = self.workspace.nearest_cell(puck.xy)
            where = "" if self.workspace.grid.contains(cell) else " (off the grid)"
            others = len(blobs) - 1
            return PuckSighting("found", puck.xy, cell, puck.confidence, candidates,
                                f"puck in cell {cell}{where}: {puck.describe()}; "
                                f"{others} other dark blob{'s' * (others != 1)}")
        if pucks:
            return PuckSighting("ambiguous", None, None, max(b.confidence for b in pucks), candidates,
                                f"{len(pucks)} puck-like blobs: " + "; ".join(b.describe() for b in pucks))
        if not blobs:
            return PuckSighting("none", None, None, 0.0, candidates,
                                f"no dark blob on the table (a puck covers ~{self._expected_px:.0f} px)")
        best = max(blobs, key=lambda b: b.confidence)
        why = ("too small: partly hidden?" if best.area_ratio < self.min_area_ratio else
               "too large: not one puck" if best.area_ratio > self.max_area_ratio else "not a puck's shape")
        return PuckSighting("none", None, None, best.confidence, candidates,
                            f"no puck-like blob among {len(blobs)} dark blob{'s' * (len(blobs) != 1)}; "
                            f"most puck-like: {best.describe()} ({why})")

    def _check(self, image) -> None:
        if not isinstance(image, np.ndarray):
            raise ValueError(f"expected the camera's image as a numpy array, got {type(image).__name__}")
        if image.shape != self.shape or image.dtype != np.uint8:
            raise ValueError(f"expected the camera's {self.shape[0]} x {self.shape[1]} x 3 uint8 RGB image "
                             f"(arm removed, undistorted), got shape {image.shape} dtype {image.dtype}")

    def _measure(self, gray: np.ndarray, dark: np.ndarray, contour: np.ndarray) -> _Blob | None:
        """The blob inside ``contour``, measured and compared with the model; None if it is noise."""
        x, y, w, h = cv2.boundingRect(contour)
        if w * h < self._noise_px:
            return None
        pad = 4  # room for edge pixels the threshold left out and for the model outline
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, gray.shape[1]), min(y + h + pad, gray.shape[0])
        blob = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(blob, [contour], 0, 1, thickness=cv2.FILLED, offset=(-x0, -y0))
        blob &= dark[y0:y1, x0:x1]  # (0 or 255) the contour's holes are not the blob's
        area = cv2.countNonZero(blob)
        if area < self._noise_px:
            return None
        patch = gray[y0:y1, x0:x1].astype(np.float32)
        background = self._background[y0:y1, x0:x1]
        # how much of each pixel the puck covers, on the blob and the ring of pixels around it
        level = float(np.median(patch[blob > 0]))
        coverage = np.clip((background - patch) / np.maximum(background - level, 1.0), 0.0, 1.0)
        coverage *= cv2.dilate(blob, self._ring)
        m = cv2.moments(coverage)
        observed = np.array([x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"]])
        # the estimate moves until the model silhouette's centroid lands where the blob's is
        target = self._to_top_plane(observed)
        xy = target.copy()
        for _ in range(self.refine_iterations):
            xy = xy + target - self._to_top_plane(self._silhouette(xy)[2])
        outline, expected_px, _ = self._silhouette(xy)
        model = np.zeros_like(blob)
        cv2.fillPoly(model, [np.round((outline - [x0, y0]) * 256).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=8)
        union = np.count_nonzero(model | blob)
        iou = np.count_nonzero(model & blob) / union if union else 0.0
        return _Blob(area, expected_px, xy, float(iou))
