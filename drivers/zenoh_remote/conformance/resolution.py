"""The joint states' resolution: positions read in an encoder's steps (the SO-101's STS3215 reads
4096 a turn, 1.53 mrad) against positions that change by any amount (a simulation's, a Baxter's).

Read from the positions themselves, as the kit sees them: a joint turning less than a step
between states repeats its position (``joint_state_motion`` counts such a state as new where the
next change is one step), and a speed over a short span is off by up to a step over the span
(``velocity_measured`` allows it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["below_resolution", "position_resolution"]

# A joint's positions are quantized when every change between states is a whole number of the
# smallest one, within this share of it, over at least QUANTIZED_MIN_CHANGES changes.
QUANTIZED_TOLERANCE = 0.02
QUANTIZED_MIN_CHANGES = 5


def position_resolution(values: np.ndarray) -> float | None:
    """The resolution of a joint's successive positions ``values``: the smallest change between
    two of them, if every change is a whole number of it (an encoder's ticks: the SO-101's
    STS3215 reads 4096 a turn); None where they change by any amount (continuous positions) or
    change too seldom to tell."""
    changes = np.abs(np.diff(np.asarray(values, dtype=float)))
    changes = changes[changes > 0]
    if len(changes) < QUANTIZED_MIN_CHANGES:
        return None
    step = float(changes.min())
    steps = changes / step
    return step if np.all(np.abs(steps - np.round(steps)) <= QUANTIZED_TOLERANCE) else None


def below_resolution(values: np.ndarray, unchanged: np.ndarray, step: float) -> np.ndarray:
    """Which states of ``unchanged`` (bool, one per value) repeat the joint's position only
    because it had not moved a whole ``step`` yet: the next change of ``values`` after each is
    one step (a bridge that re-stamps an old state shows the motion since in one jump of more).
    After the last change, whose next is not seen: those no more than one longer in a run than the
    run before it (the joint turning no slower; a position frozen for good is not excused)."""
    values = np.asarray(values, dtype=float)
    changes = np.flatnonzero(np.diff(values) != 0) + 1  # where a value differs from the one before
    excused = np.zeros(len(values), dtype=bool)
    for i in np.flatnonzero(unchanged):
        later = changes[changes > i]
        if len(later):
            excused[i] = abs(values[later[0]] - values[i]) <= step * (1 + QUANTIZED_TOLERANCE)
    if len(changes) >= 2:
        last, before_last = changes[-1], changes[-2]
        excused[last + 1:last + 1 + (last - before_last)] |= unchanged[last + 1:last + 1 + (last - before_last)]
    return excused
