"""The bridge's safety envelope (docs/zenoh_protocol.md §8.9): does a trajectory inside its joint
limits keep the arm clear of the table, of the robot's body and of itself?

Every configuration of the trajectory's path (``envelope_sampling``: finely enough that between
two checked samples no point of the arm moves more than the configured step) is posed by the
robot's own kinematics (its collision model, robot.toml's ``collision_model``:
``robots/<name>/collision_model.toml``; numpy forward kinematics; placed in the workspace frame by
robot.toml's ``[base]``) and held, in this order, to:

1. the gripper frame above the table's plane by its margin;
2. the gripper frame inside the box;
3. every capsule of the arm but the fingers above the table's top, where over it, by its margin;
4. every capsule of the arm clear of the body's (Baxter's torso, head, pedestal; a single arm's
   fixed base) and of the other arm's (where the robot reports it, else at the configured
   posture), by the body margin;
5. every capsule of the arm clear of its own (all but its neighbours), by the self margin;

each clearance with the sampling's allowance added. The first sample that breaks one is
refused with CommandRefused naming the trajectory point (index and t), the link (or the pair),
the distance, and how far short the trajectory falls at its worst. Runs on the bridge, before anything moves; the configuration is the lab's
(``robots/safety_envelope.toml``), never the client's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfp_baxter.core.types import JointState, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire.envelope_sampling import checked_samples, spline_allowance
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused
from lfp_baxter.drivers.zenoh_remote.wire.messages import SEGMENTS
from lfp_baxter.robots.collision_model import (CollisionModel, forward_kinematics, load_collision_model,
                                               transform_points)
from lfp_baxter.robots.description import RobotDescription
from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE, EnvelopeConfig, load_envelope_config
from lfp_baxter.robots.segment_distance import segment_distances, segment_height_over_rectangle

__all__ = ["COARSE", "RULES", "Envelope", "NoCollisionModel", "Violation", "load_envelope"]

RULES = (1, 2, 3, 4, 5)  # in the order the module's docstring lists them
COARSE = 4  # the first pass's step, in fine steps (at least 2: see Envelope.first_violation)
CHUNK = 256  # fine samples checked at a time, in time order


@dataclass(frozen=True)
class Violation:
    """The first checked sample that breaks a rule: which rule (1-5, as listed above), where on
    the trajectory, and what (the sentence a refusal gives)."""

    rule: int
    sample: int
    after: int
    t: float
    exact: bool
    what: str

    def where(self) -> str:
        if self.exact:
            return f"trajectory point {self.after} (t = {self.t:.3f} s)"
        return f"between trajectory points {self.after} and {self.after + 1} (t = {self.t:.3f} s)"

    def __str__(self) -> str:
        return f"{self.where()}: {self.what}"


@dataclass(frozen=True)
class _Evaluation:
    """Every rule's clearances at S configurations (metres)."""

    gripper: np.ndarray  # S x 3
    height: np.ndarray  # S: the gripper frame above the table's top
    outside: np.ndarray  # S x 3: how far past the box (allowance added), per axis
    link_clear: np.ndarray  # S x C: each capsule above the table's top, where over it
    body_clear: np.ndarray  # S x P: each (capsule, body or other arm's capsule) pair
    self_clear: np.ndarray  # S x P: each pair of the arm's own
    short: dict[int, np.ndarray]  # rule -> S: how much clearance it lacks (> 0: broken)

    @property
    def broken(self) -> np.ndarray:
        """rules x S: which samples break which rule."""
        return np.stack([self.short[rule] > 0 for rule in RULES])


