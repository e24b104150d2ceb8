"""wire/envelope.py for the catalogue's other robots (the Panda on Baxter's table, the SO-101 on
its own scaled table): the model placed where robot.toml's [base] stands the robot, the table
and box the robot's own, the postures the grid driver rests in inside, a move of the TCP into
the table and one into the robot's own base refused. Every planned motion of the grid driver:
bench/bench_envelope.py --robot NAME (docs/benchmarks.md)."""

import dataclasses

import numpy as np
import pytest

from bench.envelope_cases import cosine_trajectory
from lfp_baxter.drivers.zenoh_remote.wire.envelope import Envelope, load_envelope
from lfp_baxter.robots.collision_model import forward_kinematics, transform_points
from lfp_baxter.robots.description import load_robot

ROBOTS = ("panda", "so101")


@pytest.fixture(scope="module", params=ROBOTS)
def robot_envelope(request):
    robot = load_robot(request.param)
    return robot, load_envelope(robot)


def _only(envelope: Envelope, kind: str) -> Envelope:
    """The same envelope with only the rules for ``kind`` left ("table": the TCP's and the links'
    over the table; "body": the links' against the base and each other), so that a move is seen
    refused for what it does, not for what an earlier rule catches on the way."""
    off = -9.0  # a margin no clearance falls short of
    changes = {"body_margin": off, "self_margin": off} if kind == "table" else \
        {"gripper_table_margin": off, "link_table_margin": off}
    config = dataclasses.replace(envelope.config, box_lower=np.full(3, -9.0), box_upper=np.full(3, 9.0), **changes)
    return Envelope(config, envelope.model, envelope.arm.joints)


def _tcp(envelope, q) -> np.ndarray:
    joint, xyz = envelope.arm.points[envelope.gripper]
    return transform_points(forward_kinematics(envelope.arm, np.atleast_2d(q))[:, [joint]], xyz[None])[:, 0]


def test_the_model_stands_where_the_robot_does_on_its_own_table(robot_envelope):
    robot, envelope = robot_envelope
    workspace = robot.workspace()
    assert envelope.config.table_top_z == workspace.table_top_z
    # the collision model's tip is the IK's TCP, in the workspace frame (pinocchio's model stands
    # at [base] already)
    import pinocchio
    from lfp_baxter.robots import robot_model

    pin = robot_model.load_pinocchio_model(robot)
    data = pin.createData()
    q = pinocchio.neutral(pin)
    q[[pin.joints[pin.getJointId(j)].idx_q for j in robot.arm_joints]] = robot.ik_posture
    pinocchio.framesForwardKinematics(pin, data, q)
    frame = data.oMf[pin.getFrameId(robot.ik_frame)]
    tcp = frame.rotation @ np.array(robot.tcp_offset_m) + frame.translation
    np.testing.assert_allclose(_tcp(envelope, robot.ik_posture)[0], tcp, atol=1e-6)
    # the box: the table's footprint grown by 10 cm times the table's scale
    grown = envelope.config.table_lower_xy - envelope.config.box_lower[:2]
    np.testing.assert_allclose(grown, 0.10 * workspace.scale)


def test_the_postures_the_grid_driver_rests_in_are_inside(robot_envelope):
    robot, envelope = robot_envelope
    move = cosine_trajectory([robot.ik_posture, robot.clear_posture, robot.ik_posture], robot=robot)
    assert envelope.first_violation(move) is None


def test_a_move_of_the_tcp_into_the_table_is_refused(robot_envelope):
    robot, envelope = robot_envelope
    start = np.asarray(robot.ik_posture)
    # down the joint that lowers the hand at the grid's centre, until the TCP is 3 cm (scaled) under the top
    lift = robot.arm_joints.index({"panda": "panda_joint2", "so101": "shoulder_lift"}[robot.name])
    step = np.zeros(len(start))
    step[lift] = 0.01 if robot.name == "panda" else -0.01
    target = start.copy()
    while _tcp(envelope, target)[0, 2] > envelope.config.table_top_z - 0.03 * robot.workspace().scale:
        target = target + step
    move = cosine_trajectory([start, target], robot=robot)
    assert envelope.first_violation(move) is not None
    violation = _only(envelope, "table").first_violation(move)
    assert violation is not None and violation.rule in (1, 3), violation
    assert "table" in str(violation)


def test_a_move_into_the_robots_own_base_is_refused(robot_envelope):
    robot, envelope = robot_envelope
    rng = np.random.default_rng(0)
    limits = robot.shipped_limits()
    lower, upper = (np.array([limits[j][i] for j in robot.arm_joints]) for i in (0, 1))
    body = envelope.model.body[0]
    # a configuration whose TCP is inside the base's capsule, found by sampling the limits
    q = rng.uniform(lower, upper, (200000, len(lower)))
    tcp = _tcp(envelope, q)
    axis = body.b - body.a
    s = np.clip((tcp - body.a) @ axis / (axis @ axis), 0, 1)
    inside = np.linalg.norm(tcp - (body.a + s[:, None] * axis), axis=1) < 0.6 * body.radius
    assert inside.any()
    move = cosine_trajectory([robot.ik_posture, q[np.argmax(inside)]], robot=robot)
    assert envelope.first_violation(move) is not None
    violation = _only(envelope, "body").first_violation(move)
    assert violation is not None and violation.rule in (4, 5), violation
