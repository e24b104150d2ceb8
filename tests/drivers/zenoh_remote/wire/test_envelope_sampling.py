"""wire/envelope_sampling.py: between two checked samples the bound on how far any point of the
arm moves stays within the step; dense trajectories are thinned, sparse ones filled in."""

import numpy as np
import pytest

from lfp_baxter.drivers.zenoh_remote.wire.envelope_sampling import MAX_SAMPLES, checked_samples, spline_allowance
from lfp_baxter.robots.collision_model import load_collision_model
from lfp_baxter.robots.description import load_robot

REACH = load_collision_model(load_robot().collision_model_file).arms["right"].reach()
STEP = 0.004


def _path_bound_between(samples, times, positions):
    """The bound (sum_j reach_j |dq_j| along the piecewise-linear path) between consecutive samples."""
    dense_t = np.union1d(times, samples.times)
    dense_q = np.stack([np.interp(dense_t, times, positions[:, j]) for j in range(positions.shape[1])], axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(dense_q, axis=0)) @ REACH)])
    at = cumulative[np.searchsorted(dense_t, samples.times)]
    return np.diff(at)


@pytest.mark.parametrize("points, duration", [(1000, 2.0), (6, 3.0), (300, 0.6)])
def test_no_point_moves_more_than_the_step_between_checked_samples(points, duration):
    rng = np.random.default_rng(points)
    times = np.linspace(0.0, duration, points)
    waypoints = rng.uniform(-1.0, 1.0, (5, 7))
    positions = np.stack([np.interp(times, np.linspace(0, duration, 5), waypoints[:, j]) for j in range(7)], axis=1)
    samples = checked_samples(times, positions, REACH, STEP)
    assert samples.times[0] == 0.0 and samples.times[-1] == duration and np.all(np.diff(samples.times) > 0)
    np.testing.assert_allclose(samples.positions[[0, -1]], positions[[0, -1]])
    between = _path_bound_between(samples, times, positions)
    assert between.max() <= STEP + 1e-12
    total = (np.abs(np.diff(positions, axis=0)) @ REACH).sum()
    assert len(samples.times) <= 2 * total / STEP + points + 2  # thinned: no more than the step asks for
    # samples that are the trajectory's own points say so, the others lie after the point named
    exact = samples.exact
    np.testing.assert_allclose(samples.positions[exact], positions[samples.after[exact]])
    assert np.all(times[samples.after] <= samples.times)


def test_a_dense_trajectory_is_thinned_and_a_sparse_one_filled_in():
    times = np.linspace(0.0, 2.0, 2001)
    positions = np.outer(np.linspace(0, 0.01, 2001), np.ones(7))  # 10 mrad on every joint, 1 ms apart
    thinned = checked_samples(times, positions, REACH, STEP)
    assert len(thinned.times) <= 0.01 * REACH.sum() / (STEP / 2) + 2 < 40  # of 2001 points
    sparse = checked_samples(np.array([0.0, 1.0]), np.array([np.zeros(7), np.ones(7)]), REACH, STEP)
    assert len(sparse.times) > REACH.sum() / STEP  # a radian on every joint in one segment: cut up
    assert sparse.exact[0] and sparse.exact[-1] and not sparse.exact[1:-1].any()


def test_a_trajectory_needing_too_many_samples_is_refused():
    with pytest.raises(ValueError, match="checked samples"):
        checked_samples(np.array([0.0, 1.0]), np.array([np.zeros(7), np.full(7, 1e3)]), REACH, STEP)
    assert MAX_SAMPLES > 120 * 1.5 * REACH.sum() / STEP  # a 2-minute trajectory at full speed fits


def test_the_spline_allowance_is_zero_for_consistent_velocities_and_grows_otherwise():
    times = np.linspace(0, 1, 11)
    positions = np.outer(times, np.ones(7))
    assert spline_allowance(times, positions, np.ones((11, 7)), REACH) == pytest.approx(0.0, abs=1e-12)
    assert spline_allowance(times, positions, np.zeros((11, 7)), REACH) == pytest.approx(
        4 / 27 * 0.1 * 2 * REACH.sum())