class Envelope:
    """The envelope of ``config`` for the arm of ``model`` whose joints are ``arm_joints``."""

    def __init__(self, config: EnvelopeConfig, model: CollisionModel, arm_joints) -> None:
        self.config, self.model = config, model
        self.arm = model.arm_of(arm_joints)
        others = [a for a in model.arms.values() if a is not self.arm]
        self.other_arm = others[0] if others else None
        self.other_arm_posture = None
        if self.other_arm is not None:
            missing = [j for j in self.other_arm.joints if j not in config.other_arm_posture]
            if missing:
                raise ValueError(f"{config.source}: the other arm's posture ({config.other_arm_posture_name}) "
                                 f"gives no value for {missing}")
            self.other_arm_posture = np.array([config.other_arm_posture[j] for j in self.other_arm.joints])
        self.reach = self.arm.reach()
        self.gripper = next(name for name in self.arm.points if name.endswith("gripper"))
        capsules = self.arm.capsules
        self._frames = np.array([c.joint for c in capsules])
        self._a = np.stack([c.a for c in capsules])
        self._b = np.stack([c.b for c in capsules])
        self._radius = np.array([c.radius for c in capsules])
        self._over_table = np.array([c.table for c in capsules])
        names = [c.name for c in capsules]
        ignored = model.ignored_pairs
        self._self_pairs = np.array([(i, j) for i in range(len(names)) for j in range(i + 1, len(names))
                                     if frozenset((names[i], names[j])) not in ignored], dtype=int).reshape(-1, 2)
        statics = list(model.body) + (list(self.other_arm.capsules) if self.other_arm is not None else [])
        self._static_names = [c.name for c in statics]
        self._body_pairs = np.array([(i, k) for i in range(len(names)) for k in range(len(statics))
                                     if frozenset((names[i], statics[k].name)) not in ignored], dtype=int).reshape(-1, 2)
        self._names = names
        self._static_cache = None  # (the other arm's position, its and the body's capsules there)

    # -- what the bridge calls -------------------------------------------------------------------
    def check_trajectory(self, trajectory: JointTrajectory, state: JointState | None = None) -> None:
        """Refuse, with CommandRefused saying where and why, a trajectory that leaves the
        envelope. ``state``: the robot's latest joint state, for where the other arm is."""
        violation = self.first_violation(trajectory, state)
        if violation is not None:
            raise CommandRefused(str(violation))

    def check_pick_place(self, segments, state: JointState | None = None, names: tuple[str, ...] = SEGMENTS) -> None:
        """Every segment up front, refused naming the segment (``segment 2 (carry): ...``)."""
        for k, segment in enumerate(segments):
            violation = self.first_violation(segment, state)
            if violation is not None:
                raise CommandRefused(f"segment {k + 1} ({names[k]}): {violation}")

    # -- the check -------------------------------------------------------------------------------
    def other_arm_position(self, state: JointState | None) -> np.ndarray | None:
        """The other arm's measured joints in ``state``, else the configured posture."""
        if self.other_arm is None:
            return None
        if state is not None and set(self.other_arm.joints) <= set(state.names):
            measured = state.select(self.other_arm.joints)
            if np.all(np.isfinite(measured)):
                return measured
        return self.other_arm_posture

    def first_violation(self, trajectory: JointTrajectory, state: JointState | None = None) -> Violation | None:
        """The first checked sample of ``trajectory`` outside the envelope, or None.

        Two passes, for speed: samples COARSE times farther apart, each with COARSE times the
        allowance, clear most of the path; only between coarse samples that do not clear by that
        much are the fine samples checked. Sound because a fine step is at most half a coarse
        one: whatever the coarse pass clears, it clears by more than the fine step."""
        if tuple(trajectory.joint_names) != self.arm.joints:
            raise CommandRefused(f"the safety envelope is for joints {list(self.arm.joints)}, the trajectory "
                                 f"names {list(trajectory.joint_names)}")
        step = self.config.max_point_step
        try:
            fine = checked_samples(trajectory.times, trajectory.positions, self.reach, step)
            coarse = checked_samples(trajectory.times, trajectory.positions, self.reach, COARSE * step)
        except ValueError as error:
            raise CommandRefused(f"safety envelope: {error}") from None
        spline = spline_allowance(trajectory.times, trajectory.positions, trajectory.velocities, self.reach)
        other = self.other_arm_position(state)
        rough = self._evaluate(coarse.positions, COARSE * step / 2 + spline, other)
        flagged = rough.broken.any(axis=0)
        if not flagged.any():
            return None
        interval = np.clip(np.searchsorted(coarse.times, fine.times, side="right") - 1, 0, len(coarse.times) - 1)
        refine = np.nonzero(flagged[interval] | flagged[np.minimum(interval + 1, len(coarse.times) - 1)])[0]
        allowance = step / 2 + spline
        for start in range(0, len(refine), CHUNK):  # in time order: stop at the first chunk that breaks a rule
            chunk = refine[start:start + CHUNK]
            evaluation = self._evaluate(fine.positions[chunk], allowance, other)
            broken = evaluation.broken
            if broken.any():
                break
        else:
            return None
        s = int(np.argmax(broken.any(axis=0)))
        rule = RULES[int(np.argmax(broken[:, s]))]
        at = int(chunk[s])
        # how far short at worst: the coarse pass's figure, its larger allowance taken back
        worst = int(np.argmax(rough.short[rule]))
        excess = max(float(rough.short[rule][worst]) - (COARSE - 1) * step / 2, float(evaluation.short[rule][s]))
        what = (self._describe(evaluation, rule, s, allowance)
                + f"; {excess:.3f} m short at worst, near t = {coarse.times[worst]:.3f} s")
        return Violation(rule, at, int(fine.after[at]), float(fine.times[at]), bool(fine.exact[at]), what)

    def _evaluate(self, positions: np.ndarray, allowance: float, other_arm: np.ndarray | None) -> _Evaluation:
        """Every rule's clearances at the configurations ``positions`` (S x J), ``allowance`` added."""
        c = self.config
        frames = forward_kinematics(self.arm, positions)
        joint, xyz = self.arm.points[self.gripper]
        gripper = transform_points(frames[:, [joint]], xyz[None])[:, 0]  # S x 3
        a = transform_points(frames[:, self._frames], self._a)  # S x C x 3
        b = transform_points(frames[:, self._frames], self._b)
        radius = self._radius
        height = gripper[:, 2] - c.table_top_z
        outside = np.maximum(c.box_lower + allowance - gripper, gripper - (c.box_upper - allowance))  # S x 3
        grow = (radius + c.link_table_margin + allowance)[:, None]
        over = segment_height_over_rectangle(a, b, c.table_lower_xy - grow, c.table_upper_xy + grow, c.table_top_z)
        link_clear = np.where(self._over_table, over - radius, np.inf)  # S x C
        sa, sb, sr = self._static_capsules(other_arm)
        moving = _Capsules(a, b, radius)
        i, k = self._body_pairs.T
        body_clear = _pair_clearances(moving, i, _Capsules(sa[None], sb[None], sr), k, c.body_margin + allowance)
        i2, j2 = self._self_pairs.T
        self_clear = _pair_clearances(moving, i2, moving, j2, c.self_margin + allowance)
        short = {  # rule -> per sample, how much clearance it lacks (> 0: the rule is broken)
            1: c.gripper_table_margin + allowance - height,
            2: outside.max(axis=1),
            3: (c.link_table_margin + allowance - link_clear).max(axis=1),
            4: (c.body_margin + allowance - body_clear).max(axis=1, initial=-np.inf),
            5: (c.self_margin + allowance - self_clear).max(axis=1, initial=-np.inf),
        }
        return _Evaluation(gripper, height, outside, link_clear, body_clear, self_clear, short)

    def _describe(self, e: _Evaluation, rule: int, s: int, allowance: float) -> str:
        """What sample ``s`` of evaluation ``e`` does that breaks ``rule``."""
        c, g = self.config, self.gripper
        plus = f" (and the {allowance:.4f} m the arm may move between checked samples)"
        if rule == 1:
            return (f"{g} {e.short[1][s]:.3f} m below the table's plane plus its {c.gripper_table_margin:g} m "
                    f"margin{plus}: {e.height[s]:.3f} m above the table's top")
        if rule == 2:
            axis = int(np.argmax(e.outside[s]))
            return (f"{g} at ({', '.join(f'{v:.3f}' for v in e.gripper[s])}) m is outside the gripper's box: "
                    f"{e.outside[s, axis]:.3f} m past {'xyz'[axis]} {c.box_lower[axis]:g}..{c.box_upper[axis]:g} m"
                    f"{plus}")
        if rule == 3:
            n = int(np.argmin(e.link_clear[s]))
            return (f"{self._names[n]} {e.link_clear[s, n]:.3f} m above the table's top, less than its "
                    f"{c.link_table_margin:g} m margin{plus}")
        if rule == 4:
            i, k = self._body_pairs.T
            p = int(np.argmin(e.body_clear[s]))
            into = "the robot's body" if k[p] < len(self.model.body) else "the other arm"
            return (f"{self._names[i[p]]} {e.body_clear[s, p]:.3f} m from {into} ({self._static_names[k[p]]}), "
                    f"less than the {c.body_margin:g} m margin{plus}")
        i, j = self._self_pairs.T
        p = int(np.argmin(e.self_clear[s]))
        return (f"self-collision: {self._names[i[p]]} {e.self_clear[s, p]:.3f} m from {self._names[j[p]]}, "
                f"less than the {c.self_margin:g} m margin{plus}")

    def _static_capsules(self, other_arm: np.ndarray | None):
        key = None if other_arm is None else tuple(np.round(other_arm, 6))
        if self._static_cache is None or self._static_cache[0] != key:
            self._static_cache = (key, self._place_static_capsules(other_arm))
        return self._static_cache[1]

    def _place_static_capsules(self, other_arm: np.ndarray | None):
        body = self.model.body
        a = [c.a for c in body]
        b = [c.b for c in body]
        r = [c.radius for c in body]
        if self.other_arm is not None:
            frames = forward_kinematics(self.other_arm, other_arm[None])[0]
            for capsule in self.other_arm.capsules:
                rotation, origin = frames[capsule.joint, :3, :3], frames[capsule.joint, :3, 3]
                a.append(rotation @ capsule.a + origin)
                b.append(rotation @ capsule.b + origin)
                r.append(capsule.radius)
        return np.array(a), np.array(b), np.array(r)


