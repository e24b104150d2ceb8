"""What moves the stand-in's servos: the ``ServoPlant`` protocol, and ``FirstOrderPlant`` for the
tests (the lead plugs the MuJoCo SO-101 in behind the same protocol).

A plant works in shaft ticks: the encoder's reading with no homing offset (the servo's memory
applies Homing_Offset on top). Time is the plant's own: ``present()`` is the state now.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Protocol

from lfp_baxter.drivers.so101.sts3215 import MAX_SPEED_TICKS_PER_S

__all__ = ["FirstOrderPlant", "ServoPlant"]


class ServoPlant(Protocol):
    """The motion behind the servos' memory. The stand-in calls it from its one server thread."""

    def set_goals(self, goals: Mapping[int, int]) -> None:
        """New goal positions, shaft ticks by servo id (only those named change)."""

    def present(self) -> dict[int, tuple[int, int, int]]:
        """Every servo's (position in shaft ticks, speed in ticks/s, load in 0.1 % of its maximum)."""

    def torque(self, servo_id: int, on: bool) -> None:
        """Torque on (the servo drives to its goal) or off (limp: it stays where it is put)."""


class FirstOrderPlant:
    """Each servo runs toward its goal at no more than ``speed_ticks_per_s`` (the STS3215's no-load
    speed by default) and settles on it with time constant ``time_constant_s``: its speed is
    ``min(speed limit, distance / time constant)``. No gravity, no load (load reads 0): a servo
    with torque off stays still. Thread-safe."""

    def __init__(self, initial: Mapping[int, int], speed_ticks_per_s: float = MAX_SPEED_TICKS_PER_S,
                 time_constant_s: float = 0.02, clock: Callable[[], float] = time.monotonic) -> None:
        if speed_ticks_per_s <= 0 or time_constant_s <= 0:
            raise ValueError("a plant's speed limit and time constant must be positive")
        self._position = {int(i): float(t) for i, t in initial.items()}
        self._goal = dict(self._position)
        self._speed = dict.fromkeys(self._position, 0.0)
        self._torque = dict.fromkeys(self._position, False)
        self._limit, self._tau, self._clock = float(speed_ticks_per_s), float(time_constant_s), clock
        self._time = clock()
        self._lock = threading.Lock()

    def set_goals(self, goals: Mapping[int, int]) -> None:
        with self._lock:
            self._advance()
            for servo_id, ticks in goals.items():
                self._check(servo_id)
                self._goal[servo_id] = float(ticks)

    def present(self) -> dict[int, tuple[int, int, int]]:
        with self._lock:
            self._advance()
            return {i: (round(self._position[i]), round(self._speed[i]), 0) for i in self._position}

    def torque(self, servo_id: int, on: bool) -> None:
        with self._lock:
            self._advance()
            self._check(servo_id)
            self._torque[servo_id] = bool(on)

    def _check(self, servo_id: int) -> None:
        if servo_id not in self._position:
            raise KeyError(f"the plant has no servo {servo_id} (it has {sorted(self._position)})")

    def _advance(self) -> None:
        now = self._clock()
        dt, self._time = max(0.0, now - self._time), now
        for servo_id, position in self._position.items():
            if not self._torque[servo_id]:
                self._speed[servo_id] = 0.0
                continue
            self._position[servo_id], self._speed[servo_id] = self._step(position, self._goal[servo_id], dt)

    def _step(self, position: float, goal: float, dt: float) -> tuple[float, float]:
        """Where a servo is ``dt`` later, and its speed then (exact, whatever dt)."""
        error = goal - position
        direction = math.copysign(1.0, error)
        saturated = abs(error) - self._limit * self._tau  # the distance still run at the speed limit
        if saturated > 0:
            run = min(dt, saturated / self._limit)
            position += direction * self._limit * run
            dt -= run
            error = goal - position
        error *= math.exp(-dt / self._tau)
        return goal - error, math.copysign(min(self._limit, abs(error) / self._tau), error)
