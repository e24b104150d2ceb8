"""Jerk-limited joint trajectories through waypoints, planned offline with ruckig.

The motion stops at every waypoint (zero velocity and acceleration there). Pick-and-place needs
this: the gripper must be at rest above, at and after a grasp or release, and a straight
rest-to-rest segment cannot swing wide of the waypoints the way a blended path can. Phase
synchronization makes all joints follow one scaled profile, so a segment is a straight line in
joint space (half the sideways bow of time synchronization for vertical moves). Ruckig can do that
only when the scaled profile fits every joint's limits: in practice for small pick-and-place moves,
but for long moves mixing joints of different limits it silently uses time synchronization.

Position limits are checked here by hand: the pip build of ruckig has no position limits (and
sends intermediate waypoints to a cloud service, so ``intermediate_positions`` is never used).
A rest-to-rest segment between two in-limit waypoints should not overshoot, but every segment's
``position_extrema`` is checked anyway.

Nothing here knows a robot model: callers pass :class:`JointLimits`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import ruckig

from lfp_baxter.core.errors import CommandRefusedError, MotionError
from lfp_baxter.core.types import JointTrajectory

# Consecutive waypoints closer than this (max |dq|, rad) count as the same: ruckig can fail on
# near-zero moves, and such a segment would add only a millisecond of jitter.
SAME_WAYPOINT_TOLERANCE = 1e-9

# Slack for float round-off when comparing ruckig's extrema with the position limits.
_POSITION_EXTREMA_TOLERANCE = 1e-9

_SYNCHRONIZATIONS = {"phase": ruckig.Synchronization.Phase, "time": ruckig.Synchronization.Time}
_RUCKIG_SUCCESS = (ruckig.Result.Working, ruckig.Result.Finished)


@dataclass(frozen=True)
class JointLimits:
    """Position, velocity, acceleration and jerk limits of named joints (rad, rad/s, ...)."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names:
            raise ValueError("JointLimits needs at least one joint")
        if len(set(names)) != len(names):
            raise ValueError(f"joint names must be unique, got {names}")
        object.__setattr__(self, "names", names)
        for field_name in ("lower", "upper", "velocity", "acceleration", "jerk"):
            values = np.array(getattr(self, field_name), dtype=float)
            if values.shape != (len(names),):
                raise ValueError(
                    f"{field_name} limits must have shape ({len(names)},), got {values.shape}"
                )
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{field_name} limits must be finite, got {values}")
            values.flags.writeable = False  # frozen means frozen, arrays included
            object.__setattr__(self, field_name, values)
        for i in np.flatnonzero(self.lower >= self.upper):
            raise ValueError(
                f"joint {names[i]}: lower limit {self.lower[i]} must be below upper {self.upper[i]}"
            )
        for field_name in ("velocity", "acceleration", "jerk"):
            values = getattr(self, field_name)
            for i in np.flatnonzero(values <= 0):
                raise ValueError(
                    f"joint {names[i]}: {field_name} limit must be positive, got {values[i]}"
                )

    def check_positions(self, q, what: str = "joint positions") -> np.ndarray:
        """Return ``q`` as a float array, or raise CommandRefusedError naming the bad joint."""
        try:
            positions = np.asarray(q, dtype=float)
        except (TypeError, ValueError) as error:
            raise CommandRefusedError(f"{what} are not numbers: {q!r}") from error
        if positions.shape != (len(self.names),):
            raise CommandRefusedError(
                f"{what} must have {len(self.names)} values (joints {', '.join(self.names)}), "
                f"got shape {positions.shape}"
            )
        for i, name in enumerate(self.names):
            value = positions[i]
            if not np.isfinite(value):
                raise CommandRefusedError(f"{what}: joint {name} is {value}, not a finite number")
            if not self.lower[i] <= value <= self.upper[i]:
                raise CommandRefusedError(
                    f"{what}: joint {name} = {value:.6g} rad is outside its limits "
                    f"[{self.lower[i]:.6g}, {self.upper[i]:.6g}]"
                )
        return positions


@dataclass(frozen=True)
class PlannedMotion:
    """A sampled trajectory and the time at which it reaches each given waypoint."""

    trajectory: JointTrajectory
    waypoint_times: np.ndarray  # one per waypoint; the first is 0.0


