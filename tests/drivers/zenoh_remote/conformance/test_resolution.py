"""Positions in an encoder's steps: their resolution, and a state that repeats the position because
the joint has not turned a whole step yet (new) against one re-stamped by a bridge (not)."""

import numpy as np

from lfp_baxter.drivers.zenoh_remote.conformance.resolution import below_resolution, position_resolution

TICK = 2 * np.pi / 4096  # the SO-101's STS3215


def encoder(turn: np.ndarray) -> np.ndarray:
    """``turn`` (rad) read in whole ticks, from a shaft zero that is not a tick's edge."""
    return np.floor(turn / TICK + 0.37) * TICK


def test_an_encoders_steps_are_its_resolution_continuous_positions_have_none():
    slow = np.linspace(0.0, 0.0173, 45)  # the kit's turn: about a quarter tick a state
    assert abs(position_resolution(encoder(slow)) - TICK) < 1e-12
    cosine = 0.025 * (1 - np.cos(np.pi * np.linspace(0.1, 1.0, 45) / 2.5))  # a simulation's
    assert position_resolution(cosine) is None
    assert position_resolution(encoder(np.linspace(0.0, 3 * TICK, 45))) is None  # too few changes to tell
    frozen = cosine.copy()
    frozen[1::2] = frozen[0:-1:2]  # every other state a copy with a new stamp
    assert position_resolution(frozen) is None


def test_a_state_unchanged_below_a_step_is_new_a_restamped_one_is_not():
    read = encoder(np.linspace(0.0, 0.0173, 45))
    unchanged = np.r_[False, np.diff(read) == 0]
    assert unchanged.sum() > 30
    excused = below_resolution(read, unchanged, TICK)
    assert excused[unchanged].all()  # each run ends in one tick; the last no longer than the one before
    # Positions frozen for good, with new stamps: the run after the last change is not all excused.
    frozen = np.r_[read[:20], np.full(25, read[19])]
    frozen_unchanged = np.r_[False, np.diff(frozen) == 0]
    frozen_excused = below_resolution(frozen, frozen_unchanged, TICK)
    assert frozen_excused[:19][frozen_unchanged[:19]].all() and frozen_excused[20:].sum() < 6
    # A bridge that sends every fourth reading, re-stamped in between, while the joint turns two
    # ticks a state: each run ends in a jump of eight.
    fast = encoder(np.linspace(0.0, 90 * TICK, 45))
    stale = np.repeat(fast[::4], 4)[:45]
    stale_unchanged = np.r_[False, np.diff(stale) == 0]
    assert not below_resolution(stale, stale_unchanged, TICK).any()
