"""A grid action as a pick-and-place motion of Baxter's arm: gripper waypoints, IK, trajectory.

One action from cell A to cell B, starting wherever the arm rests (normally the retract pose of
the previous action):

  above A  ->  grasp A  [close]  ->  above B  ->  place B  [open]  ->  retract from B

The carry goes straight from the grasp to above B (lift and shift in one segment). The retract
must leave the puck in the overhead camera's view: Baxter's elbow rides high, close to the
camera, and hides much of the grid from most poses near the puck. So each cell gets the first
retract point, from a short list ordered by travel time, from which a ``puck_visible(cell, q)``
check says the camera sees the puck (every backend answers it as a real robot can: the robot
model's mask through the calibrated camera, ``calibration/perception/puck_visibility.py``). The next action
starts from there, so the arm never travels far.
Shared by every backend: the sim executes the trajectory in physics, the Zenoh client sends it
to the bridge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from lfp_baxter.core.errors import MotionError
from lfp_baxter.drivers.hardware import PickPlaceMotion
from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK
from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits, PlannedMotion, plan_through_waypoints
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.core.grid import Cell


@dataclass(frozen=True)
class GraspGeometry:
    """Heights (above the table top) and offsets of the gripper frame's waypoints, metres. The
    defaults are for the reference table's 4 cm cell: ``for_workspace`` scales them to a table."""

    grasp_height: float = 0.010  # gripper frame (finger tips) at the grasp
    place_height: float = 0.011  # a millimetre higher: the puck drops onto the table, never into it
    hover_height: float = 0.035
    dwell_s: float = 0.06  # gripper closing / opening time at the grasp and the release
    # Retract points (dx, dy, height) relative to the cell centre in the base frame, most
    # preferred first (measured: one of the first five serves most cells in ~0.45 s).
    retract_candidates: tuple[tuple[float, float, float], ...] = (
        (0.0, -0.08, 0.06), (0.0, 0.08, 0.06), (-0.08, 0.0, 0.06), (-0.08, 0.08, 0.06),
        (-0.08, -0.08, 0.06), (0.0, -0.16, 0.06), (0.0, 0.16, 0.06), (0.0, 0.08, 0.14),
        (0.0, -0.08, 0.14), (-0.08, 0.08, 0.14), (-0.08, -0.16, 0.06), (-0.08, -0.16, 0.14),
        (-0.16, 0.0, 0.14), (-0.16, -0.16, 0.14),
    )

    def scaled(self, factor: float) -> GraspGeometry:
        """Every length times ``factor`` (the dwell time unchanged)."""
        return GraspGeometry(
            grasp_height=self.grasp_height * factor, place_height=self.place_height * factor,
            hover_height=self.hover_height * factor, dwell_s=self.dwell_s,
            retract_candidates=tuple(tuple(v * factor for v in c) for c in self.retract_candidates))

    @classmethod
    def for_workspace(cls, workspace) -> GraspGeometry:
        """The defaults scaled to ``workspace``'s table (``Workspace.scale``; 1.0 on Baxter's)."""
        return cls().scaled(workspace.scale)


@dataclass(frozen=True)
class PickPlacePlan:
    start: Cell
    target: Cell
    motion: PlannedMotion
    waypoint_names: tuple[str, ...]
    grasp_time: float  # the gripper closes here (trajectory time)
    release_time: float  # and opens here

    @property
    def duration(self) -> float:
        return self.motion.trajectory.duration

    @property
    def pick_place_motion(self) -> PickPlaceMotion:
        """The plan as the hardware executes it: one motion, the gripper acting at its grasp and release."""
        return PickPlaceMotion(self.motion.trajectory, self.grasp_time, self.release_time)

    def segments(self) -> tuple[JointTrajectory, JointTrajectory, JointTrajectory]:
        """The motion cut where the gripper acts (``PickPlaceMotion.segments``): what a
        ``pick_place`` message carries."""
        return self.pick_place_motion.segments()


PuckVisible = Callable[[Cell, np.ndarray], bool]


