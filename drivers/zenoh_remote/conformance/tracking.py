"""What the arm did against what it was told: the measured joint positions against the commanded
trajectory over time (RMS and largest error, and where it ended), the motion's duration on the
robot's clock and on the wall clock, and the speeds measured while it moved.

The trajectory checks judge the watched motion (``watched_motion``): the commanded trajectory,
timed from the execution's start on the robot's clock, against every joint state stamped while it
ran. ``pick_place_tracking`` judges the pick_place of ``pick_place_succeeds``: segment 1 timed
from the result's ``started``; segments 2 and 3 start once the gripper has acted, which the
protocol does not stamp, so each is timed where it fits the measured positions best, no earlier
than the segment before it ends and at most ``GRIPPER_EVENT_S`` + 1 s later.
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.resolution import position_resolution
from lfp_baxter.drivers.zenoh_remote.conformance.pick_place import executed_pick_place
from lfp_baxter.drivers.zenoh_remote.conformance.settings import GRIPPER_EVENT_S
from lfp_baxter.drivers.zenoh_remote.conformance.watched_motion import watched_motion

__all__ = ["arm_series", "commanded", "pick_place_tracking", "trajectory_timing", "trajectory_tracking",
           "velocity_measured"]

FIT_STEP_S = 0.01  # segments 2 and 3 of a pick_place: start offsets tried this far apart


def arm_series(kit: Kit, states: list[Arrived]) -> tuple[np.ndarray, np.ndarray]:
    """The stamps (each once: a repeated stamp keeps its first state) and arm positions of ``states``."""
    try:
        positions = np.array([a.message.select(kit.arm) for a in states], dtype=float).reshape(len(states),
                                                                                               len(kit.arm))
    except (KeyError, ValueError) as error:
        raise Failed(f"the joint states lack arm joints: {error}") from None
    stamps = np.array([a.message.stamp for a in states], dtype=float)
    keep = np.concatenate([[True], np.diff(stamps) > 0]) if len(stamps) else np.zeros(0, bool)
    return stamps[keep], positions[keep]


def commanded(trajectory: JointTrajectory, t: np.ndarray) -> np.ndarray:
    """The trajectory's positions at times ``t`` (clipped to it), linear between its points."""
    t = np.clip(t, 0.0, trajectory.duration)
    return np.stack([np.interp(t, trajectory.times, trajectory.positions[:, j])
                     for j in range(trajectory.positions.shape[1])], axis=1)


def _errors(stamps, positions, trajectory: JointTrajectory, start: float) -> np.ndarray:
    """Per state stamped while the trajectory ran from ``start``: the largest joint error."""
    inside = (stamps >= start) & (stamps <= start + trajectory.duration)
    return np.abs(positions[inside] - commanded(trajectory, stamps[inside] - start)).max(axis=1)


def _judge_tracking(kit: Kit, errors: np.ndarray, end: float, what: str) -> Outcome:
    s = kit.settings
    if len(errors) < 3:
        raise Failed(f"only {len(errors)} joint states stamped while {what} ran: its tracking cannot be measured")
    rms, worst = float(np.sqrt(np.mean(errors ** 2))), float(errors.max())
    detail = (f"{what}: RMS {rms * 1000:.2f} mrad, largest {worst * 1000:.2f} mrad over {len(errors)} joint states; "
              f"ended {end * 1000:.2f} mrad from its last point")
    problems = [f"RMS error over {s.max_tracking_rms_rad:g} rad" if rms > s.max_tracking_rms_rad else "",
                f"error over {s.max_tracking_error_rad:g} rad" if worst > s.max_tracking_error_rad else "",
                f"ended over {s.tracking_tolerance_rad:g} rad from its last point" if end > s.tracking_tolerance_rad
                else ""]
    problems = [p for p in problems if p]
    figures = {"rms_rad": rms, "max_rad": worst, "end_rad": end}
    if problems:
        raise Failed(f"{'; '.join(problems)}: {detail}", rms, figures)
    return Outcome(rms, detail, figures=figures)


def _final_error(kit: Kit, states: list[Arrived], after_stamp: float, last_point: np.ndarray) -> float:
    """How far from ``last_point`` the first joint state stamped at or after ``after_stamp`` is."""
    stamps, positions = arm_series(kit, states)
    later = np.flatnonzero(stamps >= after_stamp)
    if not len(later):
        raise Failed("no joint state stamped after the result: where the arm ended is unknown")
    return float(np.abs(positions[later[0]] - last_point).max())


def trajectory_tracking(kit: Kit) -> Outcome:
    m = watched_motion(kit)
    stamps, positions = arm_series(kit, m.states)
    errors = _errors(stamps, positions, m.trajectory, m.start_stamp)
    end = _final_error(kit, m.states, m.result.stamp, m.trajectory.positions[-1])
    return _judge_tracking(kit, errors, end, f"a {m.trajectory.duration:g} s turn of {kit.motion_joint}")


