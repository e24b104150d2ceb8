"""The simulated Baxter's physics below its hardware interface: the servos' targets for a
trajectory, stepping until things are at rest, the weld that holds a grasped puck, the puck put
down. Functions of a ``Scene`` and its ``MjData``; the caller (``MujocoHardware``) holds the
simulation's lock.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.robots.scene import Scene

__all__ = ["close_fingers", "grasp_point", "grasp", "hold_still", "put_puck", "release",
           "servo_commands", "settle", "step_for"]

# The fingers hold the puck when its centre lies this close to the TCP (across, along the
# approach), at the reference 4 cm cell; times the table's ``Workspace.scale``.
GRASP_REACH_XY_M = 0.012
GRASP_REACH_Z_M = 0.02



def grasp_point(scene: Scene, data: mujoco.MjData) -> np.ndarray:
    """Where the fingers close (the robot's TCP): its offset in the IK frame's body, in the world."""
    body = scene.gripper_body
    return data.xpos[body] + data.xmat[body].reshape(3, 3) @ np.asarray(scene.robot.tcp_offset_m)


def servo_commands(scene: Scene, trajectory: JointTrajectory, kp: np.ndarray,
                   kv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The arm servos' targets for every physics step of ``trajectory``: (times, controls).
    ``kp``, ``kv``: the servos' position and velocity gains."""
    dt = scene.model.opt.timestep
    steps = int(math.ceil(trajectory.duration / dt)) + 1
    t = np.minimum(np.arange(1, steps + 1) * dt, trajectory.duration)
    n = len(scene.arm_joints)
    targets = np.column_stack([np.interp(t, trajectory.times, trajectory.positions[:, j]) for j in range(n)])
    velocities = np.column_stack([np.interp(t, trajectory.times, trajectory.velocities[:, j]) for j in range(n)])
    # Velocity feed-forward cancels the servos' damping lag: ctrl = q + (kv / kp) qdot.
    return t, targets + velocities * (kv / kp)


def hold_still(scene: Scene, data: mujoco.MjData) -> None:
    """Servos to the measured position, stepped until the arm is at rest (0.5 s at most)."""
    m, d, s = scene.model, data, scene
    d.ctrl[s.arm_actuators] = d.qpos[s.arm_qpos_adr]
    for _ in range(int(round(0.5 / m.opt.timestep))):
        if np.abs(d.qvel[s.arm_dof_adr]).max() < 1e-2:
            break
        mujoco.mj_step(m, d)


def step_for(scene: Scene, data: mujoco.MjData, seconds: float) -> None:
    for _ in range(int(round(seconds / scene.model.opt.timestep))):
        mujoco.mj_step(scene.model, data)


def settle(scene: Scene, data: mujoco.MjData, max_settle_s: float) -> None:
    """Step until the puck and the arm are at rest (or ``max_settle_s`` has passed)."""
    m, d, s = scene.model, data, scene
    for _ in range(int(max_settle_s / m.opt.timestep)):
        puck_speed = np.abs(d.qvel[s.puck_dof_adr: s.puck_dof_adr + 6]).max()
        arm_speed = np.abs(d.qvel[s.arm_dof_adr]).max()
        if puck_speed < 2e-3 and arm_speed < 2e-3:
            return
        mujoco.mj_step(m, d)


def grasp(scene: Scene, data: mujoco.MjData) -> bool:
    """Close the fingers. If the puck lies between them, weld it to the gripper where it is:
    the offset measured now is kept, so a grasp off the puck's centre carries it off centre.
    With nothing between the fingers they close on air: no fault; returns whether it holds."""
    m, d, s = scene.model, data, scene
    close_fingers(scene, data)
    between = d.xpos[s.puck_body] - grasp_point(scene, data)
    scale = s.workspace.scale  # the distances below are for the reference 4 cm cell
    if np.linalg.norm(between[:2]) > GRASP_REACH_XY_M * scale or abs(between[2]) > GRASP_REACH_Z_M * scale:
        return False
    offset = d.xpos[s.puck_body] - d.xpos[s.gripper_body]
    gripper_rotation = d.xmat[s.gripper_body].reshape(3, 3)
    gripper_inverse, relquat = np.zeros(4), np.zeros(4)
    mujoco.mju_negQuat(gripper_inverse, d.xquat[s.gripper_body])
    mujoco.mju_mulQuat(relquat, gripper_inverse, d.xquat[s.puck_body])
    eq = s.grasp_weld  # the weld's target: the puck's pose in the gripper's frame, now
    m.eq_data[eq, 0:3] = 0.0
    m.eq_data[eq, 3:6] = gripper_rotation.T @ offset
    m.eq_data[eq, 6:10] = relquat
    m.eq_data[eq, 10] = 1.0
    d.eq_active[eq] = 1
    return True


def close_fingers(scene: Scene, data: mujoco.MjData) -> None:
    data.ctrl[scene.gripper_actuators] = scene.robot.gripper_closed


def release(scene: Scene, data: mujoco.MjData) -> None:
    """Open the fingers and let go of the puck (the weld off)."""
    data.ctrl[scene.gripper_actuators] = scene.robot.gripper_open
    data.eq_active[scene.grasp_weld] = 0


def put_puck(scene: Scene, data: mujoco.MjData, position) -> None:
    """The puck at ``position`` (base frame), upright and at rest."""
    m, d, s = scene.model, data, scene
    d.qpos[s.puck_qpos_adr: s.puck_qpos_adr + 3] = position
    d.qpos[s.puck_qpos_adr + 3: s.puck_qpos_adr + 7] = [1.0, 0.0, 0.0, 0.0]
    d.qvel[s.puck_dof_adr: s.puck_dof_adr + 6] = 0.0
    mujoco.mj_forward(m, d)
