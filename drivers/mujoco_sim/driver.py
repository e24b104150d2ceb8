"""The MuJoCo simulation of the Baxter table-top world behind the driver interface.

By default a grid action is a real pick-and-place of the right arm: gripper waypoints solved by
mink IK, joined by ruckig jerk-limited trajectories, tracked by position servos in MuJoCo physics.
The fingers close on the puck and a weld constraint holds it while carried, at the offset it
had when the fingers closed (so a grasp off the puck's centre places it off centre); released, it
drops and settles by physics. Fingers closed on nothing close on air: no fault.

Every action is closed through the camera (``drivers.closed_loop``): the puck is located in the
arm-removed image (``calibration.puck_locator``), picked where it is seen, and located again; the
outcome reports the observed cell. The sim adds its truth (the puck's real position) beside it.

``SimConfig(motion="kinematic")`` instead places the puck directly, with no arm motion: a fast
mode for experiments only.

The robot's images are made as on the real robot: the camera's frame (robot and all) has the arm
removed by the robot model and the calibrated camera (``calibration.arm_removal``). The camera is
calibrated at connect from an image of the empty grid, as ``lfp calibrate`` does, unless
``SimConfig.calibration_dir`` names a calibration written by it. ``robot_images="hidden"``
instead hides the robot in the renderer: the oracle the removal is tested against.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from calibration.arm_removal import DEFAULT_MARGIN_PX, ArmRemover
from calibration.camera_calibration import CameraCalibration, calibrate_camera
from calibration.camera_pose import workspace_camera
from calibration.puck_locator import PuckLocator
from calibration.puck_visibility import RETRACT_CHECK, PuckVisibility
from calibration.robot_silhouette import RobotSilhouette
from calibration.table_view import undistort
from drivers.base import RobotDriver
from drivers.closed_loop import perform_grid_action
from core.errors import CommandRefusedError, DriverError, MotionError
from drivers.motion.ik import ArmIK
from drivers.motion.limits import arm_joint_limits
from drivers.motion.pick_place import PickPlacePlanner
from drivers.motion.retract_cache import RetractCache
from drivers.motion.trajectory import check_trajectory_within_limits
from drivers.mujoco_sim.camera import SimCamera, View
from core.types import (
    ActionOutcome,
    EmptyScene,
    GripperCommand,
    JointState,
    JointTrajectory,
    Observation,
)
from core.grid import Action, Cell
from robots.baxter import model as baxter
from robots.scene import Scene, build_scene
from robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace

MOTIONS = ("arm", "kinematic")
ROBOT_IMAGES = ("removed", "hidden")  # arm removal (default), or the renderer's oracle
_FINGER_OPEN, _FINGER_CLOSED = 0.020833, 0.0


@dataclass(frozen=True)
class SimConfig:
    workspace_file: Path = DEFAULT_WORKSPACE_FILE
    motion: str = "arm"
    start_cell: Cell = field(default_factory=lambda: Cell(0, 0))
    placement_tolerance_m: float = 0.005  # the puck must rest this close to the cell centre
    max_settle_s: float = 0.6  # after a motion, wait at most this long for the puck to rest
    trajectory_start_tolerance_rad: float = 0.02  # a commanded trajectory must start here
    robot_images: str = "removed"
    calibration_dir: Path | None = None  # None: calibrate from the sim's camera at connect
    arm_removal_margin_px: int = DEFAULT_MARGIN_PX
    # A named change of the simulated world (drivers/mujoco_sim/perturbations.py); the robot's
    # side keeps the nominal workspace and is never told.
    perturbation: str | None = None

    def __post_init__(self) -> None:
        if self.perturbation is not None:
            from drivers.mujoco_sim.perturbations import get_perturbation

            get_perturbation(self.perturbation)  # an unknown name fails here, naming the known ones
        if self.motion not in MOTIONS:
            raise ValueError(f"unknown motion mode {self.motion!r}; expected one of {MOTIONS}")
        if self.robot_images not in ROBOT_IMAGES:
            raise ValueError(f"unknown robot_images {self.robot_images!r}; expected one of {ROBOT_IMAGES}")


class MujocoSimDriver(RobotDriver):
    def __init__(self, config: SimConfig | None = None) -> None:
        super().__init__()
        self.config = config or SimConfig()
        self.workspace = load_workspace(self.config.workspace_file)  # what the robot knows of its world
        self.perturbation = None
        if self.config.perturbation is not None:
            from drivers.mujoco_sim.perturbations import get_perturbation

            self.perturbation = get_perturbation(self.config.perturbation)
        # The world the sim builds: the nominal one, or as the perturbation changes it.
        self.world = self.perturbation.world_workspace(self.workspace) if self.perturbation else self.workspace
        self.grid.require(self.config.start_cell)
        self.scene: Scene | None = None
        self.data: mujoco.MjData | None = None
        self.camera: SimCamera | None = None
        self._retract_cache: RetractCache | None = None
        self._puck_cell = self.config.start_cell
        self._last_view = None  # (pose key, raw frame, robot image) of the last observe

    # -- lifecycle -----------------------------------------------------------------------------
    def _connect(self) -> None:
        p = self.perturbation
        scene = build_scene(self.world, edit=p.spec if p is not None else None)
        self.scene, self.data = scene, mujoco.MjData(scene.model)
        arm_model = baxter.load_arm_model(scene.arm_joints)
        self.limits = arm_joint_limits(self.workspace, arm_model, scene.arm_joints)
        self.ik = ArmIK(arm_model, np.array(self.workspace.robot["right_untucked"]))
        self.camera = SimCamera(scene, frame_effect=p.frame_effect() if p is not None else None)
        self.planner = PickPlacePlanner(self.ik, self.limits, self.workspace,
                                        puck_visible=self._puck_visible)
        self._joint_ids = [j for j in range(scene.model.njnt)
                           if scene.model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
        self.joint_names = tuple(scene.model.joint(j).name for j in self._joint_ids)
        self._joint_qpos_adr = np.array([scene.model.jnt_qposadr[j] for j in self._joint_ids])
        self._kp = scene.model.actuator_gainprm[scene.arm_actuators, 0]
        self._kv = -scene.model.actuator_biasprm[scene.arm_actuators, 2]
        # Calibrated first (the arm held clear, the capture moves it anyway): the retract search
        # projects the robot model through the calibrated camera, as the real robot's does.
        self._set_home(self.config.start_cell, arm_q=np.array(self.workspace.robot["right_clear"], dtype=float))
        self.calibration = self._camera_calibration()
        silhouette = RobotSilhouette(self.calibration.info, self.calibration.pose, self.workspace.table_top_corners())
        self.arm_remover = ArmRemover(silhouette, self.calibration.background, self.config.arm_removal_margin_px)
        self.locator = PuckLocator(self.calibration, self.workspace)  # where the camera sees the puck
        self.puck_visibility = PuckVisibility(self.arm_remover, self.calibration, self.workspace)
        self._retract_cache = RetractCache(self.config.workspace_file, self.planner.geometry, RETRACT_CHECK,
                                           self.puck_visibility.cache_key())
        self.planner.add_known_retracts(self._retract_cache.load())
        self._set_home(self.config.start_cell)

    def _camera_calibration(self) -> CameraCalibration:
        """The calibration named in the config, else one made now from the empty scene, with the
        intrinsics the workspace config gives (the sim's camera has no lens distortion)."""
        cam = self.workspace.camera
        if self.config.calibration_dir is not None:
            calibration = CameraCalibration.load(self.config.calibration_dir)
            if (calibration.info.width, calibration.info.height) != (cam.width, cam.height):
                raise DriverError(f"the calibration in {self.config.calibration_dir} is for a "
                                  f"{calibration.info.width} x {calibration.info.height} camera, "
                                  f"this one is {cam.width} x {cam.height}")
            return calibration
        scene = self._capture_empty_scene()
        info, _ = workspace_camera(cam)
        return calibrate_camera(scene.grid_image, scene.background, info, self.workspace)

    def _close(self) -> None:
        if getattr(self, "_retract_cache", None) is not None:
            self._retract_cache.save(self.planner.known_retracts())
        if self.camera is not None:
            self.camera.close()
            self.camera = None

    def _set_home(self, cell: Cell, arm_q: np.ndarray | None = None) -> None:
        """Left arm tucked, right arm retracted from ``cell`` (or clear of the camera's view in
        kinematic mode; or at ``arm_q``), puck in ``cell``, everything at rest."""
        m, d, s = self.scene.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        left = np.array(self.workspace.robot["left_tucked"])
        for joint, q in zip(baxter.LEFT_ARM_JOINTS, left):
            d.qpos[m.joint(joint).qposadr[0]] = q
        d.ctrl[s.left_actuators] = left
        self._set_arm(self._rest_pose(cell) if arm_q is None else arm_q)
        d.ctrl[s.gripper_actuator] = _FINGER_OPEN
        self._place_puck(cell)

    def _set_arm(self, q: np.ndarray) -> None:
        d, s = self.data, self.scene
        d.qpos[s.arm_qpos_adr] = q
        d.qvel[s.arm_dof_adr] = 0.0
        d.ctrl[s.arm_actuators] = q
        mujoco.mj_forward(s.model, d)

    # -- ground truth (the sim knows where the puck really is) ----------------------------------
    @property
    def puck_cell(self) -> Cell:
        return self._puck_cell

    def puck_position(self) -> np.ndarray:
        return self.data.xpos[self.scene.puck_body].copy()

    def true_puck_cell(self) -> tuple[Cell, float]:
        """The cell nearest to the puck's simulated position, and the distance to its centre."""
        return self.workspace.nearest_cell(self.puck_position()[:2])

    def arm_positions(self) -> np.ndarray:
        return self.data.qpos[self.scene.arm_qpos_adr].copy()

    def gripper_position(self) -> np.ndarray:
        return self.data.xpos[self.scene.gripper_body].copy()

    def render(self, view: View | str = View.CAMERA, antialias: bool = False) -> np.ndarray:
        """The camera's image of the current state (``View.WITHOUT_ROBOT``: the test oracle)."""
        self._require_active()
        return self.camera.render(self.data, View(view), antialias=antialias)

    def describe(self) -> dict:
        cal = self.calibration
        removal = ("removed: robot model + calibrated camera + background (calibration/arm_removal.py)"
                   if self.config.robot_images == "removed" else "hidden by the renderer (test oracle)")
        return {"backend": "mujoco_sim", "motion": self.config.motion, "robot_in_images": removal,
                **({"perturbation": self.config.perturbation} if self.config.perturbation else {}),
                "camera": cal.camera_description(self.workspace, str(self.config.calibration_dir or "calibrated at connect"))}

    def _recording_scene(self):
        return self.workspace, self.calibration

    def _clock(self) -> float:
        return float(self.data.time)

    def _true_puck(self):
        ws = self.world  # the truth: the puck as it really is
        return (self.puck_position(), self.true_puck_cell()[0], float(self.data.time),
                ws.puck_diameter / 2.0, ws.puck_height)

    def _motion_sampler(self):
        """(every how many physics steps to sample, the list samples go to) for a recording;
        (0, None) when nothing records, so an unrecorded run pays nothing."""
        if self._recorder is None:
            return 0, None
        return max(1, int(round(self._recorder.motion_period_s / self.scene.model.opt.timestep))), []

    def _sample(self, samples: list) -> None:
        samples.append((float(self.data.time), self.data.qpos[self._joint_qpos_adr].copy()))

    def _flush_samples(self, samples) -> None:
        if samples:
            self._record_motion(self.joint_names, [t for t, _ in samples], np.stack([q for _, q in samples]))

    def human_demonstrator(self):
        from drivers.mujoco_sim.human import SimHumanDemonstrator

        self._require_active()
        return SimHumanDemonstrator(self)

    # -- hooks ---------------------------------------------------------------------------------
    def _observe(self) -> Observation:
        # One image from the camera to the learning side: the frame, the arm removed from it by
        # the robot model (or, as the oracle, hidden by the renderer), lens distortion undone.
        joint_state = self._read_joint_state()
        # Rendering and removing the arm take tens of ms each on a software renderer, and the
        # scene is often as it was at the last look (the policy looks right after the driver
        # located the puck): the same poses of everything drawn give the same images.
        key = self.camera.pose_key(self.data)
        if self._last_view is not None and self._last_view[0] == key:
            raw, image = (None if a is None else a.copy() for a in self._last_view[1:])
        else:
            if self.config.robot_images == "removed":
                raw = self.camera.render(self.data, View.CAMERA)
                image = self.arm_remover(raw, joint_state).image
            else:
                raw, image = None, self.camera.render(self.data, View.WITHOUT_ROBOT)
            image = undistort(self.calibration.info, image)
            self._last_view = (key, None if raw is None else raw.copy(), image.copy())
        return Observation(image=image, stamp=float(self.data.time), joint_state=joint_state, raw_image=raw)

    def _capture_empty_scene(self) -> EmptyScene:
        """The arm swung clear and the puck lifted off the table for two renders, then put back."""
        d, s = self.data, self.scene
        saved_qpos, saved_qvel, saved_ctrl = d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()
        try:
            self.park_arm_clear()
            d.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = [0.0, 3.0, -0.5]  # on the floor, out of view
            mujoco.mj_forward(s.model, d)
            grid_image = self.camera.render(d, View.CAMERA, antialias=True)
            background = self.camera.render(d, View.CAMERA)
        finally:
            d.qpos[:], d.qvel[:], d.ctrl[:] = saved_qpos, saved_qvel, saved_ctrl
            mujoco.mj_forward(s.model, d)
        return EmptyScene(grid_image=grid_image, background=background, stamp=float(d.time))

    def park_arm_clear(self) -> None:
        """Swing the right arm out of the camera's view (where it waits while a human demonstrates)."""
        self._set_arm(np.array(self.workspace.robot["right_clear"], dtype=float))

    def _read_joint_state(self) -> JointState:
        m, d = self.scene.model, self.data
        qpos = d.qpos[self._joint_qpos_adr].copy()
        qvel = np.array([d.qvel[m.jnt_dofadr[j]] for j in self._joint_ids])
        return JointState(self.joint_names, qpos, qvel, float(d.time))

    def _recover(self) -> None:
        # After a failed motion: let go of the puck where it is and put the arm back at rest,
        # as an operator would; the next reset_puck places the puck again.
        self._release()
        self._set_arm(self._rest_pose(self._puck_cell))

    def _reset_puck(self, cell: Cell) -> None:
        # As if the arm had just placed it there: the puck in ``cell``, the arm retracted.
        self._release()
        self._set_arm(self._rest_pose(cell))
        self._place_puck(cell)

    def _rest_pose(self, cell: Cell) -> np.ndarray:
        if self.config.motion == "kinematic":
            return np.array(self.workspace.robot["right_clear"], dtype=float)
        return self.planner.retract_pose(cell)

    def _puck_visible(self, cell: Cell, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave a puck in ``cell`` (nearly) all in view
        of the calibrated camera? What a real robot can tell, not the rendered truth."""
        return self.puck_visibility.visible_with_arm(cell, self._read_joint_state(), self.scene.arm_joints, arm_q)

    def true_puck_visible_fraction(self, cell: Cell, arm_q: np.ndarray) -> float:
        """The share of a puck in ``cell`` the rendered scene shows with the arm at ``arm_q``:
        the truth the model-based check is tested against."""
        s = self.scene
        probe = mujoco.MjData(s.model)
        probe.qpos[:] = self.data.qpos
        probe.qpos[s.arm_qpos_adr] = arm_q
        probe.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = self.workspace.puck_rest_position(cell)
        probe.qpos[s.puck_qpos_adr + 3 : s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(s.model, probe)
        mujoco.mj_camlight(s.model, probe)  # the camera's pose, which mj_kinematics leaves out
        return float(self.camera.visible_fraction(probe, s.puck_body))

    def _place_puck(self, cell: Cell) -> None:
        m, d, s = self.scene.model, self.data, self.scene
        d.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = self.workspace.puck_rest_position(cell)
        d.qpos[s.puck_qpos_adr + 3 : s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[s.puck_dof_adr : s.puck_dof_adr + 6] = 0.0
        mujoco.mj_forward(m, d)
        self._puck_cell = cell

    def move_puck_by_hand(self, xy) -> None:
        """Put the puck down at ``xy`` (base frame, metres) as a person would: on the table,
        upright, at rest, the arm left where it is and the driver told nothing. Tests use it to
        move the puck behind the driver's back and to place it off a cell's centre."""
        self._require_active()
        xy = np.asarray(xy, dtype=float)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"xy must be two finite numbers (metres), got {xy!r}")
        m, d, s = self.scene.model, self.data, self.scene
        self._release()
        z = self.workspace.table_top_z + self.workspace.puck_height / 2.0
        d.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = [xy[0], xy[1], z]
        d.qpos[s.puck_qpos_adr + 3 : s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[s.puck_dof_adr : s.puck_dof_adr + 6] = 0.0
        mujoco.mj_forward(m, d)

    def _perform(self, action: Action) -> ActionOutcome:
        # Closed through the camera (drivers/closed_loop.py): the puck is picked where the camera
        # sees it and the outcome is where it sees it afterwards. The sim then adds its truth.
        t0 = float(self.data.time)
        outcome = perform_grid_action(action, self.grid, self.workspace, self.config.placement_tolerance_m,
                                      look=self.locate_puck, move=self._move_puck,
                                      clear_view=self._clear_view if self.config.motion == "arm" else None)
        self._puck_cell = outcome.cell
        true_xy = self.puck_position()[:2]
        true_cell, _ = self.true_puck_cell()
        truth = {"true_position_xy": true_xy.tolist(), "true_cell": [true_cell.x, true_cell.y],
                 # how far the puck really came to rest from the centre of the cell it is in
                 "placement_error_m": float(np.linalg.norm(true_xy - self.workspace.cell_centre_xy(true_cell)))}
        if "observed_position_xy" in outcome.detail:
            truth["locator_error_m"] = float(np.linalg.norm(true_xy - np.asarray(outcome.detail["observed_position_xy"])))
        return dataclasses.replace(outcome, duration_s=float(self.data.time) - t0,
                                   detail={"motion": self.config.motion, **outcome.detail, **truth})

    def locate_puck(self):
        """Where the camera sees the puck now (``calibration.puck_locator.PuckSighting``)."""
        return self.locator.locate(self._observe().image)

    def _clear_view(self) -> None:
        """Swing the arm (a planned, tracked motion) to where it hides nothing from the camera."""
        motion = self.planner.clear_view_motion(self.arm_positions())
        if motion is not None:
            self._execute(motion, events=[])
            self._settle()

    def _move_puck(self, cell: Cell, grasp_xy: np.ndarray, target: Cell) -> dict:
        """Pick the puck seen at ``grasp_xy`` (in ``cell``), place it at the centre of ``target``."""
        if self.config.motion == "kinematic":
            self._place_puck(target)
            return {}
        plan = self.planner.plan(self.arm_positions(), cell, target, grasp_xy=grasp_xy)
        trajectory = plan.motion.trajectory
        held = []
        # The fingers hold the puck once they have closed, at the end of the dwell at the grasp:
        # by then the arm has settled where it was sent (at the dwell's start it still lags by
        # a few millimetres, which the weld would carry to the place).
        closed_time = plan.grasp_time + 0.9 * self.planner.geometry.dwell_s
        self._execute(trajectory, events=[(plan.grasp_time, self._close_fingers),
                                          (closed_time, lambda: held.append(self._grasp())),
                                          (plan.release_time, self._release)])
        self._settle()
        return {"trajectory_s": trajectory.duration, "gripper_closed_on_puck": bool(held and held[0])}

    def _send_joint_trajectory(self, trajectory: JointTrajectory) -> None:
        self.check_trajectory(trajectory)
        self._execute(trajectory, events=[])

    def check_trajectory(self, trajectory: JointTrajectory) -> None:
        """Refuse a trajectory this arm must not execute, saying why."""
        if not isinstance(trajectory, JointTrajectory):
            raise CommandRefusedError(f"expected a JointTrajectory, got {type(trajectory).__name__}")
        if tuple(trajectory.joint_names) != self.scene.arm_joints:
            raise CommandRefusedError(
                f"trajectory joints {trajectory.joint_names} are not the arm's joints {self.scene.arm_joints}")
        for point in trajectory.positions:
            self.limits.check_positions(point, "trajectory point")
        try:
            check_trajectory_within_limits(trajectory, self.limits)
        except MotionError as error:
            raise CommandRefusedError(str(error)) from None
        jump = np.abs(trajectory.positions[0] - self.arm_positions())
        if jump.max() > self.config.trajectory_start_tolerance_rad:
            joint = self.scene.arm_joints[int(jump.argmax())]
            raise CommandRefusedError(
                f"trajectory starts {jump.max():.3f} rad from the current position of {joint} "
                f"(at most {self.config.trajectory_start_tolerance_rad} rad allowed)")

    def _command_gripper(self, command: GripperCommand) -> None:
        if command.closed:
            self._close_fingers()
            self._step_for(0.06)  # the fingers close, the arm settles
            self._grasp()
        else:
            self._release()
            self._step_for(0.06)

    def _stop(self) -> None:
        self.data.ctrl[self.scene.arm_actuators] = self.arm_positions()

    # -- physics -------------------------------------------------------------------------------
    def _servo_commands(self, trajectory: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
        """The servo targets for every physics step of ``trajectory``: (times, controls)."""
        dt = self.scene.model.opt.timestep
        steps = int(math.ceil(trajectory.duration / dt)) + 1
        t = np.minimum(np.arange(1, steps + 1) * dt, trajectory.duration)
        targets = np.column_stack([np.interp(t, trajectory.times, trajectory.positions[:, j])
                                   for j in range(len(self.scene.arm_joints))])
        velocities = np.column_stack([np.interp(t, trajectory.times, trajectory.velocities[:, j])
                                      for j in range(len(self.scene.arm_joints))])
        # Velocity feed-forward cancels the servos' damping lag: ctrl = q + (kv / kp) qdot.
        return t, targets + velocities * (self._kv / self._kp)

    def _execute(self, trajectory: JointTrajectory, events) -> None:
        """Track ``trajectory`` with the arm's servos, firing ``events`` (time, callback)."""
        m, d, s = self.scene.model, self.data, self.scene
        dt = m.opt.timestep
        t, controls = self._servo_commands(trajectory)
        steps = len(t)
        pending = sorted(events, key=lambda e: e[0])
        every, samples = self._motion_sampler()
        for k in range(steps):
            while pending and pending[0][0] <= t[k] - dt:
                pending.pop(0)[1]()
            d.ctrl[s.arm_actuators] = controls[k]
            mujoco.mj_step(m, d)
            if every and k % every == 0:
                self._sample(samples)
        for _, callback in pending:
            callback()
        self._flush_samples(samples)
        error = np.abs(self.arm_positions() - trajectory.positions[-1]).max()
        if not np.isfinite(error) or error > 0.2:
            raise MotionError(f"the arm did not follow its trajectory (error {error:.3f} rad at the end)")

    def follow(
        self,
        trajectory: JointTrajectory,
        keep_going: Callable[[], bool],
        check_every_s: float = 0.02,
        realtime_factor: float = 0.0,
        lock: AbstractContextManager | None = None,
    ) -> bool:
        """Track ``trajectory`` as ``send_joint_trajectory`` does, but interruptibly: for a bridge.

        The same servo commands as ``_execute`` (interpolated positions plus the velocity
        feed-forward, one per physics step), in chunks of ``check_every_s`` of simulated time.
        Before each chunk ``keep_going()`` is called; when it returns False the arm is stopped:
        the servos are commanded to the measured position (as ``stop``), the arm is stepped until
        it is at rest there (at most 0.5 s of simulated time, not paced), and False is returned.
        With ``realtime_factor`` > 0, simulated time advances at most ``realtime_factor`` x wall
        time (sleeping between chunks); 0 runs as fast as the CPU allows. ``lock`` (any context
        manager, e.g. a ``threading.Lock``) is held while the simulation steps and released
        between chunks, while sleeping and while ``keep_going`` runs, so other threads can read
        the simulation meanwhile. Returns True when the whole trajectory ran.

        Beyond its joint names the trajectory is not checked here (``check_trajectory`` or the
        bridge's safety check does that first). As ``_execute``: MotionError if the arm ends more than 0.2 rad from the
        last point, which, like any DriverError, puts the driver in ERROR.
        """
        if not (math.isfinite(check_every_s) and check_every_s > 0):
            raise ValueError(f"check_every_s must be a positive number of seconds, got {check_every_s!r}")
        if not (math.isfinite(realtime_factor) and realtime_factor >= 0):
            raise ValueError(f"realtime_factor must be a finite number >= 0, got {realtime_factor!r}")
        guard = lock if lock is not None else nullcontext()
        self._require_active()
        if not isinstance(trajectory, JointTrajectory) or tuple(trajectory.joint_names) != self.scene.arm_joints:
            raise CommandRefusedError(f"follow needs a JointTrajectory of the arm's joints {self.scene.arm_joints}")

        def track() -> bool:
            with guard:
                m, d, s = self.scene.model, self.data, self.scene
                dt = m.opt.timestep
                t, controls = self._servo_commands(trajectory)  # the same as _execute's
                steps = len(t)
            chunk = max(1, int(round(check_every_s / dt)))
            every, samples = self._motion_sampler()
            wall_start = time.monotonic()
            for first in range(0, steps, chunk):
                if not keep_going():
                    with guard:
                        d.ctrl[s.arm_actuators] = self.arm_positions()  # hold where it is
                        for _ in range(int(round(0.5 / dt))):
                            if np.abs(d.qvel[s.arm_dof_adr]).max() < 1e-2:
                                break
                            mujoco.mj_step(m, d)
                        if every:
                            self._sample(samples)
                    self._flush_samples(samples)
                    return False
                last = min(first + chunk, steps)
                with guard:
                    for k in range(first, last):
                        d.ctrl[s.arm_actuators] = controls[k]
                        mujoco.mj_step(m, d)
                        if every and k % every == 0:
                            self._sample(samples)
                if realtime_factor > 0:
                    ahead = wall_start + last * dt / realtime_factor - time.monotonic()
                    if ahead > 0:
                        time.sleep(ahead)
                else:
                    time.sleep(0)  # let threads waiting for the lock in
            self._flush_samples(samples)
            with guard:
                error = np.abs(self.arm_positions() - trajectory.positions[-1]).max()
            if not np.isfinite(error) or error > 0.2:
                raise MotionError(f"the arm did not follow its trajectory (error {error:.3f} rad at the end)")
            return True

        return self._guarded(track)

    def _step_for(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.scene.model.opt.timestep))):
            mujoco.mj_step(self.scene.model, self.data)

    def _settle(self) -> None:
        """Step until the puck and the arm are at rest (or ``max_settle_s`` has passed)."""
        m, d, s = self.scene.model, self.data, self.scene
        for _ in range(int(self.config.max_settle_s / m.opt.timestep)):
            puck_speed = np.abs(d.qvel[s.puck_dof_adr : s.puck_dof_adr + 6]).max()
            arm_speed = np.abs(d.qvel[s.arm_dof_adr]).max()
            if puck_speed < 2e-3 and arm_speed < 2e-3:
                return
            mujoco.mj_step(m, d)

    def _grasp(self) -> bool:
        """Close the fingers. If the puck lies between them, weld it to the gripper where it is:
        the offset measured now is kept, so a grasp off the puck's centre carries it off centre
        and the placement error is what the motion really gives. With nothing between the
        fingers they close on air, as a real gripper's do: no fault; returns whether it holds."""
        m, d, s = self.scene.model, self.data, self.scene
        self._close_fingers()
        offset = self.puck_position() - self.gripper_position()
        if np.linalg.norm(offset[:2]) > 0.012 or abs(offset[2]) > 0.02:
            return False
        # The weld's target: the puck's pose in the gripper's frame, as it is at this instant.
        gripper_rotation = d.xmat[s.gripper_body].reshape(3, 3)
        relpos = gripper_rotation.T @ offset
        gripper_inverse, relquat = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(gripper_inverse, d.xquat[s.gripper_body])
        mujoco.mju_mulQuat(relquat, gripper_inverse, d.xquat[s.puck_body])
        eq = s.grasp_weld
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = relpos
        m.eq_data[eq, 6:10] = relquat
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1
        return True

    def _close_fingers(self) -> None:
        self.data.ctrl[self.scene.gripper_actuator] = _FINGER_CLOSED

    def holding_puck(self) -> bool:
        """Is the puck held by the gripper (welded to it) now?"""
        return bool(self.data.eq_active[self.scene.grasp_weld])

    def _release(self) -> None:
        self.data.ctrl[self.scene.gripper_actuator] = _FINGER_OPEN
        self.data.eq_active[self.scene.grasp_weld] = 0
