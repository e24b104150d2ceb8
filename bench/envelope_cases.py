"""The trajectories the safety envelope is judged on (tests/drivers/zenoh_remote/wire/test_envelope.py,
bench/bench_envelope.py): the evaluation's own, which must all pass, and random bad ones, which
must all be refused.

* ``evaluation_motions()``: what the grid driver plans for the paper's tasks (movetopos and
  pushpull both act with the four grid actions over the whole grid): for every cell and every
  action that moves the puck, the pick_place from the cell's retract pose (each retract point
  the driver may choose, not only the first) and from the camera-clearing pose, and the motion
  clearing the camera's view from every retract pose. Needs the sim extra (MuJoCo, mink).
* ``bad_trajectories()``: random trajectories within the joint limits that pass through the
  table (the gripper frame at least 2 cm under the table's top, over the table) or into the
  robot's body (a point of the arm's centre line inside the torso's core or the head's), judged
  by pinocchio's kinematics and the URDF's own numbers, not by the envelope's capsules. Each
  starts at a pose the evaluation uses, goes there slowly (a cosine move within the velocity
  limits), and, every other one, comes back out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.grid import ACTIONS, GRID
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.baxter import model as baxter
from lfp_baxter.robots.workspace import load_workspace

TABLE_DEPTH_M = 0.02  # "through the table": the gripper frame this far below its top
# Regions certainly inside the robot (base frame): the torso's core, well inside its collision
# mesh (which spans x -0.22..0.12, y -0.23..0.23 over these heights), and the head's, inside the
# URDF's collision spheres (radius 0.22 m).
TORSO_CORE = (np.array([-0.11, -0.12, 0.25]), np.array([0.05, 0.12, 0.55]))
HEAD_CORE = (np.array([0.04, 0.0, 0.75]), 0.15)
CENTRE_LINE_FRAMES = ("right_lower_elbow", "right_lower_forearm", "right_wrist", "right_hand_link", "right_gripper")


@dataclass(frozen=True)
class Motion:
    """One command the evaluation sends: a trajectory, or a pick_place's three segments."""

    label: str
    kind: str  # "trajectory" or "pick_place"
    segments: tuple[JointTrajectory, ...]


class _NthVisible:
    """A ``puck_visible`` for the planner that accepts, per cell, the n-th retract point it can
    reach: the plans of a driver whose camera ruled out the first n - 1."""

    def __init__(self, n: int) -> None:
        self.n, self.asked = n, {}

    def __call__(self, cell, q) -> bool:
        self.asked[cell] = self.asked.get(cell, 0) + 1
        return self.asked[cell] == self.n


def evaluation_motions(retract_choices: int = 3, progress=None, robot=None) -> list[Motion]:
    """The grid driver's motions for every cell and action (see the module's docstring), with
    each cell's first ``retract_choices`` reachable retract points, for ``robot`` (default:
    Baxter) on its own table."""
    from lfp_baxter.core.errors import MotionError
    from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK
    from lfp_baxter.drivers.grid_arm.motion.limits import arm_joint_limits
    from lfp_baxter.drivers.grid_arm.motion.pick_place import PickPlacePlanner

    robot = robot or baxter.baxter()
    workspace = robot.workspace()
    model = robot_model.load_arm_model(robot)
    limits = arm_joint_limits(robot, model)
    clear = np.asarray(robot.clear_posture, dtype=float)
    motions = []
    for choice in range(1, retract_choices + 1):
        planner = PickPlacePlanner(ArmIK.for_robot(robot, model), limits, workspace,
                                   puck_visible=_NthVisible(choice), clear_posture=robot.clear_posture)
        for cell in GRID.cells():
            try:
                rest = planner.retract_pose(cell)
            except MotionError:  # fewer reachable retract points than this choice
                continue
            view = planner.clear_view_motion(rest)
            if view is not None:
                motions.append(Motion(f"clear view from {cell} (retract {choice})", "trajectory", (view,)))
            for action in ACTIONS:
                target, moved = GRID.step(cell, action)
                if not moved:
                    continue
                try:
                    planner.retract_pose(target)
                except MotionError:
                    continue
                for start, name in ((rest, f"retract {choice}"), (clear, "the clear pose")):
                    plan = planner.plan(start, cell, target)
                    motions.append(Motion(f"{action.value} from {cell} after {name}", "pick_place", plan.segments()))
        if progress is not None:
            progress(f"evaluation motions: retract choice {choice}/{retract_choices}: {len(motions)} so far")
    return motions


