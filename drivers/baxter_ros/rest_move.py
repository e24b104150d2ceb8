"""The slow, smooth joint-space move ``BaxterRosHardware.recover`` makes to the rest position."""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.types import JointTrajectory

__all__ = ["move_to_rest"]


def move_to_rest(joints: tuple[str, ...], here: np.ndarray, rest: np.ndarray, limits, speed: float) -> JointTrajectory:
    """From ``here`` to ``rest`` (clipped to ``limits``) at ``speed`` (a share of the velocity
    limits) at most, at rest at both ends (a half cosine), at least 0.5 s long."""
    target = np.clip(np.asarray(rest, dtype=float), limits.lower, limits.upper)
    delta = target - here
    duration = max(0.5, float(np.max(np.abs(delta) / (speed * limits.velocity))))
    times = np.linspace(0.0, duration, 50)
    s = 0.5 - 0.5 * np.cos(np.pi * times / duration)
    ds = 0.5 * np.pi / duration * np.sin(np.pi * times / duration)
    dds = 0.5 * (np.pi / duration) ** 2 * np.cos(np.pi * times / duration)
    return JointTrajectory(joints, times, here + np.outer(s, delta), np.outer(ds, delta), np.outer(dds, delta))
