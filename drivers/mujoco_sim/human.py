"""The simulated human demonstrator: an arm that reaches in from the far side and moves the puck.

The human holds the puck, so its moves are kinematic (the puck goes where the hand goes); the
arm stays in view in every demonstration image, as in the paper. After each move the human can
also draw the hand back for a frame of the puck alone (``observe_withdrawn``). The robot waits with its arm
swung clear of the camera's view; the images are the camera's frames, nothing removed.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core.robot import Demonstrator
from core.errors import CommandRefusedError
from drivers.mujoco_sim.camera import View
from core.types import ActionOutcome, Observation
from core.grid import Cell, HumanMove, parse_move
from robots.human_arm import human_arm_pose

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
        d, s, ws = self.hardware.data, self.hardware.scene, self.driver.workspace
        h = ws.human
        poses = human_arm_pose(h["shoulder_m"], ws.puck_rest_position(cell), ws.puck_diameter / 2,
                               ws.puck_height, h["upper_arm_m"], h["forearm_m"], h["hand_m"])
        for pose in poses:
            mocap = s.human_mocap[pose.name]
            d.mocap_pos[mocap] = pose.centre
            d.mocap_quat[mocap] = pose.quat
        mujoco.mj_forward(s.model, d)

    def _park(self) -> None:
        d, s = self.hardware.data, self.hardware.scene
        for mocap in s.human_mocap.values():
            d.mocap_pos[mocap] = _PARKED
        mujoco.mj_forward(s.model, d)
