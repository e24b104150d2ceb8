"""The MuJoCo simulation behind the driver interface: ``GridArmDriver`` over ``MujocoHardware``.

The robot is one of the catalogue (``SimConfig.robot``, Baxter by default; ``robots/<name>/``).
By default a grid action is a real pick-and-place of its arm: gripper waypoints solved by
mink IK, joined by ruckig jerk-limited trajectories, tracked by position servos in MuJoCo physics
(``lfp_baxter.drivers.mujoco_sim.hardware``), closed through the camera as on every backend
(``lfp_baxter.drivers.grid_arm.driver``). ``SimConfig(motion="kinematic")`` instead places the puck directly,
with no arm motion: a fast mode for experiments only.

The robot's images are made as on the real robot: the camera's frame (robot and all) has the arm
removed by the robot model and the calibrated camera. The camera is calibrated at connect from an
image of the empty grid, as ``lfp calibrate`` does, unless ``SimConfig.calibration_dir`` names a
calibration written by it. ``robot_images="hidden"`` instead hides the robot in the renderer: the
oracle the removal is tested against. A perturbation (``drivers/mujoco_sim/perturbations.py``)
changes the simulated world; the robot keeps the nominal workspace and is never told.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.grid_arm.driver import GridArmConfig, GridArmDriver
from lfp_baxter.drivers.mujoco_sim.camera import View
from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
from lfp_baxter.drivers.mujoco_sim.human import SimHumanDemonstrator
from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot
from lfp_baxter.robots.workspace import load_workspace

__all__ = ["ROBOT_IMAGES", "MujocoSimDriver", "SimConfig", "robot_workspace", "sim_hardware"]

ROBOT_IMAGES = ("removed", "hidden")  # arm removal (default), or the renderer's oracle


@dataclass(frozen=True)
class SimConfig(GridArmConfig):
    max_settle_s: float = 0.6  # after a motion, wait at most this long for the puck to rest
    trajectory_start_tolerance_rad: float = 0.02  # a commanded trajectory must start here
    robot_images: str = "removed"
    perturbation: str | None = None  # a named change of the simulated world
    robot: str = DEFAULT_ROBOT  # which robot of the catalogue (robots/<name>/robot.toml) is simulated

    def __post_init__(self) -> None:
        super().__post_init__()
        load_robot(self.robot)  # an unknown name fails here, naming the catalogue's robots
        if self.perturbation is not None:
            get_perturbation(self.perturbation)  # an unknown name fails here, naming the known ones
        if self.robot_images not in ROBOT_IMAGES:
            raise ValueError(f"unknown robot_images {self.robot_images!r}; expected one of {ROBOT_IMAGES}")


def robot_workspace(config: SimConfig):
    """The world ``config``'s robot works at: the config's workspace file, else its robot's."""
    return load_workspace(config.workspace_file or load_robot(config.robot).workspace_file)


def sim_hardware(config: SimConfig, nominal_workspace, perturbation=None, **options) -> MujocoHardware:
    """The simulated hardware ``config`` describes (its robot): the nominal world, or as
    ``perturbation`` changes it. ``options``: ``MujocoHardware``'s (a bridge's realtime_factor,
    check_every_s)."""
    p = perturbation
    world = p.world_workspace(nominal_workspace) if p is not None else nominal_workspace
    return MujocoHardware(world, start_cell=config.start_cell, edit=p.spec if p is not None else None,
                          frame_effect=p.frame_effect() if p is not None else None,
                          robot_in_frames=config.robot_images == "removed", max_settle_s=config.max_settle_s,
                          start_tolerance_rad=config.trajectory_start_tolerance_rad,
                          changes=p.over_time if p is not None else (), robot=load_robot(config.robot),
                          **options)


class MujocoSimDriver(GridArmDriver):
    """The driver over a simulated robot (``SimConfig.robot``), with the simulation's truth and test hooks beside it."""

    def __init__(self, config: SimConfig | None = None) -> None:
        config = config or SimConfig()
        self.perturbation = None
        if config.perturbation is not None:
            self.perturbation = get_perturbation(config.perturbation)
        hardware = sim_hardware(config, robot_workspace(config), self.perturbation)
        super().__init__(hardware, config, remove_arm=config.robot_images == "removed")
        self.world = hardware.world  # the world the sim builds (the robot knows ``workspace``)

    def describe(self) -> dict:
        described = super().describe()
        if self.config.perturbation:
            described["perturbation"] = self.config.perturbation
        return described

    def human_demonstrator(self):
        """The simulated human who demonstrates in view of this robot's camera."""
        self._require_active()
        return SimHumanDemonstrator(self.hardware, self)

    # -- the simulation's truth and hooks (tests and the evaluation's checks) -------------------
    @property
    def scene(self):
        return self.hardware.scene

    @property
    def data(self):
        return self.hardware.data

    @property
    def camera(self):
        return self.hardware.camera

    def render(self, view: View | str = View.CAMERA, antialias: bool = False) -> np.ndarray:
        """The camera's image of the current state (``View.WITHOUT_ROBOT``: the test oracle)."""
        self._require_active()
        return self.hardware.render(view, antialias)

    def puck_position(self) -> np.ndarray:
        return self.hardware.puck_position()

    def true_puck_cell(self) -> tuple[Cell, float]:
        """The cell nearest to the puck's simulated position, and the distance to its centre."""
        return self.hardware.true_puck_cell()

    def true_room_change(self) -> dict | None:
        """How the sim's changes over time have changed its room so far (``world_change_state``),
        with ``changed``: whether anything the camera sees differs yet from the room the robot
        calibrated in; None for a room that does not change during the run. The evaluation's
        truth check only (which starts ran after a change), never the robot's."""
        if self.perturbation is None or not self.perturbation.over_time:
            return None
        state = self.hardware.world_change_state()
        changed = (state["light_factor"] != 1.0 or state["camera_moved_m"] > 0.0 or state["camera_turned_deg"] > 0.0
                   or bool(state["shadows"]) or bool(state["object_dropped"]))
        return {**state, "changed": changed}

    def gripper_position(self) -> np.ndarray:
        return self.hardware.gripper_position()

    def holding_puck(self) -> bool:
        return self.hardware.holding_puck()

    def true_puck_visible_fraction(self, cell: Cell, arm_q: np.ndarray) -> float:
        return self.hardware.true_puck_visible_fraction(cell, arm_q)

    def park_arm_clear(self) -> None:
        self.hardware.park_arm_clear()

    def set_arm(self, q: np.ndarray) -> None:
        """Put the arm at ``q`` at once, at rest (tests and benches)."""
        self.hardware.set_arm(q)

    def move_puck_by_hand(self, xy) -> None:
        """Put the puck down at ``xy`` (base frame, metres) as a person would, the driver told
        nothing: tests move the puck behind the driver's back and off a cell's centre."""
        self._require_active()
        self.hardware.move_puck_by_hand(xy)
