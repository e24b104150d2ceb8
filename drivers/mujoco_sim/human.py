"""The simulated human demonstrator: an arm that reaches in from the far side and moves the puck.

The human holds the puck, so its moves are kinematic (the puck goes where the hand goes); the
arm stays in view in every demonstration image, as in the paper. After each move the human can
also draw the hand back for a frame of the puck alone (``observe_withdrawn``). The robot waits with its arm
swung clear of the camera's view; the images are the camera's frames, nothing removed.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lfp_baxter.core.robot import Demonstrator
from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.drivers.mujoco_sim.camera import View
from lfp_baxter.core.types import ActionOutcome, Observation
from lfp_baxter.core.grid import Cell, HumanMove, parse_move
from lfp_baxter.robots.human_arm import human_arm_pose

HUMAN_STEP_S = 1.0  # time a human takes for one move (only the timestamps see it)
_PARKED = np.array([2.0, 0.0, -0.5])


class SimHumanDemonstrator(Demonstrator):
    """The human beside ``hardware`` (a ``MujocoHardware``); ``driver``, the robot's driver over
    it, resets the puck (its recorder logs the human's frames too)."""

    def __init__(self, hardware, driver) -> None:
        self.hardware, self.driver = hardware, driver
        self.cell: Cell | None = None

    def start(self, cell: Cell) -> None:
        self.driver.reset_puck(cell)
        self.hardware.park_arm_clear()
        self.cell = cell
        self._hold(cell)

    def move(self, action: HumanMove | str) -> ActionOutcome:
        if self.cell is None:
            raise CommandRefusedError("the human holds no puck: call start(cell) first")
        action = parse_move(action)  # the human may also step diagonally or two cells (a task file says)
        start = self.cell
        target, moved = self.driver.grid.step(start, action)
        if moved:
            self.driver.reset_puck(target)
            self.hardware.park_arm_clear()
            self.cell = target
            self._hold(target)
        with self.hardware.lock:
            self.hardware.data.time += HUMAN_STEP_S
        return ActionOutcome(action, start, target if moved else start, moved, HUMAN_STEP_S)

    def observe(self) -> Observation:
        driver, hardware = self.driver, self.hardware
        image = driver.render(View.CAMERA)  # refused unless the driver is active
        observation = Observation(image=image, stamp=hardware.clock(), joint_state=hardware.joint_state())
        if driver.recorder is not None:  # the human's frames are camera frames: nothing is removed
            driver.recorder.log_camera_frame(observation.image, observation.stamp)
            driver.recorder.log_joint_state(observation.joint_state)
        return observation

    def observe_withdrawn(self) -> Observation:
        if self.cell is None:
            raise CommandRefusedError("the human holds no puck: call start(cell) first")
        self._park()  # the puck is placed kinematically: it stays where the hand left it
        try:
            return self.observe()
        finally:
            self._hold(self.cell)

    def finish(self) -> None:
        self.cell = None
        self._park()

    def _hold(self, cell: Cell) -> None:
        hold_puck_at(self.hardware, self.driver.workspace, self.driver.workspace.puck_rest_position(cell))

    def _park(self) -> None:
        park_hand(self.hardware)


def hold_puck_at(hardware, workspace, puck_position) -> None:
    """The human's hand holding the puck at ``puck_position`` (its rest position on the table, base
    frame): the arm posed from its shoulder; the puck itself is placed by the caller."""
    d, s, h = hardware.data, hardware.scene, workspace.human
    poses = human_arm_pose(h["shoulder_m"], np.asarray(puck_position, dtype=float), workspace.puck_diameter / 2,
                           workspace.puck_height, h["upper_arm_m"], h["forearm_m"], h["hand_m"], workspace.scale)
    with hardware.lock:
        for pose in poses:
            mocap = s.human_mocap[pose.name]
            d.mocap_pos[mocap] = pose.centre
            d.mocap_quat[mocap] = pose.quat
        mujoco.mj_forward(s.model, d)


def park_hand(hardware) -> None:
    """The human's arm drawn back out of the camera's view."""
    d, s = hardware.data, hardware.scene
    with hardware.lock:
        for mocap in s.human_mocap.values():
            d.mocap_pos[mocap] = _PARKED
        mujoco.mj_forward(s.model, d)
