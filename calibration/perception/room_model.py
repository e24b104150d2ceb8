"""The empty table as the camera sees it now: the calibration's background kept current while
the room's light changes during a run.

Calibration measures the empty grid once (``CameraCalibration.background``); arm removal, the
puck locator and the scene-change test compare every frame with it. A light that fades, a lamp
switched on, a flicker or a passing shadow changes every pixel of the table the same way a
lower or higher exposure would: light times reflectance. So the room is modelled as the
calibration's background times a **light field**: a gain per RGB channel on a coarse grid of
table blocks, smooth across the table (a lamp's light falls off slowly), fitted on each view.

Each view is reduced ``REDUCTION`` times (area means: the camera's noise averages away), divided
by the equally reduced calibration background, and the ratio's median taken per block and channel
over the table's pixels that show the empty table: off the table, what the caller excludes (the
arm's removed pixels), and what the background itself cannot measure (near black or saturated)
do not count. A pixel whose ratio strays from the table's median by more than ``STRAY_SHARE``
(the puck, a hand, an object put down), and its neighbours, show no table; each block's gain is
the median over the rest (a block with too little of it keeps its own, scaled as the table's
light changed). A view with too few blocks of table gives no update.

The background changes only when a block's gain moved by more than ``FOLLOW_TOLERANCE`` since the
background was last made: with no change in the room the background is the calibration's, pixel
for pixel. It is made at full resolution only when asked for (``background``), once per change.

Beyond what can be followed, the table too dark or too saturated in a view to measure its light,
``update`` raises ``RoomChangedError`` naming it.

A change of the table itself that stays (an object left on it, or taken away) is taken into the
background once it has lasted (``lasting_change``), except where the caller keeps it out (the
puck's place): the background is then the calibration's with that change, times the light field.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lfp_baxter.calibration.perception.lasting_change import LastingChange
from lfp_baxter.core.errors import RoomChangedError

__all__ = ["BLOCK", "channel_max", "FOLLOW_TOLERANCE", "LARGE_CHANGE", "REDUCTION", "RoomModel", "RoomUpdate"]

REDUCTION = 8  # the view is measured reduced this many times per side (80 x 60 for 640 x 480)
BLOCK = 4  # reduced pixels per side of one block of the light field (32 camera pixels)
FOLLOW_TOLERANCE = 0.02  # a block's gain must move by more than this share to change the background
LARGE_CHANGE = 0.05  # a change of the background this large in one view is reported as a correction
STRAY_SHARE = 0.35  # a pixel whose ratio strays this far from the table's median shows no table
FIT_SHARE = 0.06  # a pixel this far from the light field differs from the table (a lasting change?)
MIN_BLOCK_SHARE = 0.5  # of a block's table pixels that must show the table for its gain to count
MIN_TABLE_BLOCKS = 0.5  # of the table's blocks that must give a gain for the view to update the model
DARKEST_LEVEL = 24.0  # summed grey levels (of 765): darker, a grey level is over 1/8 of the table's light
SATURATED = 250  # a channel this bright is (near) saturated: its ratio says nothing of the light
MAX_SATURATED_SHARE = 0.5  # of the table's pixels saturated in a view: too bright to measure
_MEASURABLE_LEVEL = 20  # a background channel below this (grey levels) is too dark to divide by


@dataclass(frozen=True)
class RoomUpdate:
    """What one view told of the room: ``light`` (per RGB channel, the table's light now as a
    share of calibration's: the median over its pixels), whether the background changed, and the
    corrections made: the light field's when it changed by more than ``LARGE_CHANGE`` ("light",
    its largest change of a block's gain), a lasting change taken in ("background", the camera
    pixels)."""

    light: tuple[float, float, float]
    changed: bool = False
    corrections: tuple[dict, ...] = ()


def channel_max(image: np.ndarray) -> np.ndarray:
    """Per pixel the largest of ``image``'s three channels (numpy's max over a last axis of
    three is several times slower)."""
    return np.maximum(np.maximum(image[..., 0], image[..., 1]), image[..., 2])


class RoomModel:
    """The room of one camera: ``background`` (H x W x 3 uint8, the calibration's empty scene as
    the camera's frames show it) and ``table`` (H x W bool, the table's pixels in those frames).
    A lasting change of the table covering fewer than ``least_lasting_px`` camera pixels is never
    taken in (a few pucks' area: a puck whose place nobody told is never taken for the table)."""

    def __init__(self, background: np.ndarray, table: np.ndarray, least_lasting_px: float = 0.0) -> None:
        if not isinstance(background, np.ndarray) or background.dtype != np.uint8 or background.ndim != 3 \
                or background.shape[2] != 3:
            raise ValueError(f"the background must be an H x W x 3 uint8 image, got "
                             f"{getattr(background, 'shape', type(background).__name__)}")
        height, width = background.shape[:2]
        if table.shape != (height, width):
            raise ValueError(f"the table mask is {table.shape}, the background {height} x {width}")
        self.shape = background.shape
        self._small_size = (max(width // REDUCTION, 1), max(height // REDUCTION, 1))
        self._calibration = background.copy()
        self._calibration.flags.writeable = False
        # a reduced pixel counts only if all of it and its neighbours lie on the table (the table's
        # edge mixes the floor in, and moves when the camera is knocked)
        on_table = cv2.resize(table.astype(np.float32), self._small_size, interpolation=cv2.INTER_AREA) >= 1.0
        self._on_table = cv2.erode(on_table.view(np.uint8), np.ones((3, 3), np.uint8)) > 0
        self._use_base(self._calibration.astype(np.float32))
        if not self._table.any():
            raise ValueError("no pixel of the table can be measured in the background (off the image, black or saturated)")
        self._lasting = LastingChange(self._small_size)
        self._least_lasting = float(least_lasting_px) / REDUCTION ** 2  # reduced pixels
        # the table's median brightness (summed grey levels) in the calibration's light
        self._calibration_level = float(np.median(self._small[self._table].sum(axis=1)))
        rows, cols = self._small_size[1], self._small_size[0]
        self._blocks = (-(-rows // BLOCK), -(-cols // BLOCK))
        self._pad = (self._blocks[0] * BLOCK - rows, self._blocks[1] * BLOCK - cols)
        share = self._block_means(self._table.astype(np.float32))  # of each block on the table
        self._block_table = share > 0  # blocks with any table pixel
        self._block_size = np.maximum(share, 1e-6)
        self._neighbours = np.ones((3, 3), np.uint8)
        self._gain = np.ones((*self._blocks, 3), np.float32)  # the light field the background is made of
        self._light_of_gain = np.ones(3, np.float32)  # the table's light when it was measured
        self._background = self._calibration
        self._made = True  # is _background made from _base and _gain?
        self.version = 0  # counts the changes of the background
        self.light: tuple[float, float, float] = (1.0, 1.0, 1.0)

    @property
    def calibration_background(self) -> np.ndarray:
        return self._calibration

    @property
    def background(self) -> np.ndarray:
        """The empty scene now (H x W x 3 uint8, read-only): the calibration's background, with
        the table's lasting changes taken in, times the light field; the same array until the
        model changes."""
        if not self._made:
            field = cv2.resize(self._gain, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_LINEAR)
            made = np.clip(np.rint(self._base * field), 0, 255).astype(np.uint8)
            made.flags.writeable = False
            self._background, self._made = made, True
        return self._background

    def relit(self, image: np.ndarray) -> np.ndarray:
        """``image`` (H x W x 3 uint8, an empty scene in the calibration's light, e.g. the camera's
        own frame of it before its lens is undone) in the light as it is now: times the light
        field; ``image`` itself while the light is the calibration's."""
        if np.all(self._gain == 1.0):
            return image
        field = cv2.resize(self._gain, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_LINEAR)
        return np.clip(np.rint(image * field), 0, 255).astype(np.uint8)

    def update(self, image: np.ndarray, exclude: np.ndarray | None = None, keep: Sequence[tuple] = (),
               stamp: float | None = None) -> RoomUpdate:
        """Measure the light in ``image`` (a frame like the background's, the arm removed,
        stamped ``stamp`` seconds) on the table pixels not in ``exclude`` (H x W bool: what shows
        no table, e.g. the arm's removed pixels) and follow it; take the table's lasting changes
        in, except within ``keep`` (circles ``(u, v, radius)`` in pixels: the puck's place).
        Raises ``RoomChangedError`` where the table is too dark or too bright to measure."""
        if not isinstance(image, np.ndarray) or image.shape != self.shape or image.dtype != np.uint8:
            raise ValueError(f"expected a {self.shape} uint8 frame, got {getattr(image, 'shape', None)}")
        version = self.version
        small = self._reduce(image)
        valid = self._table
        if exclude is not None:
            if exclude.shape != self.shape[:2]:
                raise ValueError(f"the excluded pixels are {exclude.shape}, the frames {self.shape[:2]}")
            covered = cv2.resize(exclude.view(np.uint8), self._small_size, interpolation=cv2.INTER_AREA)
            # (the reduced pixels at least half excluded, and their neighbours: those less so)
            valid = valid & (cv2.dilate(covered, self._neighbours) == 0)
        if not valid.any():
            return RoomUpdate(self.light)
        bright = channel_max(small) >= SATURATED
        saturated = np.count_nonzero(bright & valid) / np.count_nonzero(valid)
        if saturated > MAX_SATURATED_SHARE:
            raise RoomChangedError(f"the table is too bright to measure its light: {saturated:.0%} of its pixels "
                                   f"saturated (at most {MAX_SATURATED_SHARE:.0%}): recalibrate in less light "
                                   f"or with a shorter exposure")
        ratio = small.astype(np.float32) / self._small  # exactly 1 where nothing changed
        usable = (valid & ~bright)[..., None] & self._measurable
        light = np.array([np.median(ratio[..., c][usable[..., c]]) if usable[..., c].any() else np.nan
                          for c in range(3)], np.float32)
        light = np.where(np.isfinite(light), light, np.nanmean(light) if np.isfinite(light).any() else 1.0)
        level = float(np.mean(light)) * self._calibration_level
        if level < DARKEST_LEVEL:
            raise RoomChangedError(f"the table is too dark to measure its light: {level:.0f} summed grey levels "
                                   f"(at least {DARKEST_LEVEL:.0f} needed; {self._calibration_level:.0f} at "
                                   f"calibration): recalibrate in more light")
        self.light = tuple(float(v) for v in light)
        corrections = []
        gain = self._block_gains(ratio, usable, light)
        if gain is None:  # too little of the table in view to tell light from what covers it
            return RoomUpdate(self.light)
        change = float(np.max(np.abs(gain - self._gain)))
        if change > FOLLOW_TOLERANCE:
            self._gain, self._light_of_gain = gain, light
            self._changed()
            if change > LARGE_CHANGE:
                corrections.append({"kind": "light", "size": round(change, 4), "light": [round(v, 4) for v in self.light]})
        # what stays different from the light-corrected background, away from what is excluded
        field = cv2.resize(self._gain, self._small_size, interpolation=cv2.INTER_LINEAR)
        differs = channel_max(np.abs(ratio - field) - FIT_SHARE * field) > 0
        clipping = self._small_peak * field.max(axis=2) >= SATURATED  # see _use_base
        differs &= self._absorbable(valid, keep) & ~clipping
        lasting = self._large_enough(self._lasting.lasting(small, differs, stamp))
        if lasting is not None:
            corrections.append({"kind": "background", "size": self._take_in(image, lasting)})
        return RoomUpdate(self.light, self.version != version, tuple(corrections))

    def _changed(self) -> None:
        self.version += 1
        self._made = False

    def _use_base(self, base: np.ndarray) -> None:
        """Make ``base`` (H x W x 3 float32, in the calibration's light) what the views are measured against."""
        self._base = base
        # reduced as a frame is (from uint8): where a frame equals the background, their ratio is 1
        small = self._reduce(np.clip(np.rint(base), 0, 255).astype(np.uint8)).astype(np.float32)
        self._measurable = self._on_table[..., None] & (small >= _MEASURABLE_LEVEL) & (small < SATURATED)
        # Each reduced pixel's brightest channel of the base: where the light now would saturate
        # it (the grid's white paint under a brighter lamp) it cannot brighten, so it differs
        # from the relit background for as long as the light stays, which is no change of the
        # table to take in (taken in, its dilation took in the edge of a puck beside a line: a
        # ghost puck in the background).
        peak = cv2.dilate(base.max(axis=2), np.ones((REDUCTION, REDUCTION), np.uint8))
        self._small_peak = cv2.resize(peak, self._small_size, interpolation=cv2.INTER_NEAREST)
        self._table = self._on_table & self._measurable.any(axis=2)
        self._small = np.maximum(small, 1.0)

    def _absorbable(self, valid: np.ndarray, keep: Sequence[tuple]) -> np.ndarray:
        """The reduced pixels a lasting change may be taken in at: ``valid`` and its neighbours
        (an excluded region's edge mixes it in), none within the circles ``keep``."""
        absorbable = cv2.erode(valid.view(np.uint8), self._neighbours)
        for u, v, radius in keep:
            cv2.circle(absorbable, (int(round(u / REDUCTION)), int(round(v / REDUCTION))),
                       int(np.ceil(radius / REDUCTION)) + 1, 0, thickness=-1)
        return absorbable > 0

    def _large_enough(self, lasting: np.ndarray | None) -> np.ndarray | None:
        """``lasting`` without its regions (8-connected) smaller than ``least_lasting_px``; None if none is left."""
        if lasting is None or not self._least_lasting:
            return lasting
        count, labels, stats, _ = cv2.connectedComponentsWithStats(lasting.view(np.uint8), connectivity=8)
        large = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= self._least_lasting) + 1
        kept = np.isin(labels, large)
        return kept if kept.any() else None

    def _take_in(self, image: np.ndarray, lasting: np.ndarray) -> int:
        """Take ``image`` into the background (in the calibration's light) where ``lasting``
        (reduced), and its neighbours, say; the camera pixels taken in."""
        region = cv2.dilate(lasting.view(np.uint8), self._neighbours)
        full = cv2.resize(region, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_NEAREST) > 0
        field = cv2.resize(self._gain, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_LINEAR)
        base = self._base.copy()
        base[full] = image[full] / np.maximum(field[full], 1e-3)
        self._use_base(base)
        self._changed()
        return int(np.count_nonzero(full))

    def _block_gains(self, ratio: np.ndarray, usable: np.ndarray, light: np.ndarray) -> np.ndarray | None:
        """The light field measured in a view (blocks x 3), or None with too little table in view:
        per block and channel the median ratio over the pixels within ``STRAY_SHARE`` of the
        table's median, and whose neighbours are (the puck, a hand, an object stray further, and
        their edges mix them with the table); the median ignores what of them is left (a hand's
        shaded side can match the table's colour) while it covers less than half of the rest."""
        # a block showing too little table keeps its gain, scaled as the whole table's light changed
        kept = self._gain * (light / self._light_of_gain)
        gain = self._block_median(ratio, usable & self._near(ratio, light, STRAY_SHARE), kept)
        if gain is None:
            return None
        return cv2.GaussianBlur(gain, (3, 3), 0.8, borderType=cv2.BORDER_REPLICATE)

    def _block_median(self, ratio: np.ndarray, table: np.ndarray, fallback: np.ndarray) -> np.ndarray | None:
        """Per block and channel the median ratio over ``table``; ``fallback`` where a block shows
        too little table; None with too few blocks of table."""
        values = np.where(table, ratio, np.inf).astype(np.float32)  # left out: sorted past the rest
        if any(self._pad):
            values = cv2.copyMakeBorder(values, 0, self._pad[0], 0, self._pad[1], cv2.BORDER_CONSTANT,
                                        value=(np.inf,) * 3)
        by, bx = self._blocks
        blocks = np.sort(values.reshape(by, BLOCK, bx, BLOCK, 3).transpose(0, 2, 4, 1, 3)
                         .reshape(by, bx, 3, BLOCK * BLOCK), axis=-1)
        shown = np.isfinite(blocks).sum(axis=-1)
        lower = np.take_along_axis(blocks, np.maximum((shown - 1) // 2, 0)[..., None], -1)[..., 0]
        upper = np.take_along_axis(blocks, (shown // 2)[..., None], -1)[..., 0]
        good = shown >= MIN_BLOCK_SHARE * (BLOCK * BLOCK) * self._block_size[..., None]
        if np.count_nonzero(good & self._block_table[..., None]) < MIN_TABLE_BLOCKS * 3 * np.count_nonzero(self._block_table):
            return None
        with np.errstate(invalid="ignore"):  # inf - inf in blocks showing nothing (not good)
            median = 0.5 * (lower + upper)
        return np.where(good, median, fallback).astype(np.float32)

    def _near(self, ratio: np.ndarray, expected: np.ndarray, share: float) -> np.ndarray:
        """The pixels (reduced, H x W x 1) whose every channel's ratio lies within ``share`` of
        ``expected``, and whose neighbours' do too."""
        stray = channel_max(np.abs(ratio - expected) - share * expected) > 0
        return (cv2.dilate(stray.view(np.uint8), self._neighbours) == 0)[..., None]

    def _block_means(self, values: np.ndarray) -> np.ndarray:
        """Per block the mean of ``values`` (reduced, float32), the padding beyond the image as 0."""
        if any(self._pad):
            values = cv2.copyMakeBorder(values, 0, self._pad[0], 0, self._pad[1], cv2.BORDER_CONSTANT, value=0)
        means = cv2.resize(values, (self._blocks[1], self._blocks[0]), interpolation=cv2.INTER_AREA)
        return means.reshape(*self._blocks, *values.shape[2:])

    def _reduce(self, image: np.ndarray) -> np.ndarray:
        return cv2.resize(image, self._small_size, interpolation=cv2.INTER_AREA)