def plan_through_waypoints(
    waypoints: Sequence[np.ndarray],
    limits: JointLimits,
    sample_dt: float = 0.002,
    synchronization: str = "phase",
) -> PlannedMotion:
    """Plan a motion that starts at rest at the first waypoint and stops at each of the others.

    Each pair of consecutive waypoints gets its own rest-to-rest ruckig segment. Segments are
    sampled every ``sample_dt`` seconds from their start, plus their exact end, so every waypoint
    appears as a sample (at rest). A waypoint within ``SAME_WAYPOINT_TOLERANCE`` of the one before
    it adds no segment and no time. ``synchronization`` is "phase" (straight lines in joint
    space where ruckig can; a segment for which ruckig reports an error is retried with "time")
    or "time".

    Raises CommandRefusedError for a waypoint of the wrong size, not finite or outside the
    position limits, and MotionError if ruckig fails or a segment would leave the limits.
    """
    if not (np.isfinite(sample_dt) and sample_dt > 0):
        raise ValueError(f"sample_dt must be a positive number of seconds, got {sample_dt}")
    if synchronization not in _SYNCHRONIZATIONS:
        raise ValueError(
            f"synchronization must be one of {sorted(_SYNCHRONIZATIONS)}, got {synchronization!r}"
        )
    if len(waypoints) == 0:
        raise CommandRefusedError("a motion needs at least one waypoint")
    targets = [limits.check_positions(q, f"waypoint {i}") for i, q in enumerate(waypoints)]

    dofs = len(limits.names)
    planner = ruckig.Ruckig(dofs)
    inp = ruckig.InputParameter(dofs)
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    # current/target velocity and acceleration stay at their default of zero: rest to rest.

    start = targets[0]
    at_rest = np.zeros((1, dofs))
    # Per segment: sample times (s) and (n, 3, dofs) positions, velocities, accelerations.
    times, states = [np.zeros(1)], [np.stack([start[None], at_rest, at_rest], axis=1)]
    waypoint_times = [0.0]
    t_offset = 0.0
    for index, target in enumerate(targets[1:], start=1):
        if np.max(np.abs(target - start)) < SAME_WAYPOINT_TOLERANCE:
            # Already there: keep planning from where the arm actually is.
            waypoint_times.append(t_offset)
            continue
        inp.current_position = start.tolist()
        inp.target_position = target.tolist()
        segment = _calculate_segment(planner, inp, _SYNCHRONIZATIONS[synchronization], index)
        _check_segment_extrema(segment, limits, t_offset, index)

        duration = segment.duration
        # Grid points strictly inside the segment; one that would land a hair before the end is
        # dropped so the exact end never follows it at a near-zero interval.
        local_times = np.arange(sample_dt, duration - 1e-3 * sample_dt, sample_dt)
        inside = np.array([segment.at_time(t) for t in local_times.tolist()]).reshape(-1, 3, dofs)
        # The end is set exactly: at_time(duration) can differ from the target by round-off.
        end = np.stack([target[None], at_rest, at_rest], axis=1)
        times.append(t_offset + np.append(local_times, duration))
        states.append(np.concatenate([inside, end]))
        t_offset += duration
        waypoint_times.append(t_offset)
        start = target

    all_states = np.concatenate(states)
    trajectory = JointTrajectory(
        joint_names=limits.names,
        times=np.concatenate(times),
        positions=all_states[:, 0],
        velocities=all_states[:, 1],
        accelerations=all_states[:, 2],
    )
    return PlannedMotion(trajectory=trajectory, waypoint_times=np.array(waypoint_times))


def _calculate_segment(
    planner: ruckig.Ruckig,
    inp: ruckig.InputParameter,
    synchronization: ruckig.Synchronization,
    waypoint_index: int,
) -> ruckig.Trajectory:
    """One rest-to-rest segment, retrying with time synchronization if phase fails."""
    attempts = [synchronization]
    if synchronization != ruckig.Synchronization.Time:
        attempts.append(ruckig.Synchronization.Time)
    failures = []
    for attempt in attempts:
        inp.synchronization = attempt
        segment = ruckig.Trajectory(inp.degrees_of_freedom)
        try:
            result = planner.calculate(inp, segment)
        except ruckig.RuckigError as error:  # invalid input is raised, not returned
            failures.append(f"{attempt.name}: {str(error).strip()}")
            continue
        if result in _RUCKIG_SUCCESS:
            return segment
        failures.append(f"{attempt.name}: {result.name}")
    raise MotionError(
        f"ruckig could not plan the segment to waypoint {waypoint_index}: {'; '.join(failures)}"
    )


def _check_segment_extrema(
    segment: ruckig.Trajectory, limits: JointLimits, t_offset: float, waypoint_index: int
) -> None:
    for i, extremum in enumerate(segment.position_extrema):
        name, lower, upper = limits.names[i], limits.lower[i], limits.upper[i]
        if extremum.min < lower - _POSITION_EXTREMA_TOLERANCE:
            raise MotionError(
                f"segment to waypoint {waypoint_index}: joint {name} reaches {extremum.min:.6g} "
                f"rad at t = {t_offset + extremum.t_min:.3f} s, below its limit {lower:.6g}"
            )
        if extremum.max > upper + _POSITION_EXTREMA_TOLERANCE:
            raise MotionError(
                f"segment to waypoint {waypoint_index}: joint {name} reaches {extremum.max:.6g} "
                f"rad at t = {t_offset + extremum.t_max:.3f} s, above its limit {upper:.6g}"
            )


def check_trajectory_within_limits(
    trajectory: JointTrajectory, limits: JointLimits, tolerance: float = 1e-6
) -> None:
    """Raise MotionError if any sample exceeds a position, velocity or acceleration limit.

    Quantities are checked in that order; the error names the first violated quantity, the joint
    and the time of its worst violation.
    """
    if tuple(trajectory.joint_names) != limits.names:
        raise MotionError(
            f"trajectory joints {trajectory.joint_names} do not match the limits' {limits.names}"
        )
    position_excess = np.maximum(
        trajectory.positions - limits.upper, limits.lower - trajectory.positions
    )
    excesses = {
        "position": (position_excess, trajectory.positions, "rad"),
        "velocity": (
            np.abs(trajectory.velocities) - limits.velocity, trajectory.velocities, "rad/s"
        ),
        "acceleration": (
            np.abs(trajectory.accelerations) - limits.acceleration,
            trajectory.accelerations,
            "rad/s^2",
        ),
    }
    for quantity, (excess, values, unit) in excesses.items():
        sample, joint = np.unravel_index(np.argmax(excess), excess.shape)
        if excess[sample, joint] > tolerance:
            raise MotionError(
                f"{quantity} of joint {limits.names[joint]} is {values[sample, joint]:.6g} {unit} "
                f"at t = {trajectory.times[sample]:.4f} s, over its limit by "
                f"{excess[sample, joint]:.3g} {unit}"
            )
