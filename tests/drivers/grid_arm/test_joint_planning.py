"""Jerk-limited waypoint motions: limits hold everywhere, waypoints are reached at rest."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig

from lfp_baxter.core.errors import CommandRefusedError, MotionError
from lfp_baxter.drivers.grid_arm.motion.joint_planning import (
    JointLimits,
    _calculate_segment,
    _check_segment_extrema,
    check_trajectory_within_limits,
    plan_through_waypoints,
)
from lfp_baxter.core.types import JointTrajectory

from tests.support.arm_limits import LIMITS, NAMES  # noqa: E402
TOL = 1e-6


def random_waypoints(seed: int, count: int = 7) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(LIMITS.lower, LIMITS.upper) for _ in range(count)]


def assert_within_limits_between_samples(trajectory: JointTrajectory) -> None:
    """Finite differences are interval averages of the derivative, so they obey the same limits."""
    dt = np.diff(trajectory.times)[:, None]
    mean_velocity = np.diff(trajectory.positions, axis=0) / dt
    mean_acceleration = np.diff(trajectory.velocities, axis=0) / dt
    mean_jerk = np.diff(trajectory.accelerations, axis=0) / dt
    assert np.all(np.abs(mean_velocity) <= LIMITS.velocity + TOL)
    assert np.all(np.abs(mean_acceleration) <= LIMITS.acceleration + TOL)
    assert np.all(np.abs(mean_jerk) <= LIMITS.jerk + TOL)
    # The sampled velocities and accelerations really are the derivatives (trapezoid rule).
    v, a = trajectory.velocities, trajectory.accelerations
    assert np.allclose(
        np.diff(trajectory.positions, axis=0), dt * (v[1:] + v[:-1]) / 2, rtol=0,
        atol=float(dt.max()) ** 3 * LIMITS.jerk.max() / 12 + 1e-12,
    )
    assert np.allclose(
        np.diff(v, axis=0), dt * (a[1:] + a[:-1]) / 2, rtol=0,
        atol=float(dt.max()) ** 2 * LIMITS.jerk.max(),
    )


@pytest.mark.parametrize("seed", range(8))
def test_limits_hold_at_samples_and_between(seed: int) -> None:
    waypoints = random_waypoints(seed)
    for sample_dt in (0.002, 0.0002):
        trajectory = plan_through_waypoints(waypoints, LIMITS, sample_dt=sample_dt).trajectory
        assert np.all(trajectory.positions >= LIMITS.lower - TOL)
        assert np.all(trajectory.positions <= LIMITS.upper + TOL)
        assert np.all(np.abs(trajectory.velocities) <= LIMITS.velocity + TOL)
        assert np.all(np.abs(trajectory.accelerations) <= LIMITS.acceleration + TOL)
        check_trajectory_within_limits(trajectory, LIMITS)
        assert_within_limits_between_samples(trajectory)
        assert np.max(np.diff(trajectory.times)) <= sample_dt + 1e-12
    # Random moves are big enough that some joint actually uses its velocity limit.
    assert np.any(np.abs(trajectory.velocities) > 0.99 * LIMITS.velocity)


def test_sampling_rate_does_not_change_the_motion() -> None:
    waypoints = random_waypoints(11)
    coarse = plan_through_waypoints(waypoints, LIMITS, sample_dt=0.01)
    fine = plan_through_waypoints(waypoints, LIMITS, sample_dt=0.001)
    assert np.allclose(coarse.waypoint_times, fine.waypoint_times, rtol=0, atol=1e-12)
    # Coarse samples lie on the fine trajectory (coarse grid times are on the fine grid too).
    on_fine = np.array([fine.trajectory.sample(t) for t in coarse.trajectory.times])
    assert np.allclose(on_fine, coarse.trajectory.positions, rtol=0, atol=1e-9)


def test_each_waypoint_reached_exactly_at_its_time_at_rest() -> None:
    waypoints = random_waypoints(3)
    motion = plan_through_waypoints(waypoints, LIMITS)
    trajectory = motion.trajectory
    assert motion.waypoint_times.shape == (len(waypoints),)
    assert motion.waypoint_times[0] == 0.0
    assert np.all(np.diff(motion.waypoint_times) > 0.1)
    assert motion.waypoint_times[-1] == trajectory.duration
    for waypoint, t in zip(waypoints, motion.waypoint_times):
        (index,) = np.flatnonzero(trajectory.times == t)
        assert np.array_equal(trajectory.positions[index], waypoint)
        assert np.all(trajectory.velocities[index] == 0.0)
        assert np.all(trajectory.accelerations[index] == 0.0)
    # Between waypoints it moves.
    middle = np.searchsorted(trajectory.times, motion.waypoint_times[1] / 2)
    assert np.max(np.abs(trajectory.velocities[middle])) > 0.1


def test_starts_and_ends_at_rest() -> None:
    waypoints = random_waypoints(5, count=3)
    trajectory = plan_through_waypoints(waypoints, LIMITS).trajectory
    assert trajectory.times[0] == 0.0
    assert np.array_equal(trajectory.positions[0], waypoints[0])
    assert np.array_equal(trajectory.positions[-1], waypoints[-1])
    for index in (0, -1):
        assert np.all(trajectory.velocities[index] == 0.0)
        assert np.all(trajectory.accelerations[index] == 0.0)
    # Near the ends it is still almost at rest (jerk-limited: velocity grows like t^2).
    assert np.max(np.abs(trajectory.velocities[1])) < LIMITS.jerk.max() * 0.002**2
    assert np.max(np.abs(trajectory.velocities[-2])) < LIMITS.jerk.max() * 0.002**2


def test_waypoints_on_the_position_limits_are_fine() -> None:
    motion = plan_through_waypoints([LIMITS.lower, LIMITS.upper, LIMITS.lower], LIMITS)
    check_trajectory_within_limits(motion.trajectory, LIMITS, tolerance=0.0)


def test_phase_synchronization_moves_in_straight_lines() -> None:
    # Shoulder and elbow joints share their limits, so ruckig can always phase-synchronize them.
    # (With mixed limits and long moves it silently falls back to time synchronization.)
    start = np.array([-0.5, -0.8, 1.0, 0.6, 0.0, 0.3, 0.0])
    goal = start + np.array([0.9, 0.3, -1.2, 0.5, 0.0, 0.0, 0.0])
    direction = (goal - start) / np.linalg.norm(goal - start)

    def largest_bow(synchronization: str) -> float:
        positions = plan_through_waypoints(
            [start, goal], LIMITS, synchronization=synchronization
        ).trajectory.positions
        offsets = positions - start
        sideways = offsets - np.outer(offsets @ direction, direction)
        return float(np.max(np.linalg.norm(sideways, axis=1)))

    assert largest_bow("phase") < 1e-9
    assert largest_bow("time") > 1e-3


def test_falls_back_to_time_synchronization_when_phase_fails() -> None:
    class PhaseFails:
        def __init__(self) -> None:
            self.planner = ruckig.Ruckig(len(NAMES))
            self.tried: list[ruckig.Synchronization] = []

        def calculate(self, inp, trajectory):
            self.tried.append(inp.synchronization)
            if inp.synchronization == ruckig.Synchronization.Phase:
                return ruckig.Result.ErrorSynchronizationCalculation
            return self.planner.calculate(inp, trajectory)

    start, goal = random_waypoints(9, count=2)
    inp = ruckig.InputParameter(len(NAMES))
    inp.current_position, inp.target_position = start.tolist(), goal.tolist()
    inp.max_velocity = LIMITS.velocity.tolist()
    inp.max_acceleration = LIMITS.acceleration.tolist()
    inp.max_jerk = LIMITS.jerk.tolist()
    planner = PhaseFails()
    segment = _calculate_segment(planner, inp, ruckig.Synchronization.Phase, waypoint_index=1)
    assert planner.tried == [ruckig.Synchronization.Phase, ruckig.Synchronization.Time]
    assert np.allclose(segment.at_time(segment.duration)[0], goal, rtol=0, atol=1e-12)


def test_ruckig_failure_raises_motion_error() -> None:
    class AlwaysFails:
        def calculate(self, inp, trajectory):
            return ruckig.Result.ErrorExecutionTimeCalculation

    inp = ruckig.InputParameter(len(NAMES))
    with pytest.raises(MotionError, match="waypoint 4.*ErrorExecutionTimeCalculation"):
        _calculate_segment(AlwaysFails(), inp, ruckig.Synchronization.Phase, waypoint_index=4)


def test_segment_leaving_the_position_limits_raises_motion_error() -> None:
    inp = ruckig.InputParameter(len(NAMES))
    inp.current_position = [0.0] * 7
    inp.target_position = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    inp.max_velocity = LIMITS.velocity.tolist()
    inp.max_acceleration = LIMITS.acceleration.tolist()
    inp.max_jerk = LIMITS.jerk.tolist()
    segment = ruckig.Trajectory(len(NAMES))
    assert ruckig.Ruckig(len(NAMES)).calculate(inp, segment) == ruckig.Result.Working
    tight = JointLimits(
        NAMES, LIMITS.lower, np.where(np.arange(7) == 3, 0.5, LIMITS.upper),
        LIMITS.velocity, LIMITS.acceleration, LIMITS.jerk,
    )
    _check_segment_extrema(segment, LIMITS, t_offset=0.0, waypoint_index=1)  # fits
    with pytest.raises(MotionError, match="right_e1.*above its limit 0.5"):
        _check_segment_extrema(segment, tight, t_offset=0.0, waypoint_index=1)


@pytest.mark.parametrize(
    ("joint", "value", "message"),
    [
        (3, 2.7, r"waypoint 1: joint right_e1 = 2.7 rad is outside its limits \[-0.05, 2.618\]"),
        (1, -2.2, r"waypoint 1: joint right_s1 = -2.2 rad is outside"),
        (5, np.nan, r"waypoint 1: joint right_w1 is nan, not a finite number"),
        (0, np.inf, r"waypoint 1: joint right_s0 is inf"),
    ],
)
def test_bad_waypoint_is_refused_naming_the_joint(joint: int, value: float, message: str) -> None:
    good, bad = random_waypoints(1, count=2)
    bad[joint] = value
    with pytest.raises(CommandRefusedError, match=message):
        plan_through_waypoints([good, bad, good], LIMITS)


def test_waypoint_of_wrong_dimension_is_refused() -> None:
    (good,) = random_waypoints(2, count=1)
    with pytest.raises(CommandRefusedError, match=r"waypoint 1 must have 7 values.*shape \(6,\)"):
        plan_through_waypoints([good, good[:6]], LIMITS)
    with pytest.raises(CommandRefusedError, match="at least one waypoint"):
        plan_through_waypoints([], LIMITS)


def test_bad_planning_options_are_rejected() -> None:
    waypoints = random_waypoints(4, count=2)
    with pytest.raises(ValueError, match="synchronization"):
        plan_through_waypoints(waypoints, LIMITS, synchronization="none")
    with pytest.raises(ValueError, match="sample_dt"):
        plan_through_waypoints(waypoints, LIMITS, sample_dt=0.0)


def test_check_trajectory_catches_a_too_fast_trajectory() -> None:
    times = np.linspace(0.0, 0.5, 51)
    positions = np.zeros((len(times), 7))
    velocities = np.zeros_like(positions)
    velocities[10:40, 1] = -2.0  # right_s1 at 2 rad/s, over its 1.5 rad/s limit
    velocities[25, 1] = -2.5  # the worst moment
    positions[:, 1] = np.concatenate([[0.0], np.cumsum(velocities[1:, 1] * np.diff(times))])
    trajectory = JointTrajectory(NAMES, times, positions, velocities, np.zeros_like(positions))
    too_fast = r"velocity of joint right_s1 is -2\.5 rad/s at t = 0\.25"
    with pytest.raises(MotionError, match=too_fast):
        check_trajectory_within_limits(trajectory, LIMITS)
    # Exactly at the limit passes.
    velocities = np.clip(velocities, -1.5, 1.5)
    at_limit = JointTrajectory(NAMES, times, np.zeros_like(positions), velocities, velocities * 0)
    check_trajectory_within_limits(at_limit, LIMITS)


def test_check_trajectory_catches_position_and_acceleration() -> None:
    times = np.array([0.0, 0.1, 0.2])
    positions = np.zeros((3, 7))
    accelerations = np.zeros((3, 7))
    accelerations[2, 6] = 4.0
    trajectory = JointTrajectory(NAMES, times, positions, np.zeros((3, 7)), accelerations)
    with pytest.raises(MotionError, match=r"acceleration of joint right_w2 .* t = 0\.2000"):
        check_trajectory_within_limits(trajectory, LIMITS)
    positions[1, 3] = -0.1  # right_e1 below -0.05
    trajectory = JointTrajectory(NAMES, times, positions, np.zeros((3, 7)), accelerations)
    with pytest.raises(MotionError, match=r"position of joint right_e1 is -0\.1 rad at t = 0\.1"):
        check_trajectory_within_limits(trajectory, LIMITS)


def test_repeated_waypoints_add_no_time() -> None:
    a, b, c = random_waypoints(6, count=3)
    plain = plan_through_waypoints([a, b, c], LIMITS)
    repeated = plan_through_waypoints([a, a, b, b.copy(), b + 1e-12, c, c], LIMITS)
    assert repeated.trajectory.duration == plain.trajectory.duration
    assert np.array_equal(repeated.trajectory.times, plain.trajectory.times)
    assert np.array_equal(repeated.trajectory.positions, plain.trajectory.positions)
    _, t_b, t_c = plain.waypoint_times
    assert np.array_equal(repeated.waypoint_times, [0.0, 0.0, t_b, t_b, t_b, t_c, t_c])

    standing_still = plan_through_waypoints([a, a, a], LIMITS)
    assert standing_still.trajectory.duration == 0.0
    assert len(standing_still.trajectory.times) == 1
    assert np.array_equal(standing_still.trajectory.positions[0], a)
    assert np.array_equal(standing_still.waypoint_times, [0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"lower": [0.0] * 7, "upper": [0.0] * 7}, "joint right_s0: lower limit 0.0 must be below"),
        ({"velocity": [1.5, 1.5, 1.5, 0.0, 4, 4, 4]}, "right_e1: velocity limit must be positive"),
        ({"jerk": [30.0] * 6}, r"jerk limits must have shape \(7,\)"),
        ({"acceleration": [3.5] * 6 + [np.nan]}, "acceleration limits must be finite"),
        ({"names": NAMES[:6] + ("right_s0",)}, "unique"),
    ],
)
def test_joint_limits_are_validated(change: dict, message: str) -> None:
    fields = dict(
        names=NAMES, lower=LIMITS.lower, upper=LIMITS.upper, velocity=LIMITS.velocity,
        acceleration=LIMITS.acceleration, jerk=LIMITS.jerk,
    )
    with pytest.raises(ValueError, match=message):
        JointLimits(**{**fields, **change})
