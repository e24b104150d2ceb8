"""The simulated human demonstrating on its own clock, told nothing and telling nothing.

``SimHumanDemonstrator`` moves when the collector asks it to. A person at a real table does not:
they move when they are ready, and a recorder must see it from the camera alone
(``lfp_baxter.lfp.datasets.camera_demonstrations``). ``SelfTimedHuman`` is that person in the simulation: a thread
that walks the puck through a script of cells with timing of its own. For each cell of the script
the hand comes in and takes the puck where it lies (``take_s``), carries it (halfway between the
cells, ``carry_s``), holds it still on the new cell (``hold_s``), then draws back out of view,
the puck left there (``away_s``); the first cell is where the hand puts the puck down to start.
Each change of the scene (the puck and the hand together) is made under the simulation's lock, so
a frame shows one moment or the next, never half of each. The simulated clock moves on with the
wall clock while it acts, so the frames' stamps are as a real camera's would be.

A script may hold what a person gets wrong (a jump of two cells, a move the task's rule does not
make, then the puck put back): the recorder is to refuse those, not the human.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.mujoco_sim.human import hold_puck_at, park_hand

__all__ = ["HumanTiming", "SelfTimedHuman"]


@dataclass(frozen=True)
class HumanTiming:
    """How long (wall-clock seconds) the human spends on each part of a move."""

    take_s: float = 0.25  # the hand on the puck where it lies, before it moves
    carry_s: float = 0.25  # halfway to the next cell, the hand carrying the puck
    hold_s: float = 0.8  # the hand holding the puck still on its new cell
    away_s: float = 0.8  # the hand drawn back out of view, the puck alone

    def __post_init__(self) -> None:
        for name in ("take_s", "carry_s", "hold_s", "away_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0):
                raise ValueError(f"HumanTiming.{name} must be a number >= 0, got {value!r}")


class SelfTimedHuman:
    """Moves the puck of ``hardware`` (a ``MujocoHardware``) through ``cells`` on a thread of its
    own once started (``start()``, or ``with``); ``stop()`` ends it early; ``wait()`` until done.
    ``error`` holds what ended the thread, if anything did."""

    def __init__(self, hardware, cells, timing: HumanTiming | None = None) -> None:
        self.hardware = hardware
        self.cells = tuple(cells)
        if not self.cells or not all(isinstance(c, Cell) for c in self.cells):
            raise ValueError("the human's script needs at least one cell, each a Cell")
        for cell in self.cells:
            hardware.world.grid.require(cell)
        self.timing = timing or HumanTiming()
        self.error: BaseException | None = None
        self.steps_done = 0  # cells of the script the hand has held the puck on and let go of
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="self-timed-human", daemon=True)
        self._wall = time.monotonic()

    # -- control -------------------------------------------------------------------------------
    def start(self) -> SelfTimedHuman:
        self._wall = time.monotonic()
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def wait(self, timeout: float | None = None) -> bool:
        """Until the script is done (True) or ``timeout`` has passed (False)."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def done(self) -> bool:
        return self.steps_done == len(self.cells)

    def __enter__(self) -> SelfTimedHuman:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the script ----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            t, world = self.timing, self.hardware.world
            for index, cell in enumerate(self.cells):
                if index > 0:
                    before = self.cells[index - 1]
                    self._scene(world.puck_rest_position(before), cell=before)  # the hand takes it
                    if self._pause(t.take_s):
                        return
                    halfway = (world.puck_rest_position(before) + world.puck_rest_position(cell)) / 2.0
                    self._scene(halfway)
                    if self._pause(t.carry_s):
                        return
                self._scene(world.puck_rest_position(cell), cell=cell)
                if self._pause(t.hold_s):
                    return
                self._withdraw()
                if self._pause(t.away_s):
                    return
                self.steps_done = index + 1
        except BaseException as error:  # reported to whoever waits on the human
            self.error = error

    def _scene(self, puck_position: np.ndarray, cell: Cell | None = None) -> None:
        """The puck at ``puck_position`` (at the centre of ``cell`` when given), the hand on it."""
        hw = self.hardware
        with hw.lock:
            if cell is not None:
                hw.reset_puck(cell)
            else:
                hw.move_puck_by_hand(puck_position[:2])
            hold_puck_at(hw, hw.world, puck_position)
            self._tick()

    def _withdraw(self) -> None:
        with self.hardware.lock:
            park_hand(self.hardware)
            self._tick()

    def _tick(self) -> None:
        """The simulated clock moved on by the wall time since the last change (lock held)."""
        now = time.monotonic()
        self.hardware.data.time += now - self._wall
        self._wall = now

    def _pause(self, seconds: float) -> bool:
        """Wait ``seconds``; True if told to stop meanwhile."""
        return self._stop.wait(seconds)
