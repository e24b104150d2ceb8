"""The bridge's safety check (docs/zenoh_protocol.md §8): is a well-formed trajectory safe to execute?

It runs on the bridge, against the arm's own limits (never the client's), before anything
moves, and raises :class:`CommandRefused` saying why not. Pure: numpy and the standard library.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, show
from lfp_baxter.drivers.zenoh_remote.wire.messages import SEGMENTS

if TYPE_CHECKING:  # the bridge passes a JointLimits; importing it here would pull in ruckig
    from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits

MAX_TRAJECTORY_DURATION_S = 120.0
VELOCITY_SLACK = 0.05


def check_trajectory_command(
    trajectory: JointTrajectory,
    limits: JointLimits,
    current_position,
    start_tolerance_rad: float,
    max_duration_s: float = MAX_TRAJECTORY_DURATION_S,
    velocity_slack: float = VELOCITY_SLACK,
) -> None:
    """Refuse, with CommandRefused saying why, a trajectory the arm must not execute.

    ``limits`` is a :class:`lfp_baxter.drivers.grid_arm.motion.joint_planning.JointLimits` of the arm (anything with its
    ``names``, ``lower``, ``upper``, ``velocity`` and ``check_positions`` will do);
    ``current_position`` the measured positions of ``limits.names`` (rad). In order:

    1. the joint names equal the limits' names, in order;
    2. the duration is positive (more than one point) and at most ``max_duration_s``;
    3. every point lies within the position limits (JointLimits.check_positions);
    4. every given velocity is within the velocity limit plus ``velocity_slack`` (5 %);
    5. so is the finite-difference velocity between consecutive points;
    6. every acceleration is finite;
    7. the first point is within ``start_tolerance_rad`` of ``current_position`` on every
       joint: the arm must not jump to a discontinuous command.
    """
    if not (isinstance(start_tolerance_rad, (int, float)) and math.isfinite(start_tolerance_rad)
            and start_tolerance_rad >= 0):
        raise ValueError(f"start_tolerance_rad must be a finite number >= 0, got {start_tolerance_rad!r}")
    if not (math.isfinite(max_duration_s) and max_duration_s > 0):
        raise ValueError(f"max_duration_s must be a positive number, got {max_duration_s!r}")
    if not (math.isfinite(velocity_slack) and velocity_slack >= 0):
        raise ValueError(f"velocity_slack must be a finite number >= 0, got {velocity_slack!r}")
    if not isinstance(trajectory, JointTrajectory):
        raise CommandRefused(f"expected a JointTrajectory, got {type(trajectory).__name__}")
    names = tuple(limits.names)
    if tuple(trajectory.joint_names) != names:
        raise CommandRefused(
            f"trajectory joints {list(trajectory.joint_names)} are not the arm's joints {list(names)} "
            "(same names, same order)")
    times, positions = trajectory.times, trajectory.positions
    duration = trajectory.duration
    if not duration > 0:
        raise CommandRefused("trajectory has a single point (duration 0 s): nothing to execute")
    if duration > max_duration_s:
        raise CommandRefused(f"trajectory lasts {duration:.3f} s, longer than the {max_duration_s:g} s allowed")

    lower, upper = np.asarray(limits.lower, dtype=float), np.asarray(limits.upper, dtype=float)
    outside = ~np.isfinite(positions) | (positions < lower) | (positions > upper)
    if outside.any():
        i = int(np.flatnonzero(outside.any(axis=1))[0])
        what = f"trajectory point {i} (t = {times[i]:.4f} s)"
        try:
            limits.check_positions(positions[i], what)
        except CommandRefusedError as error:
            raise CommandRefused(str(error)) from None
        raise CommandRefused(f"{what} is outside the position limits")  # check_positions disagreed

    allowed = np.asarray(limits.velocity, dtype=float) * (1.0 + velocity_slack)
    slack = f"{velocity_slack:.0%}"
    velocities = trajectory.velocities
    _refuse_excess(np.where(np.isfinite(velocities), np.abs(velocities), np.inf) - allowed, velocities,
                   limits, allowed, slack, lambda i: f"at t = {times[i]:.4f} s", "velocity")
    differences = np.diff(positions, axis=0) / np.diff(times)[:, None]
    _refuse_excess(np.abs(differences) - allowed, differences, limits, allowed, slack,
                   lambda i: f"between t = {times[i]:.4f} and {times[i + 1]:.4f} s",
                   "finite-difference velocity")
    bad = np.argwhere(~np.isfinite(trajectory.accelerations))
    if len(bad):
        i, j = (int(k) for k in bad[0])
        raise CommandRefused(f"acceleration of joint {names[j]} at t = {times[i]:.4f} s is "
                             f"{trajectory.accelerations[i, j]}, not a finite number")

    try:
        current = np.asarray(current_position, dtype=float)
    except (TypeError, ValueError):
        raise CommandRefused(f"current position {show(current_position)} is not numbers") from None
    if current.shape != (len(names),) or not np.all(np.isfinite(current)):
        raise CommandRefused(
            f"current position must be {len(names)} finite values (joints {', '.join(names)}), "
            f"got {show(current_position)}: cannot check where the trajectory starts")
    jump = np.abs(positions[0] - current)
    j = int(np.argmax(jump))
    if jump[j] > start_tolerance_rad:
        raise CommandRefused(
            f"discontinuous command: trajectory starts {jump[j]:.4f} rad from the current position of "
            f"joint {names[j]} ({positions[0, j]:.4f} vs {current[j]:.4f} rad; "
            f"at most {start_tolerance_rad:g} rad allowed)")


def _refuse_excess(excess, values, limits, allowed, slack, when, quantity) -> None:
    if excess.size == 0:
        return
    i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    if excess[i, j] > 0:
        raise CommandRefused(
            f"{quantity} of joint {limits.names[j]} is {values[i, j]:.6g} rad/s {when(i)}, over the "
            f"{allowed[j]:.6g} rad/s allowed (its limit {float(limits.velocity[j]):.6g} rad/s + {slack})")


SEGMENT_JOIN_TOLERANCE_RAD = 1e-6  # a segment starts exactly where the one before it ends
AT_REST_RAD_S = 1e-6  # the gripper acts with the arm at rest: the segment before it ends at zero velocity


def check_pick_place_command(
    segments,
    limits: JointLimits,
    current_position,
    start_tolerance_rad: float,
    max_duration_s: float = MAX_TRAJECTORY_DURATION_S,
    velocity_slack: float = VELOCITY_SLACK,
    names: tuple[str, ...] = SEGMENTS,
) -> None:
    """Refuse, with CommandRefused naming the segment, a pick-and-place the arm must not execute.

    Every segment up front, before anything moves (§8): each passes
    :func:`check_trajectory_command` (the first from ``current_position`` within
    ``start_tolerance_rad``); each later one starts where the one before it ends (within
    SEGMENT_JOIN_TOLERANCE_RAD on every joint); and each segment the gripper acts after (all but
    the last) ends at rest.
    """
    segments = tuple(segments)
    if len(segments) != len(names):
        raise CommandRefused(f"a pick-and-place has {len(names)} segments, got {len(segments)}")
    for k, segment in enumerate(segments):
        label = f"segment {k + 1} ({names[k]})"
        if k == 0:
            start, tolerance = current_position, start_tolerance_rad
        else:
            if not isinstance(segment, JointTrajectory):
                raise CommandRefused(f"{label}: expected a JointTrajectory, got {type(segment).__name__}")
            before = segments[k - 1].positions[-1]
            jump = np.abs(segment.positions[0] - before)
            j = int(np.argmax(jump))
            if not jump[j] <= SEGMENT_JOIN_TOLERANCE_RAD:
                raise CommandRefused(
                    f"discontinuous pick-and-place: {label} starts {jump[j]:.6g} rad from where segment {k} "
                    f"({names[k - 1]}) ends, on joint {limits.names[j]} ({segment.positions[0, j]:.6f} vs "
                    f"{before[j]:.6f} rad; at most {SEGMENT_JOIN_TOLERANCE_RAD:g} rad allowed)")
            start, tolerance = before, SEGMENT_JOIN_TOLERANCE_RAD
        try:
            check_trajectory_command(segment, limits, start, tolerance, max_duration_s, velocity_slack)
        except CommandRefused as error:
            raise CommandRefused(f"{label}: {error}") from None
        if k < len(segments) - 1:
            moving = np.abs(segment.velocities[-1])
            j = int(np.argmax(moving))
            if moving[j] > AT_REST_RAD_S:
                raise CommandRefused(
                    f"{label} ends with joint {limits.names[j]} moving at {segment.velocities[-1, j]:.6g} rad/s: "
                    "the gripper acts after it, with the arm at rest")
