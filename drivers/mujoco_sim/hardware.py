"""A simulated robot of the catalogue (Baxter by default) as hardware: MuJoCo physics and an offscreen camera, nothing above them.

The arm's position servos track a trajectory in physics (with velocity feed-forward); the
fingers close on the puck and a weld holds it at the offset it had when they closed (a grasp off
the puck's centre places it off centre); released, it drops and settles by physics. Fingers
closed on nothing close on air: no fault. The sim also knows its truth (where the puck really
is), which tests and the evaluation check the camera against, and which the driver never uses to
decide anything. The servos' targets, the grasp's weld and the puck's placing are in
``lfp_baxter.drivers.mujoco_sim.physics``.

Threads: one lock guards the simulation (MuJoCo is not thread safe); an interruptible motion
holds it only while it steps one chunk, so a bridge's state publisher gets in between. Every
render runs on one thread of its own, which owns the offscreen GL contexts (an EGL context
current in one thread cannot be made current in another).

A perturbation's changes over time (``changes_over_time``) advance at each ``camera_frame()``:
the frame's count and simulated time decide the room it shows, made by ``changing_world`` (on
the render thread, before that frame's render); ``world_change_state()`` says what they have
done so far (tests and the evaluation's truth checks; the robot's side never asks).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout

import mujoco
import numpy as np

from lfp_baxter.core.errors import CommandRefusedError, DriverError, DriverTimeoutError, MotionError
from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.core.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from lfp_baxter.drivers.hardware import (CameraFrame, Fault, Hardware, KeepGoing, PickPlaceMotion, PickPlaceReport,
                                         check_positive)
from lfp_baxter.drivers.grid_arm.motion.limits import arm_joint_limits
from lfp_baxter.drivers.mujoco_sim import physics
from lfp_baxter.drivers.mujoco_sim.camera import SimCamera, View
from lfp_baxter.drivers.mujoco_sim.changing_world import ChangingWorld
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.description import RobotDescription, load_robot
from lfp_baxter.robots.scene import Scene, build_scene
from lfp_baxter.robots.viewer_urdf import viewer_urdf_path

__all__ = ["MujocoHardware"]

GRIP_DELAY_S = 0.054  # the fingers hold the puck this long after the close (inside the planner's 0.06 s dwell)
RENDER_TIMEOUT_S = 9.0
_TRACKING_LIMIT_RAD = 0.2  # an arm this far from a motion's last point did not follow it


class MujocoHardware(Hardware):
    """``world``: the workspace the sim builds (a perturbed one, if any); ``edit`` and
    ``frame_effect``: a perturbation's scene edit and camera effect. ``robot_in_frames`` False
    hides the robot in the renderer (the oracle arm removal is tested against).
    ``realtime_factor``: an interruptible motion's simulated time runs at most this many times
    as fast as wall time (0: as fast as the CPU can); ``check_every_s``: how much simulated time
    passes between two questions to ``keep_going``. ``changes``: a perturbation's changes
    over time (``Perturbation.over_time``); ``robot``: the robot simulated (default: Baxter)."""

    def __init__(self, world, start_cell: Cell = Cell(0, 0), edit=None, frame_effect=None,
                 robot_in_frames: bool = True, max_settle_s: float = 0.6, start_tolerance_rad: float = 0.02,
                 realtime_factor: float = 0.0, check_every_s: float = 0.02, changes=(),
                 robot: RobotDescription | None = None) -> None:
        self.world = world
        self._robot = robot or load_robot()
        self.start_cell = start_cell
        self._edit, self._frame_effect = edit, frame_effect
        self.changes = tuple(changes)
        self._changing: ChangingWorld | None = None
        self.robot_in_frames = bool(robot_in_frames)
        self.max_settle_s = check_positive("max_settle_s", max_settle_s)
        self.start_tolerance_rad = check_positive("start_tolerance_rad", start_tolerance_rad)
        self.realtime_factor = check_positive("realtime_factor", realtime_factor, allow_zero=True)
        self.check_every_s = check_positive("check_every_s", check_every_s)
        self.lock = threading.RLock()
        self.scene: Scene | None = None
        self.data: mujoco.MjData | None = None
        self.camera: SimCamera | None = None
        self._render_thread: ThreadPoolExecutor | None = None
        self._last_frame: CameraFrame | None = None
        self._fault: str | None = None

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        if self.scene is not None:
            return
        scene = self.scene = build_scene(self.world, edit=self._edit, robot=self.robot)
        self.data = mujoco.MjData(scene.model)
        self._limits = arm_joint_limits(self.robot, robot_model.load_arm_model(self.robot))
        self._joint_ids = [j for j in range(scene.model.njnt) if scene.model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
        self.joint_names = tuple(scene.model.joint(j).name for j in self._joint_ids)
        self._joint_qpos_adr = np.array([scene.model.jnt_qposadr[j] for j in self._joint_ids])
        self._joint_dof_adr = np.array([scene.model.jnt_dofadr[j] for j in self._joint_ids])
        self._kp = scene.model.actuator_gainprm[scene.arm_actuators, 0]
        self._kv = -scene.model.actuator_biasprm[scene.arm_actuators, 2]
        self._render_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mujoco-render")
        self.camera = self.on_render_thread(lambda: SimCamera(scene, frame_effect=self._frame_effect))
        self._changing = ChangingWorld(scene, self.camera, self.changes)
        self._set_home()

    def close(self) -> None:
        worker, self._render_thread = self._render_thread, None
        camera, self.camera = self.camera, None
        if worker is None:
            return
        if camera is not None:
            try:
                worker.submit(camera.close).result(timeout=5.0)
            except Exception:  # closing must not raise; the process reclaims the contexts
                pass
        worker.shutdown(wait=False, cancel_futures=True)

    def on_render_thread(self, job, timeout_s: float = RENDER_TIMEOUT_S):
        """Run ``job`` on the render thread, the one that owns the GL contexts."""
        worker = self._render_thread
        if worker is None:
            raise DriverError("the simulation is not open")
        try:
            return worker.submit(job).result(timeout=timeout_s)
        except FutureTimeout:
            raise DriverTimeoutError(f"no render within {timeout_s:g} s (the simulation is busy)") from None

    def _set_home(self) -> None:
        """Held joints held (Baxter's left arm tucked), the arm clear of the camera's view,
        gripper open, puck in the start cell, everything at rest."""
        m, d, s = self.scene.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        held = np.array(list(self.robot.held_joints.values()), dtype=float)
        d.qpos[s.held_qpos_adr] = held
        d.ctrl[s.held_actuators] = held
        self.set_arm(np.array(self.robot.clear_posture, dtype=float))
        d.ctrl[s.gripper_actuators] = self.robot.gripper_open
        physics.put_puck(self.scene, self.data, self.world.puck_rest_position(self.start_cell))

    # -- what the robot is ---------------------------------------------------------------------
    robot = property(lambda self: self._robot)

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self.robot.arm_joints

    @property
    def limits(self):
        return self._limits

    # -- state ---------------------------------------------------------------------------------
    def joint_state(self) -> JointState:
        with self.lock:
            d = self.data
            return JointState(self.joint_names, d.qpos[self._joint_qpos_adr].copy(),
                              d.qvel[self._joint_dof_adr].copy(), float(d.time))

    def clock(self) -> float:
        return float(self.data.time) if self.data is not None else 0.0

    def arm_position(self) -> np.ndarray:
        with self.lock:
            return self.data.qpos[self.scene.arm_qpos_adr].copy()

    def fault(self) -> Fault | None:
        """Both need whoever runs the simulation: it is opened, and a failed motion is cleared by
        ``recover`` or ``reset_puck`` (the simulation's operator)."""
        if self.scene is None:
            return Fault.operator("the simulation is not open")
        return None if self._fault is None else Fault.operator(f"{self._fault} (recover or reset the puck to clear it)")

    def camera_frame(self) -> CameraFrame:
        """The camera's frame; the same frame again while nothing drawn has moved (a software
        render takes tens of ms, and the driver often looks twice at an unchanged scene)."""
        view = View.CAMERA if self.robot_in_frames else View.WITHOUT_ROBOT
        with self.lock:
            room, data = self._changing.next_frame(float(self.data.time)), self.data
            if room is not None:  # this frame's room differs from the one shown: shown before it renders
                self.on_render_thread(lambda: self._changing.apply(room, data))
            key = self.camera.pose_key(self.data)
            last = self._last_frame
            if last is not None and last.key == key:
                return last
            # Rendered from a copy, the lock let go: a motion goes on while the frame is drawn.
            snapshot = mujoco.MjData(self.scene.model)
            mujoco.mj_copyData(snapshot, self.scene.model, self.data)
            stamp, state = float(self.data.time), self.joint_state()
        image = self.on_render_thread(lambda: self.camera.render(snapshot, view))
        frame = CameraFrame(image, stamp, state, key)
        with self.lock:
            if self._last_frame is last:
                self._last_frame = frame
        return frame

    def world_change_state(self) -> dict:
        """What the changes over time have done so far (tests and truth checks only;
        ``ChangingWorld.state``)."""
        if self._changing is None:
            raise DriverError("the simulation is not open")
        with self.lock:
            return self._changing.state()

    def render(self, view: View | str = View.CAMERA, antialias: bool = False) -> np.ndarray:
        """The camera's image of the current state (``View.WITHOUT_ROBOT``: the test oracle)."""
        with self.lock:
            return self.on_render_thread(lambda: self.camera.render(self.data, View(view), antialias=antialias))

    # -- commands ------------------------------------------------------------------------------
    def robot_urdf(self):
        return viewer_urdf_path(self.robot)

    def describe(self) -> dict:
        return {"backend": "mujoco_sim", "robot": self.robot.name}

    def follow(self, trajectory: JointTrajectory, keep_going: KeepGoing | None = None) -> bool:
        self._check_joints(trajectory)
        return self._track(trajectory, events=[], keep_going=keep_going)

    def settle(self) -> None:
        """Step until the puck and the arm are at rest (or ``max_settle_s`` has passed)."""
        with self.lock:
            physics.settle(self.scene, self.data, self.max_settle_s)

    def pick_place(self, motion: PickPlaceMotion, keep_going: KeepGoing | None = None) -> PickPlaceReport:
        """The whole motion tracked at once: the fingers close at the grasp, hold the puck once
        closed, and open at the release; then the puck and the arm settle."""
        self._check_joints(motion.trajectory)
        held, started = [], self.clock()
        scene, data = self.scene, self.data
        events = [(motion.grasp_time, lambda: physics.close_fingers(scene, data)),
                  (motion.grasp_time + GRIP_DELAY_S, lambda: held.append(physics.grasp(scene, data))),
                  (motion.release_time, lambda: physics.release(scene, data))]
        completed = self._track(motion.trajectory, events, keep_going)
        t = self.clock() - started
        if completed:
            with self.lock:
                physics.settle(self.scene, self.data, self.max_settle_s)
        segment = 3 if completed else 1 + (t > motion.grasp_time) + (t > motion.release_time)
        return PickPlaceReport(completed, segment, bool(held[0]) if held else None, self.clock() - started)

    def gripper(self, command: GripperCommand) -> bool:
        with self.lock:
            if command.closed:
                physics.close_fingers(self.scene, self.data)
                physics.step_for(self.scene, self.data, 0.06)  # the fingers close, the arm settles
                physics.grasp(self.scene, self.data)
            else:
                physics.release(self.scene, self.data)
                physics.step_for(self.scene, self.data, 0.06)
            return self.holding_puck()

    def stop(self) -> None:
        with self.lock:
            if self.data is not None:
                self.data.ctrl[self.scene.arm_actuators] = self.data.qpos[self.scene.arm_qpos_adr]

    # -- simulation only -----------------------------------------------------------------------
    def reset_puck(self, cell: Cell, arm_position: np.ndarray | None = None) -> None:
        """The puck at rest in ``cell`` (as if the arm had just placed it there), the gripper
        open; the arm set at ``arm_position`` (None: left where it is). A cell off the grid is refused."""
        try:
            GRID.require(cell)
        except (TypeError, ValueError) as error:
            raise CommandRefusedError(str(error)) from None
        with self.lock:
            physics.release(self.scene, self.data)
            if arm_position is not None:
                self.set_arm(np.asarray(arm_position, dtype=float))
            physics.put_puck(self.scene, self.data, self.world.puck_rest_position(cell))
            self._fault = None

    def recover(self, rest_position: np.ndarray | None = None) -> None:
        """After a failed motion, as an operator would: let go of the puck where it is and put
        the arm back at rest (at ``rest_position``); the fault is cleared."""
        with self.lock:
            physics.release(self.scene, self.data)
            if rest_position is not None:
                self.set_arm(np.asarray(rest_position, dtype=float))
            self._fault = None

    def empty_scene(self) -> EmptyScene:
        """The arm swung clear and the puck lifted off the table for two renders, then put back."""
        with self.lock:
            d, s = self.data, self.scene
            saved = d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()
            try:
                self.park_arm_clear()
                d.qpos[s.puck_qpos_adr: s.puck_qpos_adr + 3] = [0.0, 3.0, -0.5]  # on the floor, out of view
                mujoco.mj_forward(s.model, d)
                grid_image = self.on_render_thread(lambda: self.camera.render(d, View.CAMERA, antialias=True))
                background = self.on_render_thread(lambda: self.camera.render(d, View.CAMERA))
            finally:
                d.qpos[:], d.qvel[:], d.ctrl[:] = saved
                mujoco.mj_forward(s.model, d)
            return EmptyScene(grid_image=grid_image, background=background, stamp=float(d.time))

    def set_arm(self, q: np.ndarray) -> None:
        """Put the right arm at ``q``, at rest, its servos holding it there."""
        with self.lock:
            d, s = self.data, self.scene
            d.qpos[s.arm_qpos_adr] = q
            d.qvel[s.arm_dof_adr] = 0.0
            d.ctrl[s.arm_actuators] = q
            mujoco.mj_forward(s.model, d)

    def park_arm_clear(self) -> None:
        """Swing the arm out of the camera's view (where it waits while a human demonstrates)."""
        self.set_arm(np.array(self.robot.clear_posture, dtype=float))

    def move_puck_by_hand(self, xy) -> None:
        """Put the puck down at ``xy`` (base frame, metres) as a person would: on the table,
        upright, at rest, the arm left where it is and nobody told."""
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"xy must be two finite numbers (metres), got {xy!r}")
        with self.lock:
            physics.release(self.scene, self.data)
            on_table = self.world.table_top_z + self.world.puck_height / 2.0
            physics.put_puck(self.scene, self.data, [xy[0], xy[1], on_table])

    def puck_position(self) -> np.ndarray:
        return self.data.xpos[self.scene.puck_body].copy()

    def true_puck_cell(self) -> tuple[Cell, float]:
        """The cell nearest to the puck's simulated position, and the distance to its centre."""
        return self.world.nearest_cell(self.puck_position()[:2])

    def gripper_position(self) -> np.ndarray:  # the grasp point (the robot's TCP), world frame
        return physics.grasp_point(self.scene, self.data).copy()

    def holding_puck(self) -> bool:
        """Is the puck held by the gripper (welded to it) now?"""
        return bool(self.data.eq_active[self.scene.grasp_weld])

    def true_puck_visible_fraction(self, cell: Cell, arm_q: np.ndarray) -> float:
        """The share of a puck in ``cell`` the rendered scene shows with the arm at ``arm_q``:
        the truth the model-based visibility check is tested against."""
        s = self.scene
        probe = mujoco.MjData(s.model)
        probe.qpos[:] = self.data.qpos
        probe.qpos[s.arm_qpos_adr] = arm_q
        probe.qpos[s.puck_qpos_adr: s.puck_qpos_adr + 3] = self.world.puck_rest_position(cell)
        probe.qpos[s.puck_qpos_adr + 3: s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(s.model, probe)
        mujoco.mj_camlight(s.model, probe)  # the camera's pose, which mj_kinematics leaves out
        return float(self.on_render_thread(lambda: self.camera.visible_fraction(probe, s.puck_body)))

    # -- physics -------------------------------------------------------------------------------
    def _check_joints(self, trajectory) -> None:
        if not isinstance(trajectory, JointTrajectory) or tuple(trajectory.joint_names) != self.scene.arm_joints:
            raise CommandRefusedError(f"a motion must be a JointTrajectory of the arm's joints {self.scene.arm_joints}")

    def _track(self, trajectory: JointTrajectory, events, keep_going: KeepGoing | None) -> bool:
        """Track ``trajectory`` with the arm's servos, firing ``events`` (time, callback) at their
        step. With ``keep_going``: asked every ``check_every_s`` of simulated time, the lock let go
        in between (and the pace held to ``realtime_factor``); False holds the arm where it is."""
        m, d, s = self.scene.model, self.data, self.scene
        dt = m.opt.timestep
        t, controls = physics.servo_commands(s, trajectory, self._kp, self._kv)
        pending = sorted(events, key=lambda e: e[0])
        chunk = len(t) if keep_going is None else max(1, int(round(self.check_every_s / dt)))
        every = self._motion_sample_every(dt)
        samples: list[tuple[float, np.ndarray]] = []
        wall_start = time.monotonic()
        try:
            for first in range(0, len(t), chunk):
                if keep_going is not None and not keep_going():
                    with self.lock:
                        physics.hold_still(s, d)
                        if every:
                            samples.append((float(d.time), d.qpos[self._joint_qpos_adr].copy()))
                    return False
                with self.lock:
                    for k in range(first, min(first + chunk, len(t))):
                        while pending and pending[0][0] <= t[k] - dt:
                            pending.pop(0)[1]()
                        d.ctrl[s.arm_actuators] = controls[k]
                        mujoco.mj_step(m, d)
                        if every and k % every == 0:
                            samples.append((float(d.time), d.qpos[self._joint_qpos_adr].copy()))
                if keep_going is not None:
                    ahead = (wall_start + min(first + chunk, len(t)) * dt / self.realtime_factor - time.monotonic()
                             if self.realtime_factor > 0 else 0.0)
                    time.sleep(max(ahead, 0.0))  # also lets waiting threads have the lock
            with self.lock:
                for _, callback in pending:
                    callback()
                error = np.abs(d.qpos[s.arm_qpos_adr] - trajectory.positions[-1]).max()
            if not np.isfinite(error) or error > _TRACKING_LIMIT_RAD:
                self._fault = f"the arm did not follow its trajectory (error {error:.3f} rad at the end)"
                raise MotionError(self._fault)
            return True
        finally:
            if samples and self.recorder is not None:
                self.recorder.log_motion(self.joint_names, np.array([s_ for s_, _ in samples]),
                                         np.stack([q for _, q in samples]))

    def _motion_sample_every(self, dt: float) -> int:
        """Every how many physics steps a recording samples the joints (0: nothing records)."""
        if self.recorder is None:
            return 0
        return max(1, int(round(self.recorder.motion_period_s / dt)))
