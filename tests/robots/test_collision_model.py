"""robots/collision_model.py: each robot's shipped model reads, its numpy forward kinematics agree
with pinocchio's (placed where robot.toml's [base] stands the robot), and each joint's reach
bounds how far a turn moves the arm. That each file is what the generator makes now:
test_collision_model_build.py."""

import numpy as np
import pinocchio
import pytest

from lfp_baxter.robots import robot_model
from lfp_baxter.robots.baxter import model as baxter
from lfp_baxter.robots.collision_model import forward_kinematics, load_collision_model, parse_collision_model, transform_points
from lfp_baxter.robots.description import load_robot

ROBOTS = ("baxter", "panda", "so101")
COLLISION_MODEL_FILE = load_robot("baxter").collision_model_file


@pytest.fixture(scope="module")
def shipped():
    return load_collision_model(COLLISION_MODEL_FILE)


def test_both_arms_chains_and_the_body(shipped):
    assert shipped.arms["right"].joints == baxter.RIGHT_ARM_JOINTS
    assert shipped.arms["left"].joints == baxter.LEFT_ARM_JOINTS
    assert shipped.arm_of(baxter.RIGHT_ARM_JOINTS) is shipped.arms["right"]
    with pytest.raises(ValueError, match="no arm with joints"):
        shipped.arm_of(baxter.RIGHT_ARM_JOINTS[::-1])
    names = {c.name for c in shipped.body}
    assert {"head", "torso_top", "pedestal_column"} <= names
    right = {c.name for c in shipped.arms["right"].capsules}
    assert {"right_upper_shoulder", "right_wrist", "right_fingers"} <= right
    assert "right_gripper" in shipped.arms["right"].points
    # neighbours are ignored, links far apart along the arm are not
    assert frozenset(("right_wrist", "right_hand_link")) in shipped.ignored_pairs
    assert frozenset(("right_wrist", "right_upper_elbow")) not in shipped.ignored_pairs
    assert frozenset(("right_wrist", "torso_top")) not in shipped.ignored_pairs


@pytest.mark.parametrize("name", ROBOTS)
def test_forward_kinematics_match_pinocchio_at_random_configurations(name):
    robot = load_robot(name)
    model = load_collision_model(robot.collision_model_file).placed(robot.base.rotation, robot.base.position_m)
    pin = robot_model.load_pinocchio_model(robot)  # placed at [base] too
    data = pin.createData()
    rng = np.random.default_rng(0)
    worst_position, worst_rotation = 0.0, 0.0
    for side, arm in model.arms.items():
        index = [pin.joints[pin.getJointId(j)].idx_q for j in arm.joints]
        q = rng.uniform(pin.lowerPositionLimit[index], pin.upperPositionLimit[index], (100, len(index)))
        frames = forward_kinematics(arm, q)  # all at once
        tip = next(p for p in arm.points if p.endswith("gripper"))
        joint, xyz = arm.points[tip]
        frame = pin.getFrameId(tip if tip != "gripper" else robot.ik_frame)
        offset = np.zeros(3) if tip != "gripper" else np.asarray(robot.tcp_offset_m)
        for n in range(len(q)):
            full = pinocchio.neutral(pin)
            full[index] = q[n]
            pinocchio.framesForwardKinematics(pin, data, full)
            for j, joint_name in enumerate(arm.joints):
                placement = data.oMi[pin.getJointId(joint_name)]
                worst_position = max(worst_position, np.abs(frames[n, j, :3, 3] - placement.translation).max())
                worst_rotation = max(worst_rotation, np.abs(frames[n, j, :3, :3] - placement.rotation).max())
            point = transform_points(frames[n:n + 1, [joint]], xyz[None])[0, 0]
            expected = data.oMf[frame].rotation @ offset + data.oMf[frame].translation
            worst_position = max(worst_position, np.abs(point - expected).max())
    assert worst_position < 1e-6 and worst_rotation < 1e-6, (worst_position, worst_rotation)


@pytest.mark.parametrize("name", ("panda", "so101"))
def test_a_single_arm_robot_has_one_arm_its_fingers_and_its_base(name):
    robot = load_robot(name)
    model = load_collision_model(robot.collision_model_file)
    arm = model.arm_of(robot.arm_joints)
    assert list(model.arms) == ["arm"] and "gripper" in arm.points
    fingers = [c for c in arm.capsules if c.name.startswith("fingers")]
    assert fingers and not any(c.table for c in fingers)  # they grasp on the table
    assert all(c.radius > 0 for c in arm.capsules) and len(model.body) >= 1
    # the first link turns on the base: ignored against it; the hand is not
    assert any(frozenset((c.name, model.body[0].name)) in model.ignored_pairs for c in arm.capsules if c.joint == 0)
    assert not any(frozenset((f.name, model.body[0].name)) in model.ignored_pairs for f in fingers)


def test_placed_moves_the_root_and_the_body_not_the_chain():
    robot = load_robot("panda")
    model = load_collision_model(robot.collision_model_file)
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    placed = model.placed(turn, [1.0, 2.0, 3.0])
    assert model.placed(np.eye(3), [0, 0, 0]) is model
    q = np.array(robot.ik_posture)
    here = forward_kinematics(model.arms["arm"], q)[0, -1, :3, 3]
    there = forward_kinematics(placed.arms["arm"], q)[0, -1, :3, 3]
    np.testing.assert_allclose(there, turn @ here + [1.0, 2.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(placed.body[0].a, turn @ model.body[0].a + [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(placed.arms["arm"].reach(), model.arms["arm"].reach())


def test_a_joints_reach_bounds_how_far_a_turn_moves_any_capsule(shipped):
    arm = shipped.arms["right"]
    reach = arm.reach()
    assert np.all(np.diff(reach) < 0)  # nearer the hand, less arm to swing
    rng = np.random.default_rng(1)
    limits = baxter.baxter().shipped_limits(arm.joints)
    lower, upper = (np.array([limits[j][i] for j in arm.joints]) for i in (0, 1))
    q = rng.uniform(lower, upper, (500, 7))
    dq = rng.normal(0.0, 0.02, (500, 7))
    points = []
    for configuration in (q, q + dq):
        frames = forward_kinematics(arm, configuration)
        points.append(np.concatenate([transform_points(frames[:, [c.joint, c.joint]], np.stack([c.a, c.b]))
                                      for c in arm.capsules], axis=1))
    moved = np.linalg.norm(points[1] - points[0], axis=2).max(axis=1)
    bound = np.abs(dq) @ reach
    assert np.all(moved <= bound + 1e-9), float((moved - bound).max())
    assert moved.max() > 0.3 * bound.max()  # and it is not vacuous


def test_a_broken_file_is_refused_naming_the_problem(shipped):
    text = COLLISION_MODEL_FILE.read_text()
    with pytest.raises(ValueError, match="not valid TOML"):
        parse_collision_model(text + "\n[[[", "broken")
    with pytest.raises(ValueError, match="rides on 'right_x9'"):
        parse_collision_model(text.replace('frame = "right_w2"', 'frame = "right_x9"', 1), "broken")
    with pytest.raises(ValueError, match="radius"):
        parse_collision_model(text.replace("radius = 0.06\n", "radius = -1.0\n", 1), "broken")
    with pytest.raises(ValueError, match="do not exist"):
        parse_collision_model(text.replace('["head", "right_lower_shoulder"]', '["hat", "right_lower_shoulder"]'), "b")
