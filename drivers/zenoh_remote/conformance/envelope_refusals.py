"""Trajectories a bridge must refuse before anything moves because they leave the safety envelope
(docs/zenoh_protocol.md §8.9): the gripper through the table's plane, the gripper out of its box,
an arm link into the robot's body. Each is inside the joint limits and slow (every joint at most
half its velocity limit), and starts where the arm is.

As in ``refusals``: each holds the arm still for ``dwell_s`` first (the kit sends ``stop`` at
once if one is accepted), and the arm is watched past the dwell, ``refusal_watch_s`` into the
motion a wrongly executed trajectory would make. The kit finds each move with the shipped
envelope (robots/safety_envelope.toml and the robot's collision model, robot.toml's
``collision_model``: the bridge's default): from the measured position, a straight joint-space
move whose first sample outside the envelope breaks the rule wanted, after the dwell, and breaks
it by far (DEPTH_M on the reference table, times the robot's table's Workspace.scale: 36 mm on
the SO-101's), so that a lab's own margins and box refuse it too.
"""

from __future__ import annotations

import math

import numpy as np

from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.refusals import expect_refusal
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.wire.envelope import Envelope, load_envelope
from lfp_baxter.robots.collision_model import forward_kinematics, transform_points

__all__ = ["refuse_body_collision", "refuse_gripper_outside_box", "refuse_gripper_below_table"]

DEPTH_M = 0.08  # the move's worst point breaks its rule by at least this much (reference table)
SEARCH_SEED = 0
SEARCH_TRIES = 600  # small moves tried (and, far ones, as many more at most)
FAR_CANDIDATES = 20000  # targets anywhere in the limits, judged at once
SCALES_RAD = (0.4, 0.7, 1.0, 1.4, 2.0)  # how far the candidate moves go, nearest first
BELOW_TABLE, OUTSIDE_BOX, INTO_BODY = 1, 2, 4  # the envelope's rules (wire/envelope.py)
WHAT = {BELOW_TABLE: "below the table's plane", OUTSIDE_BOX: "outside the gripper's box",
        INTO_BODY: "into the robot's body"}
REASON = {BELOW_TABLE: "below the table's plane", OUTSIDE_BOX: "outside the gripper's box",
          INTO_BODY: "the robot's body"}  # what the bridge's refusal must name


def _envelope(kit: Kit) -> Envelope:
    """The lab's envelope as the bridge builds it, for the robot the kit drives (the bridge's)."""
    return load_envelope(kit.robot)


def _how_far(envelope: Envelope, rule: int, q: np.ndarray) -> np.ndarray:
    """How far each of the configurations ``q`` (N x J) breaks ``rule`` (N, metres; > 0 breaks it)."""
    arm, c = envelope.arm, envelope.config
    frames = forward_kinematics(arm, q)
    joint, xyz = arm.points[envelope.gripper]
    gripper = transform_points(frames[:, [joint]], xyz[None])[:, 0]
    if rule == BELOW_TABLE:
        return c.table_top_z - gripper[:, 2]
    if rule == OUTSIDE_BOX:
        return np.maximum(c.box_lower - gripper, gripper - c.box_upper).max(axis=1)
    body = envelope.model.body  # how deep a point of the arm's capsules goes into the body's
    worst = np.full(len(q), -math.inf)
    for capsule in arm.capsules:
        ends = [transform_points(frames[:, [capsule.joint]], p[None])[:, 0] for p in (capsule.a, capsule.b)]
        for piece in body:
            for point in ends:
                t = np.clip((point - piece.a) @ (piece.b - piece.a) / max(float(np.sum((piece.b - piece.a) ** 2)), 1e-12), 0, 1)
                gap = np.linalg.norm(point - (piece.a + t[:, None] * (piece.b - piece.a)), axis=1)
                worst = np.maximum(worst, piece.radius + capsule.radius - gap)
    return worst


def breaking_move(kit: Kit, rule: int, q: np.ndarray, envelope: Envelope | None = None):
    """A slow trajectory from ``q`` (held for dwell_s first) within the joint limits whose first
    sample outside the envelope breaks ``rule``, after the dwell, by at least DEPTH_M at worst;
    Failed if none is found."""
    envelope = envelope or _envelope(kit)
    s, lim = kit.settings, kit.limits
    depth = DEPTH_M * kit.robot.workspace().scale
    hold = envelope.first_violation(kit.hold(q, s.dwell_s))
    if hold is not None:
        raise Failed(f"the arm is outside the safety envelope where the kit found it ({hold}): "
                     "move it inside before running bridge-check")
    rng = np.random.default_rng(SEARCH_SEED)
    inside_lower, inside_upper = lim.lower + 0.05, lim.upper - 0.05
    scales = [SCALES_RAD[min(k * len(SCALES_RAD) // SEARCH_TRIES, len(SCALES_RAD) - 1)] for k in range(SEARCH_TRIES)]
    near = np.clip(q + rng.normal(0.0, 1.0, (SEARCH_TRIES, len(q))) * np.array(scales)[:, None], inside_lower, inside_upper)
    # then, for a robot whose arm rarely gets there by a small move (a Panda on its stand, its hand
    # raised), targets anywhere in the limits, the nearest first
    anywhere = rng.uniform(inside_lower, inside_upper, (FAR_CANDIDATES, len(q)))
    anywhere = anywhere[np.argsort(np.abs(anywhere - q).max(axis=1))]
    tried = 0
    for candidates in (near, anywhere):
        for target in candidates[_how_far(envelope, rule, candidates) >= depth]:
            if tried == 2 * SEARCH_TRIES:
                break
            tried += 1
            move_s = max(1.0, float(np.max(math.pi * np.abs(target - q) / lim.velocity)))  # half the velocity limit
            trajectory = kit.trajectory(q, target, move_s, s.dwell_s)
            violation = envelope.first_violation(trajectory)
            if violation is not None and violation.rule == rule and violation.t > s.dwell_s:
                return trajectory, violation
    raise Failed(f"found no slow move from the arm's position {np.round(q, 3).tolist()} that goes {WHAT[rule]} "
                 f"by {depth:g} m ({tried} tried of {SEARCH_TRIES + FAR_CANDIDATES} targets)")


def _expect_envelope_refusal(kit: Kit, rule: int) -> Outcome:
    robot = kit.robot
    if robot.collision_model_file is None:  # no envelope can be built for it: its bridge serves without one
        return Outcome(None, f"skipped: {robot.name} has no collision model ({robot.robot_file.name} names none), so "
                             "its bridge serves without a safety envelope (lfp bridge --no-envelope) and there is "
                             "no envelope to refuse by", skipped=True)
    trajectory, violation = breaking_move(kit, rule, kit.arm_position())
    request_id = protocol.new_request_id()
    return expect_refusal(kit, protocol.encode_trajectory(request_id, trajectory), request_id,
                          f"a slow trajectory going {WHAT[rule]} (the shipped envelope: {violation})",
                          must_name=REASON[rule], moves_after_s=kit.settings.dwell_s)


def refuse_gripper_below_table(kit: Kit) -> Outcome:
    return _expect_envelope_refusal(kit, BELOW_TABLE)


def refuse_gripper_outside_box(kit: Kit) -> Outcome:
    return _expect_envelope_refusal(kit, OUTSIDE_BOX)


def refuse_body_collision(kit: Kit) -> Outcome:
    return _expect_envelope_refusal(kit, INTO_BODY)
