"""A trajectory as a stream of servo goals: its points sampled at a fixed rate, each sync-written
as the servos' goals, the measured positions read back after each write and held to the goals.

``GoalStream`` is the loop ``So101Hardware.follow`` and ``pick_place`` run; it knows nothing of
the bus (the hardware gives it ``write`` and ``read``), so its timing and its bounds are in one
place:

* every ``period_s`` (1 / rate: 20 ms at 50 Hz) the goal is the trajectory's point at the time
  elapsed on the host's monotonic clock; a late tick is not made up (the next goal is the point
  of its own time, so a slow host shows as a coarser stream, never a slower motion);
* after each write the servos are read; a joint further than ``tracking_limit_rad`` from the goal
  written one tick before has not followed (a stalled or limp servo): ``MotionError``;
* after the last point the last goal is held until every joint is within ``arrival_tolerance_rad``
  of it, at most ``settle_timeout_s``: otherwise ``MotionError``.
* ``events`` (trajectory time, {joint: radians}) add goals for other joints (the gripper) from
  their time on, in the same sync write as the arm's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.errors import MotionError
from lfp_baxter.core.types import JointTrajectory

__all__ = ["GoalStream", "StreamResult"]


@dataclass(frozen=True)
class StreamResult:
    """How a stream ended: ``completed`` (False: stopped at trajectory time ``stopped_at``),
    the measured positions at every tick (``times`` on the host's clock, ``positions`` by the
    stream's joints)."""

    completed: bool
    stopped_at: float
    times: np.ndarray
    positions: np.ndarray


@dataclass
class GoalStream:
    """``joints``: the trajectory's joints; ``write(goals)`` sync-writes {joint: radians};
    ``read()`` returns the measured {joint: radians} (the trajectory's joints at least)."""

    joints: tuple[str, ...]
    write: Callable[[Mapping[str, float]], None]
    read: Callable[[], Mapping[str, float]]
    period_s: float = 0.02
    tracking_limit_rad: float = 0.2
    arrival_tolerance_rad: float = 0.015
    settle_timeout_s: float = 1.0
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep

    def run(self, trajectory: JointTrajectory, keep_going: Callable[[], bool],
            events: Sequence[tuple[float, Mapping[str, float]]] = (),
            on_tick: Callable[[float, Mapping[str, float]], None] | None = None) -> StreamResult:
        """Stream ``trajectory`` from now; ``keep_going()`` asked before every tick (False: the
        stream ends, the caller holds the arm). ``on_tick(t, measured)`` after every read."""
        pending = sorted(events, key=lambda e: e[0])
        extra: dict[str, float] = {}
        times, positions = [], []
        start = self.clock()
        previous_goal: np.ndarray | None = None
        tick = 0
        while True:
            t = self.clock() - start
            if not keep_going():
                return self._result(False, min(t, trajectory.duration), times, positions)
            while pending and pending[0][0] <= t:
                extra.update(pending.pop(0)[1])
            goal = trajectory.sample(t)
            self.write({**dict(zip(self.joints, goal)), **extra})
            measured = self.read()
            now = self.clock()
            q = np.array([measured[j] for j in self.joints])
            times.append(now)
            positions.append(q)
            if on_tick is not None:
                on_tick(t, measured)
            if previous_goal is not None:
                self._check_tracking(q, previous_goal, t)
            previous_goal = goal
            if t >= trajectory.duration:
                break
            tick += 1
            self.sleep(max(0.0, start + tick * self.period_s - self.clock()))
        for _, goals in pending:  # an event at the very end (none in a planned motion)
            extra.update(goals)
        final = trajectory.positions[-1]
        deadline = self.clock() + self.settle_timeout_s
        while True:
            error = np.abs(q - final)
            if error.max() <= self.arrival_tolerance_rad:
                return self._result(True, trajectory.duration, times, positions)
            if self.clock() >= deadline:
                worst = int(np.argmax(error))
                raise MotionError(f"{self.joints[worst]} stopped {error[worst]:.4f} rad from the trajectory's end "
                                  f"(at most {self.arrival_tolerance_rad:g} rad within {self.settle_timeout_s:g} s): "
                                  f"the servo did not follow")
            if not keep_going():
                return self._result(False, trajectory.duration, times, positions)
            self.sleep(self.period_s)
            self.write({**dict(zip(self.joints, final)), **extra})
            measured = self.read()
            q = np.array([measured[j] for j in self.joints])
            times.append(self.clock())
            positions.append(q)

    def _check_tracking(self, measured: np.ndarray, goal: np.ndarray, t: float) -> None:
        error = np.abs(measured - goal)
        worst = int(np.argmax(error))
        if not np.isfinite(error[worst]) or error[worst] > self.tracking_limit_rad:
            raise MotionError(f"{self.joints[worst]} is {error[worst]:.3f} rad from its goal at t = {t:.2f} s "
                              f"(at most {self.tracking_limit_rad:g} rad): the servo did not follow")

    @staticmethod
    def _result(completed: bool, stopped_at: float, times, positions) -> StreamResult:
        n = len(positions[0]) if positions else 0
        return StreamResult(completed, float(stopped_at), np.array(times, dtype=float),
                            np.array(positions, dtype=float).reshape(len(positions), n))
