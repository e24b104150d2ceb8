"""robots/baxter/collision_model.py: the shipped data is what the URDF gives now, its numpy forward
kinematics agree with pinocchio's, and each joint's reach bounds how far a turn moves the arm."""

import numpy as np
import pinocchio
import pytest

from lfp_baxter.robots import robot_model
from lfp_baxter.robots.baxter import collision_model_build, model as baxter
from lfp_baxter.robots.baxter.collision_model import (COLLISION_MODEL_FILE, forward_kinematics, load_collision_model,
                                                      parse_collision_model, transform_points)


@pytest.fixture(scope="module")
def shipped():
    return load_collision_model()


def test_the_shipped_file_is_what_the_generator_makes_now():
    assert COLLISION_MODEL_FILE.read_text() == collision_model_build.generate(), \
        "robots/baxter/collision_model.toml is stale: run python -m lfp_baxter.robots.baxter.collision_model_build"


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


def test_forward_kinematics_match_pinocchio_at_random_configurations(shipped):
    pin = robot_model.load_pinocchio_model(baxter.baxter())
    data = pin.createData()
    rng = np.random.default_rng(0)
    worst_position, worst_rotation = 0.0, 0.0
    for side, arm in shipped.arms.items():
        index = [pin.joints[pin.getJointId(j)].idx_q for j in arm.joints]
        q = rng.uniform(pin.lowerPositionLimit[index], pin.upperPositionLimit[index], (200, len(index)))
        frames = forward_kinematics(arm, q)  # all 200 at once
        gripper = pin.getFrameId(f"{side}_gripper")
        joint, xyz = arm.points[f"{side}_gripper"]
        for n in range(len(q)):
            full = pinocchio.neutral(pin)
            full[index] = q[n]
            pinocchio.framesForwardKinematics(pin, data, full)
            for j, joint_name in enumerate(arm.joints):
                placement = data.oMi[pin.getJointId(joint_name)]
                worst_position = max(worst_position, np.abs(frames[n, j, :3, 3] - placement.translation).max())
                worst_rotation = max(worst_rotation, np.abs(frames[n, j, :3, :3] - placement.rotation).max())
            point = transform_points(frames[n:n + 1, [joint]], xyz[None])[0, 0]
            worst_position = max(worst_position, np.abs(point - data.oMf[gripper].translation).max())
    assert worst_position < 1e-6 and worst_rotation < 1e-6, (worst_position, worst_rotation)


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
