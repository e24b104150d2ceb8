"""Inverse kinematics of a robot's arm with mink (daqp QP solver).

Targets are grasp points (the robot's TCP, ``[ik].tcp_offset_m`` in its IK frame) with the
gripper at the robot's top-grasp rotation (``[ik].grasp_rotation``). What was learnt bringing
mink up on Baxter's arm shapes this: IK starts from a bent posture (from q = 0 it sticks at joint
limits), a light posture task keeps solutions near the untucked pose (costs >= 1e-2 bias the
result by millimetres), limits are passed by keyword, and a warm start that fails falls back to
a cold start from the posture.

``orientation`` ``"down-axis"`` (a 5-joint arm's top grasp): only the frame's z axis, the approach,
is held to the grasp rotation's; the turn about it is left free (mink's orientation cost
``[1, 1, 0]`` in the frame's own axes) to the posture task. The TCP then turns with that free
yaw, so each iteration aims the frame at the TCP target through the frame's current yaw, and the
tolerance is the angle between the frame's z and the grasp rotation's third column.
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from lfp_baxter.core.errors import MotionError
from lfp_baxter.robots.description import IK_ORIENTATIONS, RobotDescription


@dataclass(frozen=True)
class IKSettings:
    position_tolerance_m: float = 5e-4
    orientation_tolerance_rad: float = np.radians(0.5)
    max_iterations: int = 60
    posture_cost: float = 1e-3
    damping: float = 1e-3
    limit_margin_rad: float = 0.02  # keep solutions this far inside the joint limits


class ArmIK:
    """Solves for the arm's joint angles that put ``frame`` at a pose.

    ``model`` must contain only the arm's joints (see ``lfp_baxter.robots.robot_model.load_arm_model``);
    ``grasp_rotation``: the frame's rotation when none is asked for; ``tcp_offset``: the point
    placed, in the frame (zero: the frame's origin); ``orientation``: one of ``IK_ORIENTATIONS``
    (the module's docstring).
    """

    def __init__(self, model: mujoco.MjModel, posture: np.ndarray, frame: str,
                 settings: IKSettings | None = None, grasp_rotation=np.eye(3), tcp_offset=(0.0, 0.0, 0.0),
                 orientation: str = IK_ORIENTATIONS[0]) -> None:
        if orientation not in IK_ORIENTATIONS:
            raise ValueError(f"IK orientation must be one of {IK_ORIENTATIONS}, got {orientation!r}")
        self.orientation = orientation
        self.model = model
        self.grasp_rotation = np.asarray(grasp_rotation, dtype=float)
        self.tcp_offset = np.asarray(tcp_offset, dtype=float)
        if self.grasp_rotation.shape != (3, 3) or self.tcp_offset.shape != (3,):
            raise ValueError("grasp_rotation must be 3 x 3 and tcp_offset 3 numbers")
        self.settings = settings or IKSettings()
        self.posture = np.asarray(posture, dtype=float)
        if self.posture.shape != (model.nq,):
            raise ValueError(f"posture must have {model.nq} joints, got {self.posture.shape}")
        self.frame = frame
        self.lower = model.jnt_range[:, 0] + self.settings.limit_margin_rad
        self.upper = model.jnt_range[:, 1] - self.settings.limit_margin_rad
        self._configuration = mink.Configuration(model)
        self._frame_task = mink.FrameTask(frame_name=frame, frame_type="body", position_cost=1.0,
                                          orientation_cost=[1.0, 1.0, 0.0] if self._free_yaw else 1.0)
        self._posture_task = mink.PostureTask(model, cost=self.settings.posture_cost)
        self._posture_task.set_target(self.posture)
        self._limits = [mink.ConfigurationLimit(model, min_distance_from_limits=self.settings.limit_margin_rad)]

    @classmethod
    def for_robot(cls, robot: RobotDescription, model: mujoco.MjModel) -> ArmIK:
        """The IK the robot's description sets: its frame, TCP, top-grasp rotation and posture."""
        return cls(model, np.array(robot.ik_posture), robot.ik_frame, IKSettings(posture_cost=robot.posture_cost),
                   grasp_rotation=robot.grasp_rotation, tcp_offset=robot.tcp_offset_m,
                   orientation=robot.ik_orientation)

    @property
    def _free_yaw(self) -> bool:
        return self.orientation == "down-axis"

    def forward(self, q: np.ndarray) -> mink.SE3:
        self._configuration.update(np.asarray(q, dtype=float))
        return self._configuration.get_transform_frame_to_world(self.frame, "body")

    def solve(self, position, rotation: np.ndarray | None = None,
              seed: np.ndarray | None = None) -> np.ndarray:
        """Joint angles putting the TCP at ``position`` with the frame at ``rotation`` (default:
        the grasp rotation); raises MotionError if none."""
        position = np.asarray(position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise MotionError(f"IK target must be 3 finite numbers, got {position!r}")
        rotation = self.grasp_rotation if rotation is None else np.asarray(rotation, dtype=float)
        frame_position = position - rotation @ self.tcp_offset
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), frame_position)
        self._frame_task.set_target(target)
        seeds = [self.posture] if seed is None else [np.asarray(seed, dtype=float), self.posture]
        best = None
        for start in seeds:
            q0 = np.clip(start, self.lower, self.upper)
            errors = (lambda: self._aim(position, rotation[:, 2])) if self._free_yaw else self._frame_error
            q, position_error, angle_error = self._iterate(q0, errors)
            if position_error <= self.settings.position_tolerance_m and angle_error <= self.settings.orientation_tolerance_rad:
                return q
            if best is None or position_error < best[1]:
                best = (q, position_error, angle_error)
        raise MotionError(
            f"IK found no solution for {self.frame} at {position.round(4).tolist()}: "
            f"best error {best[1] * 1000:.1f} mm, {np.degrees(best[2]):.2f} deg"
        )

    def _iterate(self, q0: np.ndarray, errors) -> tuple[np.ndarray, float, float]:
        """mink's steps from ``q0`` until ``errors()`` (the TCP's distance and the angle left, as
        the orientation mode measures them) are well inside the tolerances; then clipped."""
        configuration = self._configuration
        configuration.update(q0)
        tasks = [self._frame_task, self._posture_task]
        s = self.settings
        for _ in range(s.max_iterations):
            position_error, angle_error = errors()
            if position_error <= s.position_tolerance_m * 0.2 and angle_error <= s.orientation_tolerance_rad * 0.2:
                break
            try:
                velocity = mink.solve_ik(configuration, tasks, dt=1.0, solver="daqp",
                                         damping=s.damping, limits=self._limits)
            except mink.NoSolutionFound:
                break
            configuration.integrate_inplace(velocity, 1.0)
        q = np.clip(configuration.q.copy(), self.lower, self.upper)
        configuration.update(q)
        return (q, *errors())

    def _frame_error(self) -> tuple[float, float]:
        """The frame task's position and angle errors now (full orientation)."""
        error = self._frame_task.compute_error(self._configuration)
        return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))

    def _aim(self, position: np.ndarray, approach: np.ndarray) -> tuple[float, float]:
        """The frame task's target from the frame's pose now: its rotation turned the least way that
        puts its z on ``approach`` (its yaw kept), placed so that the TCP lies at ``position``.
        Returns the TCP's distance from ``position`` and the angle from the frame's z to ``approach``."""
        frame = self._configuration.get_transform_frame_to_world(self.frame, "body")
        rotation = frame.rotation().as_matrix()
        z = rotation[:, 2]
        axis = np.cross(z, approach)
        angle = float(np.arctan2(np.linalg.norm(axis), z @ approach))
        if np.linalg.norm(axis) < 1e-9:  # z on approach (nothing to turn) or opposite it (any axis across)
            axis = rotation[:, 0]
        turn = mink.SO3.exp(axis / np.linalg.norm(axis) * angle)
        aimed = turn.as_matrix() @ rotation
        self._frame_task.set_target(mink.SE3.from_rotation_and_translation(
            mink.SO3.from_matrix(aimed), position - aimed @ self.tcp_offset))
        tcp = frame.translation() + rotation @ self.tcp_offset
        return float(np.linalg.norm(tcp - position)), angle
