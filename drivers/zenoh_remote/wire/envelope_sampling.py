"""Which configurations of a trajectory the safety envelope checks (docs/zenoh_protocol.md §8.9).

The path checked is the trajectory's own: the straight joint-space segments between its
consecutive points (what the simulation follows; a spline through the same points and their
velocities, as a robot's controller draws, strays from it by at most ``spline_allowance``).
A turn of dq at joint j moves no point of the arm more than ``reach[j] * |dq|``
(``ArmChain.reach``), so a joint step moves no point more than ``sum_j reach[j] * |dq_j|``. The
samples are chosen so that between two consecutive ones this bound stays within ``max_step``:
a long segment is cut into equal pieces; of many short ones only every point where the bound,
summed along the path, crosses another multiple of ``max_step / 2`` is kept. Every point of
the arm between two checked samples is then within ``max_step / 2`` of where it is at one of
them: the envelope checks each clearance with that much added.

Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CheckedSamples", "checked_samples", "spline_allowance"]

MAX_SAMPLES = 400_000  # a 120 s trajectory at full speed stays below it; more is refused, not checked


@dataclass(frozen=True)
class CheckedSamples:
    """The configurations to check (S x J), and for each the trajectory point it lies after
    (``after``: index i, between points i and i + 1, or the last point itself), its time, and
    whether it is that point itself (``exact``)."""

    positions: np.ndarray
    after: np.ndarray
    times: np.ndarray
    exact: np.ndarray


def checked_samples(times: np.ndarray, positions: np.ndarray, reach: np.ndarray, max_step: float) -> CheckedSamples:
    """The samples of the piecewise-linear path through ``positions`` (N x J) at ``times`` such
    that between consecutive ones no point of the arm moves more than ``max_step`` (metres)."""
    times, positions = np.asarray(times, dtype=float), np.asarray(positions, dtype=float)
    half = max_step / 2.0
    steps = np.abs(np.diff(positions, axis=0)) @ np.asarray(reach, dtype=float)  # bound per segment
    pieces = np.maximum(1, np.ceil(steps / half)).astype(int)
    total = int(pieces.sum()) + 1
    if total > MAX_SAMPLES:
        raise ValueError(f"the trajectory would need {total} checked samples (more than {MAX_SAMPLES})")
    # every piece's start: segment i, fraction k / pieces[i]
    segment = np.repeat(np.arange(len(steps)), pieces)
    first = np.concatenate([[0], np.cumsum(pieces)[:-1]])
    fraction = (np.arange(total - 1) - np.repeat(first, pieces)) / np.repeat(pieces, pieces)
    bound = np.concatenate([[0.0], np.cumsum(np.repeat(steps / pieces, pieces))])  # along the path, at each piece's end
    # keep a piece start when the summed bound enters another bucket of half the step (and the ends)
    bucket = np.floor(bound[:-1] / half)
    keep = np.ones(total - 1, dtype=bool)
    keep[1:] = bucket[1:] != bucket[:-1]
    # ... and the start of every piece that is one of several of a long segment (it alone spans a bucket)
    keep |= np.repeat(pieces > 1, pieces)
    segment, fraction = segment[keep], fraction[keep]
    if len(steps):
        q = positions[segment] + fraction[:, None] * (positions[segment + 1] - positions[segment])
        t = times[segment] + fraction * (times[segment + 1] - times[segment])
    else:
        q, t = np.empty((0, positions.shape[1])), np.empty(0)
    return CheckedSamples(
        positions=np.vstack([q, positions[-1:]]),
        after=np.concatenate([segment, [len(times) - 1]]),
        times=np.concatenate([t, times[-1:]]),
        exact=np.concatenate([fraction == 0.0, [True]]),
    )


def spline_allowance(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray, reach: np.ndarray) -> float:
    """How far (metres) a point of the arm can stray from the piecewise-linear path when the
    controller draws a cubic through each segment's end points and velocities: per joint at
    most 4/27 T (|v0 - m| + |v1 - m|) (m the segment's mean velocity), through ``reach``."""
    dt = np.diff(np.asarray(times, dtype=float))
    if dt.size == 0:
        return 0.0
    mean = np.diff(positions, axis=0) / dt[:, None]
    off = np.abs(velocities[:-1] - mean) + np.abs(velocities[1:] - mean)
    return float(((4.0 / 27.0) * dt[:, None] * off @ np.asarray(reach, dtype=float)).max())
