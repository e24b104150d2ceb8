"""wire/envelope.py: every random trajectory through the table or the robot's body is refused
(judged by pinocchio and the URDF, not by the envelope's capsules: bench/envelope_cases.py);
every motion the grid driver plans for the evaluation passes, and so do recover()'s moves back
to rest from anywhere on them; a refusal names the point, the link and the distance; the other
arm is where the robot says."""

import dataclasses
import re

import numpy as np
import pytest

from bench.envelope_cases import bad_trajectories, cosine_trajectory, evaluation_motions
from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.core.types import JointState, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire.envelope import Envelope, load_envelope
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused
from lfp_baxter.robots.collision_model import load_collision_model
from lfp_baxter.robots.baxter.model import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS
from lfp_baxter.robots.safety_envelope import load_envelope_config
from lfp_baxter.robots.description import load_robot

BAD_COUNT, BAD_SEED = 300, 0


@pytest.fixture(scope="module")
def envelope():
    return load_envelope(load_robot())


@pytest.fixture(scope="module")
def bad():
    return bad_trajectories(BAD_COUNT, BAD_SEED)


def _only(envelope: Envelope, kind: str) -> Envelope:
    """The same envelope with only the rules for ``kind`` left ("table": the gripper's and the
    links' over the table; "body": the links' against the body and each other)."""
    off = -9.0  # a margin no clearance falls short of
    if kind == "table":
        changes = {"body_margin": off, "self_margin": off}
    else:
        changes = {"gripper_table_margin": off, "link_table_margin": off}
    config = dataclasses.replace(envelope.config, box_lower=np.full(3, -9.0), box_upper=np.full(3, 9.0), **changes)
    return Envelope(config, envelope.model, RIGHT_ARM_JOINTS)


def test_every_random_trajectory_through_the_table_or_the_body_is_refused(envelope, bad):
    assert len(bad) == BAD_COUNT and {label.split()[0] for label, _ in bad} == {"table", "body"}
    passed = [label for label, trajectory in bad if envelope.first_violation(trajectory) is None]
    assert not passed, passed
    # ... and by the rules for what they do on their own, not only by the box the gripper leaves
    alone = {kind: _only(envelope, kind) for kind in ("table", "body")}
    missed = [label for label, trajectory in bad if alone[label.split()[0]].first_violation(trajectory) is None]
    assert not missed, missed


@pytest.mark.slow
def test_every_motion_the_evaluation_plans_passes(envelope):
    motions = evaluation_motions(retract_choices=1)
    assert len(motions) > 1000 and {m.kind for m in motions} == {"trajectory", "pick_place"}
    refused = []
    for motion in motions:
        try:
            if motion.kind == "pick_place":
                envelope.check_pick_place(motion.segments)
            else:
                envelope.check_trajectory(motion.segments[0])
        except CommandRefused as error:
            refused.append(f"{motion.label}: {error}")
    assert not refused, refused[:5]


def test_a_refusal_names_the_point_the_link_and_the_distance(envelope, ws, ik):
    untucked = np.array(load_robot().ik_posture)
    x, y = ws.cell_centre_xy(GRID.require(Cell(7, 4)))
    down = ik.solve(np.array([x, y, ws.table_top_z - 0.05]))  # a grasp planned 5 cm too low
    with pytest.raises(CommandRefused) as refused:
        envelope.check_trajectory(cosine_trajectory([untucked, down]))
    text = str(refused.value)
    match = re.match(r"(trajectory point|between trajectory points) (\d+).* \(t = ([\d.]+) s\): right_gripper ([\d.]+) m "
                     r"below the table's plane plus its 0.005 m margin", text)
    assert match, text
    assert float(match.group(3)) > 0 and "m short at worst" in text
    # a pick_place: refused naming the segment
    hold = cosine_trajectory([untucked, untucked + [0, 0, 0, 0, 0, 0, 0.01]])
    back = cosine_trajectory([hold.positions[-1], untucked])
    with pytest.raises(CommandRefused, match=r"^segment 3 \(retract\): .*right_gripper"):
        envelope.check_pick_place((hold, back, cosine_trajectory([untucked, down])))
    with pytest.raises(CommandRefused, match="safety envelope is for joints"):
        envelope.check_trajectory(dataclasses.replace(hold, joint_names=LEFT_ARM_JOINTS))