BLOCK = 16  # consecutive samples bounded together by the broad phase


class _Capsules:
    """Capsules at S samples (a, b: S x C x 3, or 1 x C x 3 for static ones), with what the
    broad phase needs: per block of BLOCK samples, each capsule's bounding sphere."""

    def __init__(self, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> None:
        self.a, self.b, self.radius = a, b, radius
        centre = (a + b) / 2
        self.reach = np.linalg.norm(b - a, axis=-1).max(axis=0) / 2 + radius  # C
        n = centre.shape[0]
        blocks = -(-n // BLOCK)
        padded = np.concatenate([centre, np.repeat(centre[-1:], blocks * BLOCK - n, axis=0)]).reshape(
            blocks, BLOCK, *centre.shape[1:])
        low, high = padded.min(axis=1), padded.max(axis=1)
        self.block_centre = (low + high) / 2  # blocks x C x 3
        self.block_spread = np.linalg.norm(high - low, axis=-1) / 2 + self.reach  # blocks x C


def _pair_clearances(first: _Capsules, i: np.ndarray, second: _Capsules, j: np.ndarray, needed: float) -> np.ndarray:
    """Clearance of the capsule pairs (first's i[p], second's j[p]) at every sample (S x P):
    exact where it might be under ``needed``, a lower bound above it elsewhere. The broad phase
    bounds each block of samples by spheres; the segments' distance only where those overlap."""
    samples = first.a.shape[0]
    centre_gap = np.linalg.norm(first.block_centre[:, i] - second.block_centre[:, j], axis=-1)
    bound = centre_gap - first.block_spread[:, i] - second.block_spread[:, j]  # blocks x P
    clear = np.repeat(bound, BLOCK, axis=0)[:samples]
    block, pair = np.nonzero(bound < needed)
    if len(block):
        s = (block[:, None] * BLOCK + np.arange(BLOCK)).ravel()
        p = np.repeat(pair, BLOCK)
        keep = s < samples
        s, p = s[keep], p[keep]
        t = s if second.a.shape[0] > 1 else np.zeros_like(s)
        clear[s, p] = (segment_distances(first.a[s, i[p]], first.b[s, i[p]], second.a[t, j[p]], second.b[t, j[p]])
                       - first.radius[i[p]] - second.radius[j[p]])
    return clear


class NoCollisionModel(ValueError):
    """The robot has no collision model: no envelope can be built for it."""


def load_envelope(robot: RobotDescription, path: str | Path = DEFAULT_ENVELOPE_FILE) -> Envelope:
    """The envelope a lab configured in ``path`` for ``robot``'s arm, posed by its collision
    model; NoCollisionModel for a robot without one (docs/hardware.md: such a bridge serves
    without an envelope only when told to, ``lfp bridge --no-envelope``)."""
    if robot.collision_model_file is None:
        raise NoCollisionModel(f"robot {robot.name!r} has no collision model ({robot.robot_file} names no "
                               "collision_model): the bridge cannot build the safety envelope for it; serve it "
                               "without one (lfp bridge --no-envelope: its commands held to its joint limits and "
                               "the other checks of docs/zenoh_protocol.md §8 only)")
    model = load_collision_model(robot.collision_model_file).placed(robot.base.rotation, robot.base.position_m)
    return Envelope(load_envelope_config(path, robot), model, robot.arm_joints)