def cosine_trajectory(waypoints, speed_fraction: float = 0.5, dt: float = 0.01, robot=None) -> JointTrajectory:
    """Rest-to-rest cosine moves through ``waypoints``, each joint at most ``speed_fraction``
    of its velocity limit, for ``robot``'s arm (default: Baxter's right)."""
    robot = robot or baxter.baxter()
    limits = robot.shipped_limits()
    velocity = np.array([limits[j][2] for j in robot.arm_joints]) * speed_fraction
    n = len(robot.arm_joints)
    times, positions, velocities = [np.zeros(1)], [np.asarray(waypoints[0], float)[None]], [np.zeros((1, n))]
    t0 = 0.0
    for q0, q1 in zip(waypoints[:-1], waypoints[1:]):
        d = np.asarray(q1, float) - np.asarray(q0, float)
        move = max(0.2, float(np.max(np.pi / 2 * np.abs(d) / velocity)))
        u = np.linspace(0.0, 1.0, max(2, int(np.ceil(move / dt))) + 1)[1:]
        times.append(t0 + move * u)
        positions.append(q0 + np.outer((1 - np.cos(np.pi * u)) / 2, d))
        velocities.append(np.outer(np.sin(np.pi * u) * np.pi / (2 * move), d))
        t0 += move
    positions, velocities = np.vstack(positions), np.vstack(velocities)
    velocities[-1] = 0.0
    return JointTrajectory(robot.arm_joints, np.concatenate(times), positions, velocities,
                           np.zeros_like(positions))


def _ground_truth():
    """(frame positions of a configuration by pinocchio, the frames' names): the judge."""
    import pinocchio

    model = robot_model.load_pinocchio_model(baxter.baxter())
    data = model.createData()
    index = [model.joints[model.getJointId(j)].idx_q for j in baxter.RIGHT_ARM_JOINTS]
    frames = [model.getFrameId(f) for f in CENTRE_LINE_FRAMES]
    neutral = pinocchio.neutral(model)

    def positions(q_arm: np.ndarray) -> np.ndarray:
        q = neutral.copy()
        q[index] = q_arm
        pinocchio.framesForwardKinematics(model, data, q)
        return np.array([data.oMf[f].translation for f in frames])

    return positions


def bad_configurations(count: int = 300, seed: int = 0) -> list[tuple[str, np.ndarray]]:
    """``count`` random configurations within the joint limits through the table or in the body
    (half each), labelled "table #k" / "body #k"."""
    workspace = load_workspace()
    limits = baxter.baxter().shipped_limits()
    lower = np.array([limits[j][0] for j in baxter.RIGHT_ARM_JOINTS])
    upper = np.array([limits[j][1] for j in baxter.RIGHT_ARM_JOINTS])
    half = workspace.table_size_xy / 2
    table_lo, table_hi = workspace.table_centre_xy - half, workspace.table_centre_xy + half
    frames_at = _ground_truth()
    rng = np.random.default_rng(seed)

    def through_table(points: np.ndarray) -> bool:
        g = points[-1]
        return bool(g[2] < workspace.table_top_z - TABLE_DEPTH_M and np.all(g[:2] > table_lo) and np.all(g[:2] < table_hi))

    def into_body(points: np.ndarray) -> bool:
        in_torso = np.all((points > TORSO_CORE[0]) & (points < TORSO_CORE[1]), axis=1)
        in_head = np.linalg.norm(points - HEAD_CORE[0], axis=1) < HEAD_CORE[1]
        return bool(np.any(in_torso | in_head))

    found: list[tuple[str, np.ndarray]] = []
    wanted = {"table": count - count // 2, "body": count // 2}
    have = {"table": 0, "body": 0}
    while sum(have.values()) < count:
        q = rng.uniform(lower, upper)
        points = frames_at(q)
        kind = "table" if through_table(points) else "body" if into_body(points) else None
        if kind is None or have[kind] >= wanted[kind]:
            continue
        found.append((f"{kind} #{have[kind]}", q))
        have[kind] += 1
    return found


def bad_trajectories(count: int = 300, seed: int = 0) -> list[tuple[str, JointTrajectory]]:
    """A trajectory to each of ``bad_configurations(count, seed)`` from a pose the evaluation
    uses (untucked or clear, at random), every other one coming back out."""
    robot = baxter.baxter()
    starts = [np.asarray(posture, float) for posture in (robot.ik_posture, robot.clear_posture)]
    rng = np.random.default_rng(seed + 1)
    found = []
    for k, (label, q) in enumerate(bad_configurations(count, seed)):
        start = starts[rng.integers(len(starts))]
        found.append((label, cosine_trajectory([start, q] + ([start] if k % 4 >= 2 else []))))
    return found
