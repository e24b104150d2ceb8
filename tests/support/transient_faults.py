"""A robot that does what real robots do, for the bridge's fault handling: ``FaultyHardware``.

It wraps another ``Hardware`` (the simulation's) through its public interface only and adds, on
request: joint states that go stale for N s (a ROS topic that drops), a camera that stops for N s,
a gripper that does not answer for N s (its state topic dropped: BaxterRosHardware's gripper
waits for a state that does not come, and its ``fault()`` does not see it), and a fault that
needs the operator (an e-stop: pressed until released). A window may be armed to
open some time into the next pick_place or trajectory ("mid-carry"). While states are stale,
``joint_state`` raises as a robot's does (BaxterRosHardware: "the robot is not publishing") and
``fault`` says so, as a fault that passes by itself; the motion itself goes on, as a robot's does.
"""

from __future__ import annotations

import threading
import time

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.drivers.hardware import Fault, Hardware
from tests.support.faulty_robots import Delegating


class FaultyHardware(Delegating):
    """``inner`` with faults switched on and off (see the module's docstring); what is not
    faulty is ``Delegating``'s."""

    def __init__(self, inner: Hardware) -> None:
        super().__init__(inner)
        self._lock = threading.Lock()
        self._stale_from = self._stale_until = -1.0  # monotonic window of stale joint states
        self._camera_from = self._camera_until = -1.0  # ... of a stopped camera
        self._gripper_from = self._gripper_until = -1.0  # ... of a gripper that does not answer
        self._armed: tuple[str, float, float] | None = None  # (command, after_s, for_s)
        self._estop: str | None = None
        self.stale_windows: list[tuple[float, float]] = []  # every window of stale states, as it opened

    # -- the faults ----------------------------------------------------------------------------
    def stale_states(self, for_s: float, after_s: float = 0.0) -> None:
        """Joint states stop ``after_s`` from now, for ``for_s``."""
        start = time.monotonic() + after_s
        with self._lock:
            self._stale_from, self._stale_until = start, start + for_s
            self.stale_windows.append((start, start + for_s))

    def stale_states_during_next(self, command: str, after_s: float, for_s: float) -> None:
        """Joint states stop ``after_s`` into the next ``command`` ("pick_place" or "follow"), for ``for_s``."""
        with self._lock:
            self._armed = (command, after_s, for_s)

    def stop_camera(self, for_s: float, after_s: float = 0.0) -> None:
        start = time.monotonic() + after_s
        with self._lock:
            self._camera_from, self._camera_until = start, start + for_s

    def stop_gripper(self, for_s: float, after_s: float = 0.0) -> None:
        start = time.monotonic() + after_s
        with self._lock:
            self._gripper_from, self._gripper_until = start, start + for_s

    def press_estop(self) -> None:
        with self._lock:
            self._estop = "e-stop pressed (release it, then reset and enable the robot)"

    def release_estop(self) -> None:
        with self._lock:
            self._estop = None

    def _stale_for(self) -> float | None:
        """How long the states have been stale (None: they are not)."""
        now = time.monotonic()
        with self._lock:
            return now - self._stale_from if self._stale_from <= now < self._stale_until else None

    def _arm_window(self, command: str) -> None:
        """Open the window armed for ``command``, which starts now."""
        with self._lock:
            armed = self._armed
            if armed is None or armed[0] != command:
                return
            self._armed = None
        self.stale_states(armed[2], after_s=armed[1])

    # -- state ---------------------------------------------------------------------------------
    def joint_state(self):
        stale = self._stale_for()
        if stale is not None:
            raise StaleFrameError(f"the latest joint state is {stale + 0.02:.2f} s old: the robot is not publishing")
        return self.inner.joint_state()

    def camera_frame(self):
        now = time.monotonic()
        with self._lock:
            stopped = self._camera_from <= now < self._camera_until
        if stopped:
            raise StaleFrameError(f"no frame from the camera for {now - self._camera_from:.2f} s: the camera stopped")
        self.joint_state()  # a frame is paired with the state it was taken at
        return self.inner.camera_frame()

    def fault(self):
        with self._lock:
            estop = self._estop
        if estop is not None:
            return Fault.operator(estop)
        try:
            self.joint_state()
        except DriverError as error:
            return Fault.transient(str(error))
        return self.inner.fault()

    # -- commands ------------------------------------------------------------------------------
    def follow(self, trajectory, keep_going=None) -> bool:
        self._refuse_in_estop()
        self._arm_window("follow")
        return self.inner.follow(trajectory, keep_going)

    def pick_place(self, motion, keep_going=None):
        self._refuse_in_estop()
        self._arm_window("pick_place")
        return self.inner.pick_place(motion, keep_going)

    def gripper(self, command) -> bool:
        self._refuse_in_estop()
        now = time.monotonic()
        with self._lock:
            silent = self._gripper_from <= now < self._gripper_until
        if silent:
            raise DriverError("the gripper did not finish 'go' within 3 s (no gripper state)")
        return self.inner.gripper(command)

    def _refuse_in_estop(self) -> None:
        with self._lock:
            estop = self._estop
        if estop is not None:
            raise DriverError(estop)

    # -- the simulation's own queries ------------------------------------------------------------
    def serves(self, name: str) -> bool:
        return name in ("reset_puck", "empty_scene") and self.inner.serves(name)

    def reset_puck(self, cell, arm_position=None) -> None:
        self.inner.reset_puck(cell, arm_position)

    def empty_scene(self):
        return self.inner.empty_scene()
