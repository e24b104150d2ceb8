"""The simulation as a bridge's robot side: a connected MujocoSimDriver behind ``RobotSide``.

What is particular to MuJoCo lives here, so the generic bridge knows nothing of it:

* one lock (``lock``) guards every use of the simulation (MuJoCo is not thread safe); ``follow``
  holds it only while it steps one chunk of ``check_every_s`` of simulated time, so the bridge's
  state publisher and handlers get in between;
* MuJoCo's offscreen OpenGL contexts belong to one thread at a time: ``open()`` releases them
  from the calling thread (which connected the driver, so its contexts are current there) and
  from then on only the GL worker renders (``on_gl``); ``close()`` releases them again, so the
  caller can render after the bridge is gone. Start the bridge from the thread that last rendered;
* the clock only advances while the sim steps (a trajectory, a gripper command), so stamps stay
  put while the arm is idle; a stopped arm is stepped to rest at once (not paced);
* closing the gripper on nothing is no fault: ``gripper`` returns whether the puck is held.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import TYPE_CHECKING

import numpy as np

from drivers.base import Lifecycle
from core.errors import DriverError, DriverTimeoutError
from core.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from drivers.zenoh_remote.robot_side import RobotSide

if TYPE_CHECKING:
    from drivers.mujoco_sim import MujocoSimDriver
    from core.recording import RobotRecorder
    from core.grid import Cell

log = logging.getLogger(__name__)

CAMERA_TIMEOUT_S = 0.9  # the client waits 1 s for a frame (docs/zenoh_protocol.md §6)
SIM_QUERY_TIMEOUT_S = 9.0  # ... and 10 s for the simulation queries


class SimRobotSide(RobotSide):
    """``driver`` (a connected MujocoSimDriver) as a bridge's robot.

    ``realtime_factor``: simulated time runs at most this many times as fast as wall time while
    a trajectory executes (0: as fast as the CPU can; read per trajectory, so it may be changed
    between them). ``check_every_s``: how much simulated time passes between two questions to
    ``keep_going`` (the stop and watchdog reaction).
    """

    def __init__(self, driver: MujocoSimDriver, realtime_factor: float = 0.0, check_every_s: float = 0.02) -> None:
        if not (isinstance(check_every_s, (int, float)) and math.isfinite(check_every_s) and check_every_s > 0):
            raise ValueError(f"check_every_s must be a positive number, got {check_every_s!r}")
        if not (isinstance(realtime_factor, (int, float)) and math.isfinite(realtime_factor)
                and realtime_factor >= 0):
            raise ValueError(f"realtime_factor must be a finite number >= 0, got {realtime_factor!r}")
        self.driver = driver
        self.realtime_factor = float(realtime_factor)
        self.check_every_s = float(check_every_s)
        self.lock = threading.Lock()  # every use of the simulation
        self._gl: ThreadPoolExecutor | None = None

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self, recorder: RobotRecorder | None = None) -> None:
        if self.driver.state is not Lifecycle.ACTIVE:
            raise DriverError(f"the bridge needs a connected driver; this one is {self.driver.state.value}")
        if recorder is not None:
            self.driver.attach_recorder(recorder)  # the robot model, the table, the camera
        _release_gl_context()  # the GL worker renders from now on
        self._gl = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bridge-gl")

    def close(self) -> None:
        worker, self._gl = self._gl, None
        if worker is not None:
            try:
                worker.submit(_release_gl_context).result(timeout=5.0)
            except Exception:
                log.exception("could not release the GL context")
            worker.shutdown(wait=False, cancel_futures=True)

    def on_gl(self, job: Callable, timeout_s: float = SIM_QUERY_TIMEOUT_S):
        """Run ``job`` on the GL worker, the one thread that renders while the bridge serves."""
        worker = self._gl
        if worker is None:
            raise DriverError("the bridge is not serving (no GL worker)")
        try:
            return worker.submit(job).result(timeout=timeout_s)
        except FutureTimeout:
            raise DriverTimeoutError(f"timed out after {timeout_s:g} s (the simulation is busy)") from None

    # -- RobotSide -----------------------------------------------------------------------------
    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self.driver.scene.arm_joints

    @property
    def limits(self):
        return self.driver.limits

    @property
    def start_tolerance_rad(self) -> float:
        return float(self.driver.config.trajectory_start_tolerance_rad)  # 0.02 rad

    def joint_state(self) -> JointState:
        with self.lock:
            return self.driver.read_joint_state()  # all 19 joints; stamp = sim time

    def clock(self) -> float:
        data = getattr(self.driver, "data", None)
        return float(data.time) if data is not None else 0.0

    def camera_frame(self) -> tuple[np.ndarray, float]:
        def grab():
            with self.lock:
                return self.driver.render("camera"), self.clock()

        return self.on_gl(grab, CAMERA_TIMEOUT_S)

    def follow(self, trajectory: JointTrajectory, keep_going: Callable[[], bool]) -> bool:
        return self.driver.follow(trajectory, keep_going, check_every_s=self.check_every_s,
                                  realtime_factor=self.realtime_factor, lock=self.lock)

    def gripper(self, command: GripperCommand) -> bool:
        with self.lock:
            self.driver.command_gripper(command)  # steps the sim 0.06 s (a real one: waits, 3 s at most)
            return self._holding()

    def _holding(self) -> bool:
        holding = getattr(self.driver, "holding_puck", None)
        if callable(holding):
            return bool(holding())
        return bool(self.driver.data.eq_active[self.driver.scene.grasp_weld])

    def stop(self) -> None:
        with self.lock:
            self.driver.stop()  # servos to the measured position (allowed in ERROR too)

    def fault(self) -> str | None:
        if self.driver.state is Lifecycle.ERROR:
            return f"driver error: {self.driver.last_error}"
        if self.driver.state is not Lifecycle.ACTIVE:
            return f"driver is {self.driver.state.value}"
        return None

    # -- simulation only -----------------------------------------------------------------------
    def reset_puck(self, cell: Cell) -> None:
        """The puck into ``cell``, the arm retracted from it (refuses a cell off the grid)."""
        def reset():
            with self.lock:
                self.driver.reset_puck(cell)

        self.on_gl(reset)  # with the scene's other users, one at a time on the GL worker

    def empty_scene(self) -> EmptyScene:
        """Grid image and background, the sim's state put back afterwards."""
        def capture():
            with self.lock:
                return self.driver.capture_empty_scene()

        return self.on_gl(capture)


def _release_gl_context() -> None:
    """Release the OpenGL context current in this thread, so another thread can make it current.

    MuJoCo's offscreen renderers (``mujoco.Renderer``) make their context current in the thread
    that renders, and an EGL context current in one thread cannot be made current in another
    (EGL_BAD_ACCESS). Harmless when none is current.
    """
    backend = os.environ.get("MUJOCO_GL", "").lower()
    try:
        if backend == "egl":
            from mujoco import egl
            from mujoco.egl import egl_ext as EGL

            if egl.EGL_DISPLAY is not None:
                EGL.eglMakeCurrent(egl.EGL_DISPLAY, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        elif backend == "osmesa":
            from OpenGL import GL, osmesa

            osmesa.OSMesaMakeCurrent(None, None, GL.GL_FLOAT, 0, 0)
        elif backend in ("", "glfw"):
            import glfw

            glfw.make_context_current(None)
    except Exception:  # nothing to release, or a backend without the call
        log.debug("could not release the GL context (MUJOCO_GL=%r)", backend, exc_info=True)
