"""The camera against the joint states: how long after the arm moves the frames show it (against
their stamps), and how old a frame is when it is delivered while the arm moves.

In the watched motion (``watched_motion``) the gripper turns about its own axis, which the
overhead camera sees. Each frame is compared with the frames at rest before the turn and after
it (pixels changed: a channel differs by more than ``pixel_threshold``); changed from the one
before by ``a`` pixels and from the one after by ``b``, the frame shows the arm ``a / (a + b)`` of
the way (a rotation changes pixels in proportion to its angle, about either end alike). The
joint states say when, on the robot's clock, the wrist roll was that far; the frame's stamp
minus that is its latency. Frames showing the arm 20 to 50 % of the way give the latency as it
sets off, 50 to 80 % as it comes to rest (nearer its ends the arm hardly moves, and a pixel's
difference would be a long time); the figure is the larger in size (a frame stamped before what it
shows is as wrong as one stamped after).
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.tracking import arm_series
from lfp_baxter.drivers.zenoh_remote.conformance.watched_motion import TakenFrame, watched_motion

__all__ = ["camera_latency", "changed_pixels", "frame_age_moving"]

# Frames showing the arm 20-80 % of the way: where it moves fast, so that a frame's few pixels of
# error in how far it shows the arm are a few ms (nearer its ends, the arm hardly moves).
SHOWN_RANGE = (0.2, 0.8)


def changed_pixels(a: np.ndarray, b: np.ndarray, threshold: int) -> int:
    """How many pixels differ between images ``a`` and ``b`` by more than ``threshold`` in a channel."""
    if a.shape != b.shape:
        raise Failed(f"frames of two sizes: {a.shape} and {b.shape}")
    return int(np.count_nonzero(np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2) > threshold))


def _rest_frames(kit: Kit, frames: list[TakenFrame], accepted: float) -> tuple[TakenFrame, TakenFrame, int]:
    """The last frame at rest before the motion, the last one after it, and the pixels two frames
    at rest before it differ by (the camera's noise)."""
    before = [f for f in frames if f.at < accepted]
    if len(before) < 2 or frames[-1].at <= accepted:
        raise Failed(f"{len(before)} frames before the motion and {len(frames) - len(before)} after it: "
                     "too few to compare")
    noise = changed_pixels(before[-2].image, before[-1].image, kit.settings.pixel_threshold)
    return before[-1], frames[-1], noise


def camera_latency(kit: Kit) -> Outcome:
    s = kit.settings
    m = watched_motion(kit)
    if m.frame_problem is not None and len(m.frames) < 3:
        raise Failed(m.frame_problem)
    rest, moved, noise = _rest_frames(kit, m.frames, m.accepted)
    total = changed_pixels(rest.image, moved.image, s.pixel_threshold)
    if total <= max(s.min_changed_pixels, 5 * noise):
        raise Failed(f"the frames at rest before and after the turn differ by {total} pixels (two frames at rest by "
                     f"{noise}): the camera does not show the gripper turning")
    stamps, positions = arm_series(kit, m.states)
    j = kit.arm.index(kit.motion_joint)
    q = positions[:, j]
    q0, q1 = q[0], q[-1]  # where it was and where it came to rest (not where it was told: that is tracking's)
    if abs(q1 - q0) <= s.unmoved_tolerance_rad:
        raise Failed(f"the wrist roll turned {abs(q1 - q0):.4f} rad: too little to see in the frames")
    progress = np.maximum.accumulate((q - q0) / (q1 - q0))  # how far the arm had come, never back
    latencies: dict[str, list[float]] = {"start": [], "stop": []}
    for frame in m.frames:
        a = changed_pixels(rest.image, frame.image, s.pixel_threshold)
        b = changed_pixels(moved.image, frame.image, s.pixel_threshold)
        if a + b < s.min_changed_pixels:
            continue
        shown = a / (a + b)
        if not SHOWN_RANGE[0] <= shown <= SHOWN_RANGE[1]:
            continue
        if progress[-1] < shown:
            continue
        # When the joint states had the arm that far, between the two states either side of it.
        first = int(np.flatnonzero(progress >= shown)[0])
        reached = float(stamps[first]) if first == 0 else float(np.interp(
            shown, progress[first - 1:first + 1], stamps[first - 1:first + 1]))
        latencies["start" if shown <= 0.5 else "stop"].append(frame.stamp - reached)
    missing = [k for k, v in latencies.items() if not v]
    if missing:
        raise Failed(f"no frame of {len(m.frames)} showed the arm on its way ({' or '.join(missing)} of the turn): "
                     f"the latency cannot be measured", None)
    start, stop = (float(np.median(latencies[k])) for k in ("start", "stop"))
    figure = max(start, stop, key=abs)
    detail = (f"frames show the arm {start * 1000:+.0f} ms (as it sets off, {len(latencies['start'])} frames) and "
              f"{stop * 1000:+.0f} ms (as it comes to rest, {len(latencies['stop'])} frames) after the joint states; "
              f"{len(m.frames)} frames, {total} pixels changed by the turn")
    figures = {"start_s": start, "stop_s": stop, "frames": len(m.frames)}
    if abs(figure) > s.max_image_latency_s:
        raise Failed(f"frames are stamped {figure:+.3f} s from when the arm was where they show it: {detail}", figure,
                     figures)
    return Outcome(figure, detail, figures=figures)


def frame_age_moving(kit: Kit) -> Outcome:
    s = kit.settings
    m = watched_motion(kit)
    ages = [f.age for f in m.frames if m.accepted <= f.at <= m.result_at and f.age is not None]
    if not ages:
        raise Failed(f"no frame delivered while the arm moved ({m.frame_problem or f'{len(m.frames)} frames in all'})")
    median, worst = float(np.median(ages)), float(np.max(ages))
    detail = (f"{len(ages)} frames while the arm moved: median age {median * 1000:.0f} ms, "
              f"the oldest {worst * 1000:.0f} ms")
    figures = {"median_s": median, "max_s": worst}
    if median > s.max_frame_age_s:
        raise Failed(f"frames arrive old: {detail}", median, figures)
    return Outcome(median, detail, figures=figures)
