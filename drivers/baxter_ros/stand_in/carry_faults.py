"""Faults timed by the stand-in itself: into the next carry, or for a while.

A fault injector outside the stand-in cannot see when the arm carries the puck, nor time a
short drop to a few milliseconds on a loaded machine; the stand-in can. Its console's words:

* ``in_carry:0.3 FAULT`` — ``FAULT`` (any console line) 0.3 s of robot time into the next carry
  (a trajectory goal that starts while the gripper holds the puck);
* ``estop_in_carry:0.3`` — the e-stop 0.3 s into the next carry, saying how long until the arm is
  still (``baxter-sim: e-stop pressed ... the arm still after S s of robot time``);
* ``drop_for:camera:0.5`` — ``drop:camera`` now and ``restore:camera`` 0.5 s (wall time) later.

The stand-in prints ``baxter-sim: carry started`` and ``baxter-sim: carry ended`` around every
carry (what a watcher outside times its own faults by), and ``baxter-sim: in carry: FAULT`` when
a timed fault lands.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

__all__ = ["CarryFaults"]


class CarryFaults:
    """``inject``: the stand-in's ``inject`` (one console line); ``hardware``: its simulation (the
    robot's clock and joint states)."""

    def __init__(self, inject: Callable[[str], None], hardware) -> None:
        self._inject, self._hardware, self._clock = inject, hardware, hardware.clock
        self._armed: list[tuple[float, str]] = []
        self._lock = threading.Lock()

    def handles(self, line: str) -> bool:
        return line.startswith(("in_carry:", "drop_for:", "estop_in_carry:"))

    def take(self, line: str) -> None:
        """Arm ``in_carry:DELAY FAULT`` or start ``drop_for:TOPIC:SECONDS``; ValueError if malformed."""
        if line.startswith("drop_for:"):
            topic, _, seconds = line.removeprefix("drop_for:").rpartition(":")
            hold = _non_negative("drop_for", seconds)
            self._inject(f"drop:{topic}")  # a topic it cannot drop raises here, before any timer
            threading.Timer(hold, self._inject, args=(f"restore:{topic}",)).start()
            return
        if line.startswith("estop_in_carry:"):
            line = f"in_carry:{line.removeprefix('estop_in_carry:')} estop"
        delay, _, fault = line.removeprefix("in_carry:").partition(" ")
        if not fault.strip():
            raise ValueError(f"in_carry needs a delay and a fault, e.g. 'in_carry:0.3 drop:camera', got {line!r}")
        with self._lock:
            self._armed.append((_non_negative("in_carry", delay), fault.strip()))

    def carry_started(self) -> None:
        """A carry began: announce it, and run the faults armed for it on a thread of their own."""
        print("baxter-sim: carry started", flush=True)
        with self._lock:
            armed, self._armed = self._armed, []
        for delay, fault in armed:
            threading.Thread(target=self._land, args=(delay, fault), daemon=True).start()

    def carry_ended(self) -> None:
        print("baxter-sim: carry ended", flush=True)

    def _land(self, delay_s: float, fault: str) -> None:
        # Robot time, but never past as much wall time (a simulation that stopped moving stops its clock).
        started, wall_deadline = self._clock(), time.monotonic() + delay_s
        while self._clock() - started < delay_s and time.monotonic() < wall_deadline:
            time.sleep(0.002)
        pressed, pressed_wall = self._clock(), time.monotonic()
        try:
            self._inject(fault)
            print(f"baxter-sim: in carry: {fault}", flush=True)
        except ValueError as error:
            print(f"baxter-sim: in carry: {error}", flush=True)
            return
        if fault == "estop":
            self._report_stopping(delay_s, pressed, pressed_wall)

    def _report_stopping(self, delay_s: float, pressed: float, pressed_wall: float) -> None:
        """How long, in robot (simulated) time, until the arm is still (every joint at most 0.01 rad/s)."""
        while time.monotonic() - pressed_wall < 5.0:
            state = self._hardware.joint_state()
            if np.abs(state.velocity).max() < 0.01:
                break
            time.sleep(0.001)
        print(f"baxter-sim: e-stop pressed {delay_s:g} s into a carry; the arm still after "
              f"{state.stamp - pressed:.3f} s of robot time ({time.monotonic() - pressed_wall:.3f} s wall)", flush=True)


def _non_negative(kind: str, text: str) -> float:
    try:
        number = float(text)
    except ValueError:
        number = -1.0
    if not number >= 0:
        raise ValueError(f"{kind} needs a number of seconds >= 0, got {text!r}")
    return number