def trajectory_timing(kit: Kit) -> Outcome:
    s = kit.settings
    m = watched_motion(kit)
    planned = m.trajectory.duration
    robot, wall = m.result.stamp - m.start_stamp, m.result_at - m.accepted
    ratios = {"robot": robot / planned, "wall": wall / planned}
    worst = max(ratios, key=lambda k: abs(ratios[k] - 1))
    detail = (f"the {planned:g} s trajectory ran {robot:.3f} s on the robot's clock and {wall:.3f} s on the wall "
              f"clock (reply to result)")
    figures = {"planned_s": planned, "robot_s": robot, "wall_s": wall}
    if abs(ratios[worst] - 1) > s.timing_tolerance:
        pace = "faster" if ratios[worst] < 1 else "slower"
        raise Failed(f"the motion ran {ratios[worst]:.3g} x its trajectory's duration on the {worst} clock "
                     f"({pace} than its timing): {detail}", ratios[worst], figures)
    return Outcome(ratios[worst], detail, figures=figures)


def velocity_measured(kit: Kit) -> Outcome:
    s = kit.settings
    m = watched_motion(kit)
    stamps, positions = arm_series(kit, m.states)
    inside = (stamps >= m.start_stamp - s.velocity_window_s) & (stamps <= m.result.stamp + s.velocity_window_s)
    stamps, positions = stamps[inside], positions[inside]
    # Over velocity_window_s: each state against the first one at least that much later.
    later = np.searchsorted(stamps, stamps + s.velocity_window_s)
    pairs = np.flatnonzero(later < len(stamps))
    if len(pairs) < 3:
        raise Failed(f"only {len(pairs)} spans of {s.velocity_window_s:g} s of joint states while the arm moved: "
                     "its speed cannot be measured")
    a, b = pairs, later[pairs]
    speeds = np.abs(positions[b] - positions[a]) / (stamps[b] - stamps[a])[:, None]
    measured = speeds.max(axis=0)
    peak_commanded = np.abs(m.trajectory.velocities).max(axis=0)
    # Positions in an encoder's steps: a span's speed is off by up to a step over the span.
    steps = np.array([position_resolution(positions[:, j]) or 0.0 for j in range(len(kit.arm))])
    allowed = np.minimum(s.velocity_factor * peak_commanded + s.velocity_noise_rad_s + steps / s.velocity_window_s,
                         1.05 * kit.limits.velocity)
    worst = int(np.argmax(measured / allowed))
    reported = [np.abs(a_.message.velocity[[a_.message.names.index(n) for n in kit.arm]]).max()
                for a_ in m.states if len(a_.message.velocity) == len(a_.message.names)]
    detail = (f"{kit.arm[worst]} at most {measured[worst]:.4f} rad/s over {s.velocity_window_s:g} s spans (commanded "
              f"peak {peak_commanded[worst]:.4f}, allowed {allowed[worst]:.4f}"
              + (f" with a {steps[worst] * 1000:.2f} mrad step of its positions" if steps[worst] else "")
              + f", velocity limit "
              f"{kit.limits.velocity[worst]:g}); the joint states' own velocities at most "
              f"{max(reported, default=0.0):.4f} rad/s")
    figures = {"measured_rad_s": measured[worst], "commanded_peak_rad_s": peak_commanded[worst],
               "allowed_rad_s": allowed[worst], "reported_rad_s": max(reported, default=0.0)}
    if measured[worst] > allowed[worst]:
        raise Failed(f"faster than commanded: {detail}", float(measured[worst]), figures)
    return Outcome(float(measured[worst]), detail, figures=figures)


def fit_start(kit: Kit, stamps, positions, segment: JointTrajectory, earliest: float, latest: float) -> float:
    """The start (robot's clock) in [earliest, latest] at which ``segment`` best fits the measured
    positions (the smallest RMS of the largest joint error)."""
    best, best_rms = earliest, np.inf
    for start in np.arange(earliest, latest + FIT_STEP_S / 2, FIT_STEP_S):
        errors = _errors(stamps, positions, segment, start)
        if len(errors) >= 3:
            rms = float(np.sqrt(np.mean(errors ** 2)))
            if rms < best_rms - 1e-12:
                best, best_rms = start, rms
    return best


def pick_place_tracking(kit: Kit) -> Outcome:
    p = executed_pick_place(kit)
    stamps, positions = arm_series(kit, p.states)
    start, errors, starts = p.result.started, [], []
    for number, segment in enumerate(p.segments, start=1):
        if number > 1:
            start = fit_start(kit, stamps, positions, segment, start, start + GRIPPER_EVENT_S + 1.0)
        starts.append(start)
        errors.append(_errors(stamps, positions, segment, start))
        start += segment.duration
    end = _final_error(kit, p.states, p.result.stamp, p.segments[-1].positions[-1])
    gaps = ", ".join(f"{b - a:.2f}" for a, b in zip(starts, starts[1:]))
    outcome = _judge_tracking(kit, np.concatenate(errors), end,
                              f"a pick_place of {kit.motion_joint} (segments starting {gaps} s apart)")
    return outcome
