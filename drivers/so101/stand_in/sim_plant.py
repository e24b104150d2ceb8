"""The stand-in's servos moved by the MuJoCo SO-101: a ``ServoPlant`` over ``MujocoHardware``'s physics.

A sync-written goal becomes the sim's position servo target for that joint; present positions,
speeds and loads are read back from the physics and converted to shaft ticks through the stand-in's
own mounting (``SERVO_MOUNTING``: where each shaft reads the joint's zero and which way it turns,
none of them the identity, so that a wrong calibration shows as a wrong motion). The physics is
stepped in real time: every call first steps it up to the wall clock (at most ``max_catch_up_s``
at once; a host too slow for that lets simulated time fall behind, counted in ``lagged_s``).

The jaw: a goal past the middle of its open and closed angles closes the fingers and, the sim's
grip delay later, grasps (``physics.grasp``: the puck welded if it lies between the fingers, as
``MujocoHardware.pick_place`` does); a goal back past the middle lets go. That is the stand-in's
world, the simulator's truth on the stand-in's side of the bus only.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping

import mujoco
import numpy as np

from lfp_baxter.drivers.mujoco_sim import physics
from lfp_baxter.drivers.mujoco_sim.hardware import GRIP_DELAY_S, MujocoHardware
from lfp_baxter.drivers.so101.calibration import ArmCalibration, JointCalibration
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS, TICKS_PER_TURN, radians_to_ticks, ticks_to_radians

__all__ = ["HOMING_OFFSETS", "SERVO_MOUNTING", "SimServoPlant", "stand_in_calibration"]

#: servo id -> (shaft ticks at the joint's zero, +1 if the shaft's ticks grow with the joint's angle).
SERVO_MOUNTING = {1: (1890, 1), 2: (2215, -1), 3: (1960, 1), 4: (2120, -1), 5: (2010, 1), 6: (1830, -1)}
#: servo id -> the Homing_Offset each stand-in servo has in its memory (Present_Position = shaft - offset).
HOMING_OFFSETS = {1: 40, 2: -120, 3: 75, 4: -30, 5: 10, 6: -60}
#: The STS3215's stall torque at 7.4 V (19.5 kg cm): a load of 1000 (100 %).
_STALL_TORQUE_NM = 1.91


class SimServoPlant:
    """The six servos of ``sim`` (a ``MujocoHardware`` of the SO-101, opened). Thread-safe: it
    holds the sim's lock while it steps or reads."""

    def __init__(self, sim: MujocoHardware, mounting: Mapping[int, tuple[int, int]] = SERVO_MOUNTING,
                 clock: Callable[[], float] = time.monotonic, max_catch_up_s: float = 0.25) -> None:
        if sim.scene is None:
            raise ValueError("open the simulation before its plant")
        self.sim, self.clock, self.max_catch_up_s = sim, clock, float(max_catch_up_s)
        model = sim.scene.model
        self.names = {servo_id: name for name, servo_id in SO101_SERVO_IDS.items()}
        self.mounting = {int(i): (int(z), int(d)) for i, (z, d) in mounting.items()}
        joints = {i: model.joint(self.names[i]) for i in self.names}
        self._qpos = {i: int(j.qposadr[0]) for i, j in joints.items()}
        self._dof = {i: int(j.dofadr[0]) for i, j in joints.items()}
        self._actuator = {i: self._actuator_of(model, int(j.id)) for i, j in joints.items()}
        self._jaw = SO101_SERVO_IDS["gripper"]
        self._jaw_middle = (sim.robot.gripper_open + sim.robot.gripper_closed) / 2.0
        self._closing_sign = math.copysign(1.0, sim.robot.gripper_closed - sim.robot.gripper_open)
        self._limp: set[int] = set(self.names)  # torque off until enabled, as a servo at power-on
        self._grasp_at: float | None = None  # sim time of the pending grasp
        self._lock = threading.Lock()
        self._wall_origin, self._sim_origin = clock(), float(sim.data.time)
        self.lagged_s = 0.0
        self._dt = float(model.opt.timestep)

    @staticmethod
    def _actuator_of(model, joint_id: int) -> int:
        for a in range(model.nu):
            if model.actuator_trnid[a, 0] == joint_id:
                return a
        raise ValueError(f"no actuator drives joint {model.joint(joint_id).name}")

    # -- ServoPlant ----------------------------------------------------------------------------------
    def set_goals(self, goals: Mapping[int, int]) -> None:
        with self._lock, self.sim.lock:
            self._advance()
            d = self.sim.data
            for servo_id, shaft in goals.items():
                q = self._radians(servo_id, shaft)
                if servo_id == self._jaw:
                    self._jaw_goal(q)
                d.ctrl[self._actuator[servo_id]] = q

    def present(self) -> dict[int, tuple[int, int, int]]:
        with self._lock, self.sim.lock:
            self._advance()
            d = self.sim.data
            out = {}
            for servo_id in self.names:
                zero, direction = self.mounting[servo_id]
                ticks = round(zero + direction * radians_to_ticks(float(d.qpos[self._qpos[servo_id]])))
                speed = round(direction * radians_to_ticks(float(d.qvel[self._dof[servo_id]])))
                load = direction * float(d.actuator_force[self._actuator[servo_id]]) / _STALL_TORQUE_NM * 1000
                out[servo_id] = (ticks % TICKS_PER_TURN, speed, int(max(-1000, min(1000, round(load)))))
            return out

    def torque(self, servo_id: int, on: bool) -> None:
        with self._lock, self.sim.lock:
            self._advance()
            if servo_id not in self.names:
                raise KeyError(f"the plant has no servo {servo_id} (it has {sorted(self.names)})")
            if on:
                self._limp.discard(servo_id)
            else:
                self._limp.add(servo_id)

    # -- the stand-in's extras -------------------------------------------------------------------------
    def resynchronise(self) -> None:
        """After the sim was set from outside (a puck reset, the arm placed): the physics' clock
        taken as now, any pending grasp dropped (the sim let go of the puck)."""
        with self._lock, self.sim.lock:
            self._wall_origin, self._sim_origin = self.clock(), float(self.sim.data.time)
            self._grasp_at = None

    # -- physics -------------------------------------------------------------------------------------
    def _radians(self, servo_id: int, shaft_ticks: float) -> float:
        zero, direction = self.mounting[servo_id]
        return direction * ticks_to_radians(shaft_ticks - zero)

    def _jaw_goal(self, q: float) -> None:
        closing = (q - self._jaw_middle) * self._closing_sign > 0
        scene, d = self.sim.scene, self.sim.data
        if closing and self._grasp_at is None and not self.sim.holding_puck():
            self._grasp_at = float(d.time) + GRIP_DELAY_S
        elif not closing:
            self._grasp_at = None
            physics.release(scene, d)

    def _advance(self) -> None:
        """Step the physics up to the wall clock (the caller holds the locks)."""
        m, d, scene = self.sim.scene.model, self.sim.data, self.sim.scene
        behind = (self.clock() - self._wall_origin) - (float(d.time) - self._sim_origin)
        if behind > self.max_catch_up_s:
            self.lagged_s += behind - self.max_catch_up_s
            self._wall_origin += behind - self.max_catch_up_s
            behind = self.max_catch_up_s
        limp = [(self._actuator[i], self._qpos[i]) for i in self._limp]
        for _ in range(int(behind / self._dt)):
            for actuator, qpos in limp:  # limp: the servo's target wherever the joint is
                d.ctrl[actuator] = d.qpos[qpos]
            if self._grasp_at is not None and d.time >= self._grasp_at - 1e-9:
                self._grasp_at = None
                jaw_ctrl = float(d.ctrl[self._actuator[self._jaw]])
                physics.grasp(scene, d)
                d.ctrl[self._actuator[self._jaw]] = jaw_ctrl  # the servo's goal, not the sim's closed angle
            mujoco.mj_step(m, d)


def stand_in_calibration(sim: MujocoHardware, mounting: Mapping[int, tuple[int, int]] = SERVO_MOUNTING,
                         offsets: Mapping[int, int] = HOMING_OFFSETS) -> ArmCalibration:
    """The calibration the stand-in's servos have: what ``lfp_baxter.drivers.so101.calibrate``
    would record on it with a perfect hand (zero at each joint's zero, each range the URDF's)."""
    model = sim.scene.model
    joints = []
    for name, servo_id in SO101_SERVO_IDS.items():
        zero, direction = mounting[servo_id]
        reading_zero = zero - offsets.get(servo_id, 0)
        low, high = (reading_zero + direction * radians_to_ticks(float(r)) for r in model.joint(name).range)
        low, high = sorted((low, high))
        joints.append(JointCalibration(name, servo_id, float(reading_zero), direction,
                                       int(np.floor(low)), int(np.ceil(high))))
    return ArmCalibration(tuple(joints))