class PickPlacePlanner:
    def __init__(self, ik: ArmIK, limits: JointLimits, workspace, geometry: GraspGeometry | None = None,
                 puck_visible: PuckVisible | None = None, sample_dt: float = 0.002,
                 clear_posture=None) -> None:
        """``clear_posture``: the robot's arm out of the camera's view (its ``[postures].clear``)."""
        self.ik = ik
        self.clear_posture = None if clear_posture is None else np.asarray(clear_posture, dtype=float)
        self.limits = limits
        self.workspace = workspace
        self.geometry = geometry or GraspGeometry.for_workspace(workspace)
        self.puck_visible = puck_visible
        self.sample_dt = sample_dt
        self._retracts: dict[Cell, np.ndarray] = {}
        self._retract_poses: dict[Cell, np.ndarray] = {}

    def gripper_point(self, cell: Cell, height: float, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
        x, y = self.workspace.cell_centre_xy(cell)
        return np.array([x + dx, y + dy, self.workspace.table_top_z + height])

    def retract_point(self, cell: Cell) -> np.ndarray:
        """Where the gripper waits after placing the puck in ``cell`` (chosen once per cell)."""
        if cell not in self._retracts:
            chosen = None
            for dx, dy, height in self.geometry.retract_candidates:
                point = self.gripper_point(cell, height, dx, dy)
                try:
                    q = self._retract_solution(cell, point)
                except MotionError:
                    continue
                if self.puck_visible is None or self.puck_visible(cell, q):
                    chosen = point
                    break
            if chosen is None:
                raise MotionError(f"no retract point leaves the puck in {cell} visible to the camera")
            self._retracts[cell] = chosen
        return self._retracts[cell]

    def known_retracts(self) -> dict[Cell, np.ndarray]:
        return dict(self._retracts)

    def add_known_retracts(self, retracts: dict[Cell, np.ndarray]) -> None:
        """Reuse retract points chosen earlier (for the same workspace, model and calibrated camera)."""
        self._retracts.update({cell: np.asarray(p, dtype=float) for cell, p in retracts.items()})

    def retract_pose(self, cell: Cell) -> np.ndarray:
        """The arm's joint positions at the retract point of ``cell``: exactly the configuration
        whose view of the puck was checked. (The arm is redundant: solved from another seed, the
        same gripper point can put the elbow over the puck.)"""
        if cell not in self._retract_poses:
            self._retract_poses[cell] = self._retract_solution(cell, self.retract_point(cell))
        return self._retract_poses[cell].copy()

    def _retract_solution(self, cell: Cell, point: np.ndarray) -> np.ndarray:
        above = self.ik.solve(self.gripper_point(cell, self.geometry.hover_height))
        return self.ik.solve(point, seed=above)

    def clear_view_motion(self, q_now: np.ndarray) -> JointTrajectory | None:
        """From ``q_now`` to the pose that hides no cell from the camera (the robot's
        ``clear_posture``): where the arm goes when it may be hiding the puck. None: it is there."""
        if self.clear_posture is None:
            raise MotionError("this planner was given no clear posture (the robot's [postures].clear)")
        clear = self.clear_posture
        if np.abs(np.asarray(q_now, dtype=float) - clear).max() < 1e-3:
            return None
        return plan_through_waypoints([np.asarray(q_now, dtype=float), clear], self.limits,
                                      sample_dt=self.sample_dt).trajectory

    def plan(self, q_now: np.ndarray, start: Cell, target: Cell, grasp_xy=None) -> PickPlacePlan:
        """From the arm at ``q_now``: take the puck in ``start`` and put it in the centre of
        ``target``. ``grasp_xy`` (base frame, metres): where the puck was seen, if not at the
        centre of ``start``; the gripper comes down there."""
        g = self.geometry
        dx = dy = 0.0
        if grasp_xy is not None:
            grasp_xy = np.asarray(grasp_xy, dtype=float)
            if grasp_xy.shape != (2,) or not np.all(np.isfinite(grasp_xy)):
                raise ValueError(f"grasp_xy must be two finite numbers (metres), got {grasp_xy!r}")
            dx, dy = grasp_xy - self.workspace.cell_centre_xy(start)
        points = {
            "above_start": self.gripper_point(start, g.hover_height, dx, dy),
            "grasp": self.gripper_point(start, g.grasp_height, dx, dy),
            "above_target": self.gripper_point(target, g.hover_height),
            "place": self.gripper_point(target, g.place_height),
        }
        q = np.asarray(q_now, dtype=float)
        joint_waypoints = [q]
        for point in points.values():
            q = self.ik.solve(point, seed=q)
            joint_waypoints.append(q)
        joint_waypoints.append(self.retract_pose(target))  # the checked configuration, see there
        points["retract"] = self.retract_point(target)
        names = ("now", *points)
        grasp_index, place_index = names.index("grasp"), names.index("place")
        motion = plan_through_waypoints(joint_waypoints, self.limits, sample_dt=self.sample_dt)
        # Pause at the grasp and at the place while the fingers close / open.
        times = motion.waypoint_times
        motion = _with_dwells(motion, [times[grasp_index], times[place_index]], g.dwell_s)
        times = motion.waypoint_times
        return PickPlacePlan(
            start=start, target=target, motion=motion, waypoint_names=names,
            grasp_time=float(times[grasp_index]), release_time=float(times[place_index]) + g.dwell_s,
        )


def _with_dwells(motion: PlannedMotion, at_times, dwell: float) -> PlannedMotion:
    """Insert a pause of ``dwell`` seconds (the arm at rest) at each of ``at_times``."""
    traj = motion.trajectory
    times, positions = traj.times.copy(), traj.positions
    velocities, accelerations = traj.velocities, traj.accelerations
    waypoint_times = motion.waypoint_times.copy()
    for k, t_pause in enumerate(sorted(at_times)):
        t_pause = t_pause + k * dwell  # earlier dwells shifted it
        i = int(np.searchsorted(times, t_pause - 1e-9))
        hold_t = times[i] + dwell
        times = np.concatenate([times[: i + 1], [hold_t], times[i + 1 :] + dwell])
        positions = np.insert(positions, i + 1, positions[i], axis=0)
        velocities = np.insert(velocities, i + 1, 0.0, axis=0)
        accelerations = np.insert(accelerations, i + 1, 0.0, axis=0)
        waypoint_times = np.where(waypoint_times > t_pause + 1e-9, waypoint_times + dwell, waypoint_times)
    trajectory = JointTrajectory(traj.joint_names, times, positions, velocities, accelerations)
    return PlannedMotion(trajectory=trajectory, waypoint_times=waypoint_times)
