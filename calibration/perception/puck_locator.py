"""Where the puck is on the table, from one of the robot's images and the camera calibration.

The image is what a driver's ``observe()`` gives: the overhead frame with the robot removed and
lens distortion undone, so the scene differs from the empty background only where something lies
on the table. The method, and why:

1. **Different from the background, relative to its brightness.** Frame and background are
   box-filtered (3 x 3: a camera's noise drops threefold, edges stay put), and a pixel is a
   candidate if its colour differs from the background's at that pixel, summed over the
   channels, by more than ``min_contrast`` of the background's own brightness there. The ratio
   holds in a dimmer or brighter room (the background is taken in the same light, so both
   scale together) and on a speckled table (the speckle is in the background too). It is a
   colour difference, not a darkness test: a mid-grey puck on the brown table is brighter than
   it in blue and darker in red, and only the difference sees it. What merely differs (a
   lighting drift, a region the parked arm covered) is left to the shape test. Only the table's
   outline in the image is searched. The candidates are closed (a 5 x 5 disc) before they are
   traced: where a puck covers a white grid line, the box-filtered background there mixes line
   and table, and that mix can match a grey puck's own colour, so a strip 2-4 px wide through
   the puck would fall below the threshold and split it into two blobs, each too small for a
   puck. The per-pixel threshold is made once from the background, so a frame costs a box
   filter, a difference, a channel sum, one comparison, one close and one pass of outer-contour
   tracing (each outer contour is one 8-connected blob; labelling every pixel of the frame would
   cost far more). **A noisy camera raises the threshold:** in a dim room, on a dark
   table, the camera's noise alone can exceed that share of the background's brightness, and
   the close joins the noisy pixels into puck-sized blobs (docs/results/robustness.md). So each frame's noise is measured where it shows, in its difference from the
   background (what lies on the table covers a few per cent of it; the table's own texture
   cancels): sigma ~ 1.48 x the median absolute difference, background's noise included; no
   difference counts below ``NOISE_MARGIN`` sigma (``background_difference``: about five
   standard deviations of the box-filtered, channel-summed difference that noise alone gives;
   the scene-change test measures alike). A clean camera's frames
   differ from their background by less than a grey level, and then nothing changes.
2. **Sub-pixel coverage.** In a small patch around a blob each pixel's contrast (as in 1, on
   the unfiltered frame unless noise shows beyond the blob) is turned into how much of it the
   puck covers: from the patch's own floor (the median contrast beyond the blob: what noise
   alone gives) to the contrast the puck's colour (the blob's median) would have against the
   background at that pixel, clipped to 0..1 (an edge pixel mixes puck and background
   linearly, so its contrast grows with the covered share; against a white line the full
   contrast is not what it is against the table). A puck's silhouette is convex: inside the
   convex hull of what it covers at least half of, every pixel counts as covered (a grey
   puck's lit side passes through the table's own shade). The weighted centroid is the blob's
   centre, the weighted sum its area: a blurred or antialiased edge shifts neither by more
   than its own share.
3. **The puck measured.** The puck's size is not taken on trust: the camera model projects the
   cylinder (top and bottom discs, their convex hull) at the estimate, and its radius is fitted
   until the model's area is the blob's (the perspective across the table included); the
   measured diameter is reported. A blob measured at ``min_size``..``max_size`` of the known
   puck's diameter is a candidate. The known puck is the workspace file's until the robot has
   measured its own (``use_puck_size``, once at start-up from ``survey``, which gates at
   ``puck_size.SURVEY_SIZES`` of the file's diameter: ``calibration/perception/puck_size.py``);
   from then on sightings are gated against, and modelled with, the measured puck. Each frame is
   measured afresh, nothing is kept from one frame to the next: a puck exchanged for another of
   about its size, or one sighting of a puck partly hidden, changes no later answer.
4. **Back to the table, bias removed.** The centroid is mapped through the homography of the
   plane of the puck's top face (``table_top_z + puck_height``). Seen obliquely, the silhouette is
   the top face plus the side of the cylinder that faces the camera, so its centroid lies
   nearer the image centre than the top face's centre (up to ~1 px at the table's edge), and the
   top face's projection is not centred on it either. The cylinder model (of the measured
   radius) is projected at the estimate, the model silhouette's centroid is mapped back through
   the same homography, and the estimate is moved by the difference; twice is enough (the bias
   changes by far less than a pixel across a puck's width).
5. **How puck-like.** ``confidence`` is the intersection over union of the blob (its pixels at
   least half covered) and the model silhouette of the measured size at the final estimate:
   high for a whole puck, also of another size or shade, in dim or bright light, with noise or
   blur (measured: docs/results/puck_locator.md); below
   ``min_confidence`` for a puck with one half hidden, whose area is that of a disc ~0.7 of the
   nominal, too small in any case; low for any other shape. A candidate at or above
   ``min_confidence`` is a puck.

One puck gives "found"; two or more give "ambiguous" (all of them in ``candidates``, no
position); none gives "none". A puck partly hidden (say half of it painted over with the
background, as arm removal does where the arm covers it) is a blob too small or of the wrong
shape for a puck: it gives "none", its size and confidence in ``detail`` and ``confidence``,
never a position biased towards its visible part. Nothing here reads simulator state: the image,
the calibration, the workspace's nominal geometry (puck size, table height, grid) and the puck
the robot measured are all it uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import project
from lfp_baxter.calibration.perception.background_difference import (
    NoiseProbe, box_filtered, changed, channel_sum, check_min_contrast, contrast_threshold)
from lfp_baxter.calibration.camera.table_view import table_homography, undistort
from lfp_baxter.calibration.perception.puck_size import SURVEY_SIZES, PuckSize, nominal_puck
from lfp_baxter.core.grid import Cell

SIGHTING_STATUSES = ("found", "none", "ambiguous")
_NOISY = 0.02  # a median contrast beyond a blob above this is noise: measure on the filtered frame
_JOIN_PX = 2  # the close's radius: bridges a gap up to 4 px (a white line under the puck, box-filtered)
_RING_PX = 2  # how far around a blob its edge pixels are looked for
_RADIUS_ITERATIONS = 3  # the radius fit's fixed point converges to < 0.1 % in three
# the radius fit's clip, shares of the reference radius (the known puck's; surveying, the file's)
_FIT_RANGE = (0.5, 1.5)
_SURVEY_FIT_RANGE = (2.0 / 3.0 * SURVEY_SIZES[0], 1.25 * SURVEY_SIZES[1])


@dataclass(frozen=True)
class PuckSighting:
    """What one image says about the puck. "none" and "ambiguous" are answers, not errors."""

    status: str  # one of SIGHTING_STATUSES
    position_xy: np.ndarray | None  # the top face's centre, base frame, metres (None unless found)
    cell: Cell | None  # nearest cell (may lie off the grid: ``Grid.contains`` tells); None unless found
    confidence: float  # 0..1, blob vs the model silhouette (IoU); see ``PuckLocator.locate``
    candidates: tuple[np.ndarray, ...]  # xy of every puck-sized blob (>= 2 when ambiguous)
    detail: str  # one line for a human: blob sizes, why none or ambiguous
    diameter_m: float | None = None  # the found puck's measured diameter (None unless found)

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
            "diameter_m": None if self.diameter_m is None else float(self.diameter_m),
            "candidates": [[float(v) for v in xy] for xy in self.candidates],
            "detail": self.detail,
        }


@dataclass(frozen=True)
class _Blob:
    area_px: float  # coverage-weighted
    expected_px: float  # the reference puck's model silhouette's area at this place
    xy: np.ndarray  # refined top-face centre, metres
    diameter_m: float  # measured: the model's radius fitted to the blob's area
    size: float  # diameter_m as a share of the reference puck's diameter
    confidence: float  # IoU with the model silhouette of the measured size at xy
    reference: str  # the reference puck, for a human: "nominal", "the measured 27.0 mm"

    @property
    def area_ratio(self) -> float:
        return self.area_px / self.expected_px

    def describe(self) -> str:
        return (f"{self.area_px:.0f} px ({self.area_ratio:.2f} of a {self.reference.removeprefix('the ')} puck), diameter "
                f"{self.diameter_m * 1000:.1f} mm ({self.size:.2f} of {self.reference}) at "
                f"({self.xy[0]:.3f}, {self.xy[1]:.3f}) m, IoU {self.confidence:.2f}")


class PuckLocator:
    """Finds the puck in the robot's images of one calibrated camera (see the module docstring)."""

    def __init__(self, calibration: CameraCalibration, workspace, *, min_contrast: float = 0.09,
                 min_size: float = 0.75, max_size: float = 1.3, min_confidence: float = 0.8,
                 refine_iterations: int = 2, outline_points: int = 32) -> None:
        check_min_contrast(min_contrast)
        if not 0.0 < min_size < 1.0 < max_size:
            raise ValueError(f"need 0 < min_size < 1 < max_size (diameters as shares of the nominal), "
                             f"got {min_size!r}, {max_size!r}")
        if not 0.0 < min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in (0, 1], got {min_confidence!r}")
        if int(refine_iterations) != refine_iterations or refine_iterations < 0 or outline_points < 8:
            raise ValueError("refine_iterations must be a whole number >= 0 and outline_points >= 8")
        info = calibration.info
        self.calibration = calibration
        self.workspace = workspace
        self.shape = (info.height, info.width, 3)
        self.min_size, self.max_size = float(min_size), float(max_size)
        self.min_confidence = float(min_confidence)
        self.refine_iterations = int(refine_iterations)
        self.nominal_radius = workspace.puck_diameter / 2.0  # the workspace file's
        self.puck_size = nominal_puck(workspace.puck_diameter)  # the known puck: what sightings are gated against
        self.bottom_z = workspace.table_top_z
        self.top_z = workspace.table_top_z + workspace.puck_height
        # The images are undistorted: a pinhole with the calibrated K projects into them.
        self._ideal = CameraInfo(width=info.width, height=info.height, K=info.K, camera_name=info.camera_name)
        self._K = info.K
        self._r_optical_from_base = calibration.pose.rotation_base_from_optical.T
        self._position = calibration.pose.position
        self._from_top = np.linalg.inv(table_homography(info, calibration.pose, self.top_z))
        angles = np.linspace(0.0, 2.0 * np.pi, int(outline_points), endpoint=False)
        self._unit_circle = np.column_stack([np.cos(angles), np.sin(angles)])

        table = np.zeros((info.height, info.width), np.uint8)
        outline = project(self._ideal, calibration.pose, workspace.table_top_corners())
        cv2.fillPoly(table, [np.round(outline).astype(np.int32)], 1)
        self._table, self._table_pixels, self._min_contrast = table > 0, np.flatnonzero(table.ravel()), float(min_contrast)
        self.use_background(undistort(info, calibration.background))
        self._use_radius(self.nominal_radius)  # the known puck's radius, area, least blob
        self.nominal_puck_px = float(self._expected_px)  # the file's puck's area at the grid's centre
        self._join = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * _JOIN_PX + 1, 2 * _JOIN_PX + 1))
        self._cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
        self._ring = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * _RING_PX + 1, 2 * _RING_PX + 1))

    def use_background(self, raw: np.ndarray) -> None:
        """Compare the frames from now on with ``raw`` (H x W x 3 uint8, the empty scene now: ``room_model``)."""
        if raw.shape != self.shape or raw.dtype != np.uint8:
            raise ValueError(f"the background must be a {self.shape} uint8 image, got {raw.shape} {raw.dtype}")
        self._background = background = box_filtered(raw)  # as the frames are (background_difference)
        self._raw_background, self._raw_inv_level = raw.astype(np.float32), 1.0 / np.maximum(channel_sum(raw), 1.0)
        level = channel_sum(background)  # the background's brightness, 0..765
        self._inv_level = 1.0 / np.maximum(level, 1.0)
        # changed: above min_contrast of the background's brightness (at least a few grey levels); never off the table
        self._threshold = np.where(self._table, contrast_threshold(level, self._min_contrast), 255).astype(np.uint8)
        self._noise = NoiseProbe(raw, self._table_pixels)  # each frame's noise, on the table's pixels

    # -- the known puck --------------------------------------------------------------------------
    def use_puck_size(self, size: PuckSize) -> None:
        """From now on, gate sightings against (and model) the puck ``size`` (the one measured
        at start-up, ``puck_size.measured_puck``)."""
        if not isinstance(size, PuckSize):
            raise TypeError(f"expected a lfp_baxter.calibration.perception.puck_size.PuckSize, got {type(size).__name__}")
        if abs(size.nominal_m - 2.0 * self.nominal_radius) > 1e-9:
            raise ValueError(f"the puck size is measured against a {size.nominal_m * 1000:.1f} mm nominal puck, "
                             f"this workspace's is {self.nominal_radius * 2000:.1f} mm")
        self.puck_size = size
        self._use_radius(size.diameter_m / 2.0)

    def _use_radius(self, radius: float) -> None:
        self.radius = float(radius)
        self._expected_px = self._silhouette(self.workspace.grid_centre_xy)[1]
        self._noise_px = 0.15 * self._expected_px  # smaller blobs are not worth a word

    def _reference(self, radius: float) -> str:
        return "nominal" if radius == self.nominal_radius else f"the measured {2000 * radius:.1f} mm"

    # -- the camera model of the puck ------------------------------------------------------------
    def _silhouette(self, xy, radius: float | None = None) -> tuple[np.ndarray, float, np.ndarray]:
        """The model puck (``radius``, default the known puck's) at ``xy``: its image outline (convex
        polygon, N x 2), area (px^2), centroid."""
        rim = self._unit_circle * (self.radius if radius is None else radius) + np.asarray(xy, dtype=float)[:2]
        n = len(rim)
        points = np.empty((2 * n, 3))
        points[:n, :2], points[n:, :2] = rim, rim
        points[:n, 2], points[n:, 2] = self.top_z, self.bottom_z
        in_camera = (points - self._position) @ self._r_optical_from_base.T
        pixels = (in_camera / in_camera[:, 2:3]) @ self._K.T
        hull = cv2.convexHull(pixels[:, :2].astype(np.float32)).reshape(-1, 2)
        m = cv2.moments(hull)
        return hull, m["m00"], np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])

    @property
    def puck_px(self) -> float:
        """A whole puck's area in the image (px, the known puck at the grid's centre)."""
        return float(self._expected_px)

    def _to_top_plane(self, uv) -> np.ndarray:
        p = self._from_top @ np.array([uv[0], uv[1], 1.0])
        return p[:2] / p[2]

    # -- one frame -------------------------------------------------------------------------------
    def locate(self, image: np.ndarray) -> PuckSighting:
        """The puck in one robot image (``observe().image``: arm removed, undistorted).

        ``confidence`` is the found puck's IoU with the model silhouette of its measured size;
        when ambiguous, the best of the puck-like blobs'; when none, the most puck-like blob's
        (0 with no blob). Blobs of ``min_size``..``max_size`` of the known puck are candidates.
        """
        return self._sight(image, self.radius, self.min_size, self.max_size, _FIT_RANGE)

    def survey(self, image: np.ndarray) -> PuckSighting:
        """As ``locate``, with blobs of ``puck_size.SURVEY_SIZES`` of the workspace file's
        diameter as candidates: the look that measures a puck not yet known (module docstring, 3)."""
        return self._sight(image, self.nominal_radius, *SURVEY_SIZES, _SURVEY_FIT_RANGE)

    def _sight(self, image: np.ndarray, reference: float, min_size: float, max_size: float,
               fit_range: tuple[float, float]) -> PuckSighting:
        """The sighting in ``image`` of a puck of ``min_size``..``max_size`` of ``reference`` (a radius)."""
        self._check(image)
        # a noisy camera raises the threshold (see the module docstring)
        changed_mask = changed(box_filtered(image), self._background, self._threshold, self.noise_floor(image))
        # Rejoin a puck split by a grid line under it (see the module docstring); two pucks lie
        # far further apart than the close bridges.
        joined = cv2.morphologyEx(changed_mask, cv2.MORPH_CLOSE, self._join)
        # Each outer contour is one 8-connected blob; far cheaper than labelling the whole frame.
        contours, _ = cv2.findContours(joined, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        blobs = [blob for contour in contours
                 if (blob := self._measure(image, changed_mask, contour, reference, fit_range)) is not None]
        sized = [b for b in blobs if min_size <= b.size <= max_size]
        pucks = [b for b in sized if b.confidence >= self.min_confidence]
        candidates = tuple(b.xy for b in sized)
        if len(pucks) == 1:
            puck = pucks[0]
            cell, _ = self.workspace.nearest_cell(puck.xy)
            where = "" if self.workspace.grid.contains(cell) else " (off the grid)"
            others = len(blobs) - 1
            return PuckSighting("found", puck.xy, cell, puck.confidence, candidates,
                                f"puck in cell {cell}{where}: {puck.describe()}; "
                                f"{others} other blob{'s' * (others != 1)}", diameter_m=puck.diameter_m)
        if pucks:
            return PuckSighting("ambiguous", None, None, max(b.confidence for b in pucks), candidates,
                                f"{len(pucks)} puck-like blobs: " + "; ".join(b.describe() for b in pucks))
        if not blobs:
            return PuckSighting("none", None, None, 0.0, candidates,
                                f"no dark blob, nor any other change from the background, on the table "
                                f"(a puck covers ~{self._expected_px:.0f} px)")
        best = max(blobs, key=lambda b: b.confidence)
        why = ("too small: partly hidden?" if best.size < min_size else
               "too large: not one puck" if best.size > max_size else "not a puck's shape")
        return PuckSighting("none", None, None, best.confidence, candidates,
                            f"no puck-like blob among {len(blobs)} blob{'s' * (len(blobs) != 1)}; "
                            f"most puck-like: {best.describe()} ({why})")

    def noise_sigma(self, image: np.ndarray) -> float:
        """The camera noise's sigma (grey levels) in ``image``'s difference from the background,
        the background's own noise included: 1.48 x the median absolute difference over an even
        spread of the table's pixels (a puck, a hand cover too few of them to move the median)."""
        return self._noise.sigma(image)

    def noise_floor(self, image: np.ndarray) -> float:
        """The least summed channel difference that counts in ``image`` for its noise alone."""
        return self._noise.floor(image)

    def _check(self, image) -> None:
        if not isinstance(image, np.ndarray):
            raise ValueError(f"expected the camera's image as a numpy array, got {type(image).__name__}")
        if image.shape != self.shape or image.dtype != np.uint8:
            raise ValueError(f"expected the camera's {self.shape[0]} x {self.shape[1]} x 3 uint8 RGB image "
                             f"(arm removed, undistorted), got shape {image.shape} dtype {image.dtype}")

    def _measure(self, image: np.ndarray, changed: np.ndarray, contour: np.ndarray, reference: float,
                 fit_range: tuple[float, float]) -> _Blob | None:
        """The blob inside ``contour``, measured and compared with the model (its size a share of
        ``reference``, a radius, fitted within ``fit_range`` of it); None if it is noise."""
        x, y, w, h = cv2.boundingRect(contour)
        if w * h < self._noise_px:
            return None
        pad = _RING_PX + 3  # room for the edge pixels below the threshold, and background beyond
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, changed.shape[1]), min(y + h + pad, changed.shape[0])
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [contour], 0, 1, thickness=cv2.FILLED, offset=(-x0, -y0))
        blob = filled & changed[y0:y1, x0:x1]  # (0 or 1) the contour's holes are not the blob's
        inside = blob > 0
        if np.count_nonzero(inside) < self._noise_px:
            return None
        # contrast: the summed channel difference as a share of the background's brightness
        # Measured on the frame itself, where it is clean: the box filter would mix a white line's
        # edge with the table. Where noise shows beyond the blob, on the box-filtered frame.
        near = cv2.dilate(blob, self._ring)
        for filtered in (False, True):
            if filtered:
                patch = box_filtered(image[y0:y1, x0:x1]).astype(np.float32)
                background = self._background[y0:y1, x0:x1].astype(np.float32)
                inv_level = self._inv_level[y0:y1, x0:x1]
            else:
                patch = image[y0:y1, x0:x1].astype(np.float32)
                background = self._raw_background[y0:y1, x0:x1]
                inv_level = self._raw_inv_level[y0:y1, x0:x1]
            contrast = np.abs(patch - background).sum(axis=2) * inv_level
            beyond = contrast[near == 0]
            floor = float(np.median(beyond)) if beyond.size >= 8 else 0.0  # what noise alone gives here
            if floor <= _NOISY:
                break
        # The contrast the puck would have at each pixel, from its own colour (the blob's median)
        # and the background there: against a white line it is not what it is against the table.
        colour = np.median(patch[inside], axis=0)
        full = np.abs(background - colour).sum(axis=2) * inv_level
        full = np.maximum(full - floor, max(0.25 * float(np.median(full[inside])), 1e-3))
        # how much of each pixel the puck covers: its contrast grows linearly with the covered share
        coverage = np.clip((contrast - floor) / full, 0.0, 1.0)
        coverage *= near > 0
        # A puck's silhouette is convex: within the convex hull of what it covers at least half
        # of, it covers every pixel, even where a shade of its lit side happens to match the
        # table (a grey puck's side passes through the table's brightness, which blur widens).
        seen = np.zeros_like(blob)
        half = cv2.findNonZero((coverage >= 0.5).view(np.uint8))
        if half is None:
            return None
        cv2.fillConvexPoly(seen, cv2.convexHull(half), 1)
        coverage[cv2.erode(seen, self._cross) > 0] = 1.0
        m = cv2.moments(coverage)
        area = m["m00"]
        observed = np.array([x0 + m["m10"] / area, y0 + m["m01"] / area])
        # The estimate moves until the model silhouette's centroid lands where the blob's is, and
        # the model's radius until its area is the blob's (the side's share makes it a fixed point).
        target = self._to_top_plane(observed)
        xy, radius = target.copy(), reference
        for i in range(max(self.refine_iterations, _RADIUS_ITERATIONS)):
            _, model_px, centroid = self._silhouette(xy, radius)
            if i < self.refine_iterations:
                xy = xy + target - self._to_top_plane(centroid)
            radius = float(np.clip(radius * np.sqrt(area / model_px), fit_range[0] * reference, fit_range[1] * reference))
        outline, _, _ = self._silhouette(xy, radius)
        model = np.zeros_like(blob)
        cv2.fillPoly(model, [np.round((outline - [x0, y0]) * 256).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=8)
        union = np.count_nonzero(model | seen)
        iou = np.count_nonzero(model & seen) / union if union else 0.0
        expected_px = self._silhouette(xy, reference)[1]
        return _Blob(float(area), expected_px, xy, 2.0 * radius, radius / reference, float(iou), self._reference(reference))