def test_the_other_arm_is_where_the_robot_reports_it(envelope, ws):
    untucked = np.array(load_robot().ik_posture)
    swing = cosine_trajectory([untucked, untucked + [0.6, 0, 0, 0, 0, 0, 0]])  # across, toward the left arm
    assert envelope.first_violation(swing) is None  # the left arm tucked, as assumed
    mirrored = untucked * [-1, 1, -1, 1, -1, 1, -1]  # the left arm reaching out the same way
    state = JointState(RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS, np.concatenate([untucked, mirrored]), np.zeros(14), 0.0)
    violation = envelope.first_violation(swing, state)
    assert violation is not None and violation.rule == 4 and "from the other arm (left_" in str(violation)
    right_only = JointState(RIGHT_ARM_JOINTS, untucked, np.zeros(7), 0.0)  # a robot that reports one arm
    np.testing.assert_array_equal(envelope.other_arm_position(right_only), [load_robot().held_joints[j] for j in LEFT_ARM_JOINTS])


def test_margins_come_from_the_lab_file(envelope, ws):
    untucked = np.array(load_robot().ik_posture)
    lower = cosine_trajectory([untucked, untucked + [0, 0.35, 0, 0, 0, 0, 0]])
    assert envelope.first_violation(lower) is None
    strict = dataclasses.replace(envelope.config, gripper_table_margin=0.15)
    violation = Envelope(strict, load_collision_model(load_robot().collision_model_file), RIGHT_ARM_JOINTS).first_violation(lower)
    assert violation is not None and violation.rule == 1 and "its 0.15 m margin" in str(violation)
    assert load_envelope_config().gripper_table_margin == envelope.config.gripper_table_margin


@pytest.mark.slow
def test_recovers_moves_to_rest_from_anywhere_on_the_evaluations_pick_places_pass(envelope):
    """BaxterRosHardware.recover() moves the arm from wherever a fault left it straight (in joint
    space, a cosine at ``recovery_speed`` of the velocity limits, 50 points) to the rest pose
    the driver names: the retract pose the pick_place started from."""
    from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosConfig

    speed = BaxterRosConfig().recovery_speed
    velocity = np.array([limit[2] for limit in load_robot().shipped_limits().values()])
    rng = np.random.default_rng(0)
    motions = [m for m in evaluation_motions(retract_choices=1) if m.kind == "pick_place" and "retract" in m.label]
    refused = []
    for motion in motions[::4]:
        rest = motion.segments[0].positions[0]
        on_the_way = np.vstack([s.positions for s in motion.segments])
        for here in on_the_way[rng.integers(len(on_the_way), size=3)]:
            duration = max(0.5, float(np.max(np.abs(rest - here) / (speed * velocity))))
            times = np.linspace(0.0, duration, 50)
            s = 0.5 - 0.5 * np.cos(np.pi * times / duration)
            ds = 0.5 * np.pi / duration * np.sin(np.pi * times / duration)
            move = JointTrajectory(RIGHT_ARM_JOINTS, times, here + np.outer(s, rest - here), np.outer(ds, rest - here),
                                   np.zeros((50, 7)))
            if (violation := envelope.first_violation(move)) is not None:
                refused.append(f"{motion.label}: {violation}")
    assert not refused, refused[:5]


def test_a_robot_without_a_collision_model_gets_no_envelope_and_is_told_why():
    from lfp_baxter.drivers.zenoh_remote.wire.envelope import NoCollisionModel

    bare = dataclasses.replace(load_robot(), collision_model_file=None)
    with pytest.raises(NoCollisionModel, match="has no collision model .*lfp bridge --no-envelope"):
        load_envelope(bare)
