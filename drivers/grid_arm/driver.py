"""The one driver: grid actions on any ``Hardware``, closed through its camera.

Everything that is the same for every robot lives here once, above the hardware interface:

  camera frame  ->  ``Perception`` (the camera's pose and the room's light checked, the arm
                    removed by the robot model, lens undone)  ->  Observation (and its check)
  grid action   ->  look (the puck located in the robot's image)
                ->  ``PickPlacePlanner`` (mink IK, ruckig) plans a pick where the puck is seen and
                    a place at the target's centre, ending at a retract point from which the
                    camera sees the puck (searched once per cell and camera, ``RetractCache``)
                ->  ``hardware.pick_place`` executes it
                ->  look again: the outcome is the cell the camera sees the puck in
                    (``lfp_baxter.drivers.grid_arm.closed_loop``: a re-grasp from where it is seen, then a MotionError)

The sim (``lfp_baxter.drivers.mujoco_sim``) and the Zenoh client are this driver over their
hardware; a new robot needs only a ``Hardware``. The hardware's truth (the sim's puck) goes in an
outcome's detail beside what the camera saw; nothing is decided by it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfp_baxter.calibration.perception.arm_removal import DEFAULT_MARGIN_PX
from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.calibration.perception.puck_size import PuckSizeError
from lfp_baxter.calibration.perception.puck_visibility import RETRACT_CHECK
from lfp_baxter.core.errors import CommandRefusedError, DriverError, MotionError
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.core.types import (ActionOutcome, EmptyScene, GripperCommand, JointState, JointTrajectory, Observation,
                        TableSighting)
from lfp_baxter.drivers.driver_interface import RobotDriver
from lfp_baxter.drivers.grid_arm.camera_setup import start_calibration
from lfp_baxter.drivers.grid_arm.closed_loop import carry_puck, perform_grid_action
from lfp_baxter.drivers.hardware import Hardware
from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK
from lfp_baxter.drivers.grid_arm.motion.limits import arm_joint_limits
from lfp_baxter.drivers.grid_arm.motion.pick_place import PickPlacePlanner
from lfp_baxter.drivers.grid_arm.motion.retract_cache import RetractCache
from lfp_baxter.drivers.grid_arm.motion.joint_planning import check_trajectory_within_limits
from lfp_baxter.drivers.grid_arm.perception import Perception
from lfp_baxter.robots.robot_model import load_arm_model
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace

__all__ = ["EMPTY_SCENE_FRAMES", "MOTIONS", "GridArmConfig", "GridArmDriver"]

MOTIONS = ("arm", "kinematic")
EMPTY_SCENE_FRAMES = 8  # frames averaged into a real camera's empty scene (sensor noise)


@dataclass(frozen=True)
class GridArmConfig:
    # What the robot knows of its world; None: its robot's workspace file (robot.toml's workspace).
    workspace_file: Path | None = None
    # "arm": a grid action is a pick-and-place of the arm; "kinematic": the hardware places the
    # puck directly (a simulation only; fast, for experiments).
    motion: str = "arm"
    start_cell: Cell = field(default_factory=lambda: Cell(0, 0))  # where the puck is at connect
    placement_tolerance_m: float = 0.005  # seen this close to the target: at a 4 cm cell, x Workspace.scale
    calibration_dir: Path | None = None  # None: calibrate from the hardware's empty scene at connect
    # Asked to do what the hardware cannot (clear the table for the empty scene): called with
    # what to do, returns when it is done. None: such a request is an error.
    operator: Callable[[str], None] | None = None
    arm_removal_margin_px: int = DEFAULT_MARGIN_PX

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ValueError(f"unknown motion mode {self.motion!r}; expected one of {MOTIONS}")


class GridArmDriver(RobotDriver):
    """``RobotDriver`` over ``hardware``. ``remove_arm`` False: the hardware's frames show no
    robot (the simulation's oracle camera)."""

    def __init__(self, hardware: Hardware, config: GridArmConfig | None = None, remove_arm: bool = True) -> None:
        super().__init__()
        if not isinstance(hardware, Hardware):
            raise TypeError(f"hardware must be a lfp_baxter.drivers.hardware.Hardware, got {type(hardware).__name__}")
        self.hardware = hardware
        self.config = config or GridArmConfig()
        self.remove_arm = bool(remove_arm)
        self.grid.require(self.config.start_cell)
        # The robot (and so its own table) is known once the hardware is open (a remote robot
        # says which it is then); until then the workspace is the config's or the shared table.
        self.robot = None
        self.workspace = load_workspace(self.config.workspace_file or DEFAULT_WORKSPACE_FILE)
        self.calibration: CameraCalibration | None = None
        self.perception: Perception | None = None
        self._retract_cache: RetractCache | None = None
        self._puck_cell = self.config.start_cell
        self._mask_maker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="arm-mask")
        self._arm_moved = True  # since the last look: its next frame is new
        self._last_watched: np.ndarray | None = None  # the image of watch_table's last look
        self._unsaid_corrections: list[dict] = []  # of the camera's pose, since the last view given out

    # -- lifecycle -----------------------------------------------------------------------------
    def _connect(self) -> None:
        hw, cfg = self.hardware, self.config
        hw.open()
        robot = self.robot = hw.robot
        if hw.arm_joint_names != robot.arm_joints:
            raise DriverError(f"the hardware's arm {hw.arm_joint_names} is not {robot.name}'s {robot.arm_joints}")
        self.workspace = load_workspace(self.workspace_file)
        arm_model = load_arm_model(robot)
        self.limits = arm_joint_limits(robot, arm_model)
        self.ik = ArmIK.for_robot(robot, arm_model)
        self.planner = PickPlacePlanner(self.ik, self.limits, self.workspace, puck_visible=self._puck_visible,
                                        clear_posture=robot.clear_posture)
        self.calibration = start_calibration(hw, self.workspace, cfg.calibration_dir)
        if self.calibration is not None:
            self.perception = Perception(self.calibration, self.workspace, self.remove_arm, cfg.arm_removal_margin_px,
                                         robot)
            try:  # once, before the retract points (they must leave this puck in view) and any start
                self.perception.measure_puck(lambda: self._look().image, self._clear_view_for_a_person)
            except PuckSizeError as error:
                raise DriverError(f"the robot could not measure its puck at start-up: {error}") from None
        # Retract points chosen by the robot model's silhouette, searched once per cell and camera
        # pose per machine (none without a calibration).
        camera = "uncalibrated" if self.perception is None else self.perception.cache_key()
        self._retract_cache = RetractCache(self.workspace_file, self.planner.geometry, RETRACT_CHECK, camera, robot)
        self.planner.add_known_retracts(self._retract_cache.load())
        if hw.serves("reset_puck") and self.perception is not None:
            hw.reset_puck(cfg.start_cell, self._rest_pose(cfg.start_cell))  # as if the arm had just put it there

    @property
    def workspace_file(self) -> Path:
        """The workspace file the robot works at: the config's, else its robot's (once connected)."""
        if self.config.workspace_file is not None:
            return Path(self.config.workspace_file)
        return DEFAULT_WORKSPACE_FILE if self.robot is None else self.robot.workspace_file

    def _close(self) -> None:
        self._mask_maker.shutdown(wait=False)
        try:
            if self._retract_cache is not None:
                self._retract_cache.save(self.planner.known_retracts())
        finally:
            self.hardware.close()

    def _recover(self) -> None:
        # The hardware lets go of the puck, the arm back to rest (on a real robot an operator's job)
        self.hardware.recover(self._rest_pose(self._puck_cell) if self.planner_ready else None)

    @property
    def planner_ready(self) -> bool:
        return self.perception is not None or self.config.motion == "kinematic"

    def _require_calibrated(self) -> None:
        if self.perception is None:  # refused before anything moves: the driver stays active
            raise CommandRefusedError(
                "this robot has no camera calibration and its hardware cannot capture the empty scene "
                "itself: run `lfp calibrate --driver ... --out CAL` and pass `--calibration CAL`")

    # -- what the camera sees ------------------------------------------------------------------
    @property
    def puck_cell(self) -> Cell:
        return self._puck_cell

    def _observe(self) -> Observation:
        """A view for the caller: its check names every correction since the last one given out."""
        observation = self._look()
        check = dataclasses.replace(observation.check, corrections=tuple(self._unsaid_corrections))
        self._unsaid_corrections.clear()
        return dataclasses.replace(observation, check=check)

    def _look(self) -> Observation:
        self._require_calibrated()
        # The robot's mask depends on its joint state alone: after the arm moved it is drawn while
        # the frame is taken (a render, a query), used if the frame shows the arm in that state;
        # an unmoved arm's look is mostly at a frame seen before, whose robot image is kept.
        mask = None
        if self.remove_arm and self._arm_moved:
            state = self.hardware.joint_state()
            mask = self._mask_maker.submit(self.perception.arm_mask, state)
        self._arm_moved = False
        frame = self.hardware.camera_frame()
        early = None if mask is None else mask.result()
        same = early is not None and np.array_equal(frame.joint_state.position, state.position) \
            and frame.joint_state.names == state.names
        # the puck's cell left out of the camera's check of its pose (RoomChangedError: past following)
        image = self.perception.robot_image(frame, early if same else None, puck_cell=self._puck_cell)
        check = self.perception.last_check
        self._unsaid_corrections.extend(check.corrections)  # a recording logs them with the view given out
        return Observation(image=image, stamp=frame.stamp, joint_state=frame.joint_state,
                           raw_image=frame.image.copy() if self.remove_arm else None, check=check)

    def locate_puck(self):
        """Where the camera sees the puck now (``lfp_baxter.calibration.perception.puck_locator.PuckSighting``)."""
        return self.perception.locate(self._look().image)

    # -- watching a person at the table (lfp_baxter.core.robot.TableWatcher) ------------------------------
    def watch_table(self) -> TableSighting:
        """One look at the table while a person demonstrates: the robot's image, its difference
        from the empty scene (a hand in view) and from the last look's image (still or not), and
        the puck's sighting in it (``lfp_baxter.calibration.perception.scene_change``, ``lfp_baxter.calibration.perception.puck_locator``)."""
        sighting = self._call(self._watch_table)
        if self._recorder is not None:
            self._recorder.log_observation(sighting.observation)
        return sighting

    def _watch_table(self) -> TableSighting:
        self._require_calibrated()
        observation = self._observe()
        image, change = observation.image, self.perception.scene_change
        changed = change.changed_px(image)
        moved = -1 if self._last_watched is None else change.moved_px(self._last_watched, image)
        self._last_watched = image
        puck = self.perception.locate(image)
        return TableSighting(observation=observation, changed_px=changed, moved_px=moved,
                             hand_in_view=changed > change.hand_min_px,
                             puck_cell=puck.cell if puck.found and self.grid.contains(puck.cell) else None,
                             puck_xy=None if puck.position_xy is None else tuple(float(v) for v in puck.position_xy),
                             puck_detail=puck.detail)

    def clear_view(self) -> None:
        """Swing the arm clear of the camera's view, where it waits while a person demonstrates
        (a planned motion; in kinematic mode, on a simulation, the arm is put there)."""
        self._call(self._clear_view_for_a_person)

    def _clear_view_for_a_person(self) -> None:
        self._require_calibrated()
        if self.config.motion == "arm":
            self._clear_view()
        elif self.hardware.serves("park_arm_clear"):
            self._arm_moved = True
            self.hardware.park_arm_clear()

    def _puck_visible(self, cell: Cell, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave a puck in ``cell`` (nearly) all in view
        of the calibrated camera? What a real robot can tell, not a rendered truth."""
        self._require_calibrated()
        return self.perception.puck_visible(cell, self.hardware.joint_state(), self.hardware.arm_joint_names, arm_q)

    def background(self) -> np.ndarray:
        self._require_active()
        if self.perception is None:
            raise DriverError("this robot has no calibrated camera, so no background of its room "
                              "(run lfp calibrate and pass --calibration)")
        return self.perception.background()  # the room as it is now (its light followed)

    # -- grid actions --------------------------------------------------------------------------
    def _perform(self, action: Action) -> ActionOutcome:
        self._require_calibrated()
        t0 = self.hardware.clock()
        outcome = perform_grid_action(action, self.grid, self.workspace, self.config.placement_tolerance_m * self.workspace.scale,
                                      look=self.locate_puck, move=self._move_puck,
                                      clear_view=self._clear_view if self.config.motion == "arm" else None)
        self._puck_cell = outcome.cell
        return dataclasses.replace(outcome, duration_s=self.hardware.clock() - t0,
                                   detail={"motion": self.config.motion, **outcome.detail, **self._truth(outcome)})

    def _truth(self, outcome: ActionOutcome) -> dict:
        """The hardware's truth beside what the camera saw, where it has one (the simulation)."""
        truth = getattr(self.hardware, "true_puck_cell", None)
        if truth is None:
            return {}
        true_xy = self.hardware.puck_position()[:2]
        true_cell, _ = truth()
        found = {"true_position_xy": true_xy.tolist(), "true_cell": [true_cell.x, true_cell.y],
                 # how far the puck really came to rest from the centre of the cell it is in
                 "placement_error_m": float(np.linalg.norm(true_xy - self.workspace.cell_centre_xy(true_cell)))}
        if "observed_position_xy" in outcome.detail:
            found["locator_error_m"] = float(np.linalg.norm(true_xy - np.asarray(outcome.detail["observed_position_xy"])))
        return found

    def _move_puck(self, cell: Cell, grasp_xy: np.ndarray, target: Cell) -> dict:
        """Pick the puck seen at ``grasp_xy`` (in ``cell``), place it at the centre of ``target``."""
        if self.config.motion == "kinematic":
            self.hardware.reset_puck(target)
            return {}
        plan = self.planner.plan(self.hardware.arm_position(), cell, target, grasp_xy=grasp_xy)
        self._arm_moved = True
        report = self.hardware.pick_place(plan.pick_place_motion)
        if not report.completed:
            raise MotionError(f"the pick-and-place from {cell} to {target} was stopped in segment {report.segment}")
        return {"trajectory_s": plan.duration, "gripper_closed_on_puck": bool(report.closed_on_object),
                "hardware_s": report.duration_s}

    def _clear_view(self) -> None:
        """Swing the arm (a planned motion) to where it hides nothing from the camera."""
        motion = self.planner.clear_view_motion(self.hardware.arm_position())
        if motion is not None:
            self._arm_moved = True
            if not self.hardware.follow(motion):
                raise MotionError("the motion clearing the camera's view was stopped")
            self.hardware.settle()

    def _rest_pose(self, cell: Cell) -> np.ndarray:
        if self.config.motion == "kinematic":
            return np.array(self.robot.clear_posture, dtype=float)
        return self.planner.retract_pose(cell)

    def _reset_puck(self, cell: Cell) -> None:
        self._arm_moved = True
        if self.hardware.serves("reset_puck"):  # a simulation: as if the arm had just placed it there
            self._require_calibrated()
            self.hardware.reset_puck(cell, self._rest_pose(cell))
        else:  # a real robot: the arm carries the puck there from where it is seen
            self._require_calibrated()
            carry_puck(cell, self.workspace, self.config.placement_tolerance_m * self.workspace.scale, self.locate_puck,
                       self._move_puck, self._clear_view)
        self._puck_cell = cell

    def _capture_empty_scene(self) -> EmptyScene:
        if self.hardware.serves("empty_scene"):
            return self.hardware.empty_scene()
        return self._empty_scene_with_an_operator()

    def _empty_scene_with_an_operator(self) -> EmptyScene:
        """A real robot's empty scene: the arm swung clear of the camera's view, the operator
        clears the table, frames averaged (the grid image) and their median (the background)."""
        ask = self.config.operator
        if ask is None:
            raise DriverError("this robot cannot clear the table itself: capturing the empty scene needs an "
                              "operator (`lfp calibrate` asks one)")
        self._clear_view()
        ask("take the puck and anything else off the table (the arm is clear of the camera), then confirm")
        frames = []
        for _ in range(EMPTY_SCENE_FRAMES):
            frames.append(self.hardware.camera_frame().image)
            time.sleep(0.05)
        stack = np.stack(frames).astype(np.float32)
        scene = EmptyScene(grid_image=np.clip(np.rint(stack.mean(axis=0)), 0, 255).astype(np.uint8),
                           background=np.median(stack, axis=0).astype(np.uint8), stamp=self.hardware.clock())
        ask("put the puck back on the grid, then confirm")
        return scene

    # -- joints, gripper, stop -----------------------------------------------------------------
    def _read_joint_state(self) -> JointState:
        return self.hardware.joint_state()

    def arm_positions(self) -> np.ndarray:
        return self.hardware.arm_position()

    def _send_joint_trajectory(self, trajectory: JointTrajectory) -> None:
        self.check_trajectory(trajectory)
        self._arm_moved = True
        if not self.hardware.follow(trajectory):
            raise MotionError("the trajectory was stopped before its end")

    def check_trajectory(self, trajectory: JointTrajectory) -> None:
        """Refuse a trajectory this arm must not execute, saying why."""
        joints = self.hardware.arm_joint_names
        if not isinstance(trajectory, JointTrajectory):
            raise CommandRefusedError(f"expected a JointTrajectory, got {type(trajectory).__name__}")
        if tuple(trajectory.joint_names) != tuple(joints):
            raise CommandRefusedError(f"trajectory joints {trajectory.joint_names} are not the arm's joints {joints}")
        for point in trajectory.positions:
            self.limits.check_positions(point, "trajectory point")
        try:
            check_trajectory_within_limits(trajectory, self.limits)
        except MotionError as error:
            raise CommandRefusedError(str(error)) from None
        jump = np.abs(trajectory.positions[0] - self.hardware.arm_position())
        tolerance = self.hardware.start_tolerance_rad
        if jump.max() > tolerance:
            raise CommandRefusedError(f"trajectory starts {jump.max():.3f} rad from the current position of "
                                      f"{joints[int(jump.argmax())]} (at most {tolerance} rad allowed)")

    def _command_gripper(self, command: GripperCommand) -> None:
        self._arm_moved = True
        self.hardware.gripper(command)

    def _stop(self) -> None:
        self.hardware.stop()

    # -- description and recording -------------------------------------------------------------
    def describe(self) -> dict:
        removal = ("removed: robot model + calibrated camera + background (calibration/perception/arm_removal.py)"
                   if self.remove_arm else "hidden by the renderer (test oracle)")
        camera = (None if self.calibration is None else self.calibration.camera_description(
            self.workspace, str(self.config.calibration_dir or "calibrated at connect")))
        puck = None if self.perception is None else self.perception.puck_size.as_dict()  # what the robot measured
        return {**self.hardware.describe(), "motion": self.config.motion, "robot_in_images": removal,
                "camera": camera, "puck": puck}

    def attach_recorder(self, recorder) -> None:
        self.hardware.recorder = recorder  # the hardware logs the motions it executes
        super().attach_recorder(recorder)

    def _recording_scene(self):
        return self.hardware.robot_urdf(), self.workspace, self.calibration, self.hardware.arm_joint_names

    def _clock(self) -> float:
        return self.hardware.clock()

    def _true_puck(self):
        if getattr(hw := self.hardware, "true_puck_cell", None) is None:
            return None
        world = hw.world  # the truth: the puck as it really is
        return hw.puck_position(), hw.true_puck_cell()[0], hw.clock(), world.puck_diameter / 2.0, world.puck_height
