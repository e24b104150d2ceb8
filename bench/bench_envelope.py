"""The bridge's safety envelope (docs/zenoh_protocol.md §8.9): what it costs per command, and that
it refuses every bad trajectory and none of the evaluation's own.

    MUJOCO_GL=egl python bench/bench_envelope.py [--robot NAME] [--bad 300] [--retract-choices 3] [--no-write]

Measured (bench/envelope_cases.py says what the cases are): the envelope's check of every motion
the grid driver plans for the evaluation (the pick_places of every cell and action, from each of
the first ``--retract-choices`` retract points and from the camera-clearing pose, and the
trajectories clearing the camera's view): the cost per command (median, p95; what the bridge
adds to a reply) and the pass rate (goal 100 %); ``--bad`` random trajectories within the joint
limits through the table or the robot's body: the cost and the refusal rate (goal 100 %); how
many configurations a command is checked at; where the evaluation takes the gripper (what the
gripper's box in robots/safety_envelope.toml is drawn around). Writes the "Safety envelope"
section of docs/benchmarks.md (another robot's: "Safety envelope: NAME", its own motions on its
own table; the random bad ones are Baxter's, judged against its torso and head, and are not run
for it). Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.envelope_cases import bad_trajectories, evaluation_motions  # noqa: E402
from bench.report import BENCHMARKS_MD, machine, write_section  # noqa: E402
from lfp_baxter.core.types import JointState  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.wire.envelope import COARSE, load_envelope  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.wire.envelope_sampling import checked_samples  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused  # noqa: E402
from lfp_baxter.robots.collision_model import forward_kinematics, transform_points  # noqa: E402
from lfp_baxter.robots.baxter.model import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS  # noqa: E402
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot, robot_names  # noqa: E402


def _timed(check) -> tuple[float, bool]:
    t0 = time.perf_counter()
    try:
        check()
        refused = False
    except CommandRefused:
        refused = True
    return time.perf_counter() - t0, refused


def _ms(values) -> str:
    values = np.asarray(values) * 1000
    return f"{np.median(values):.1f} / {np.percentile(values, 95):.1f} / {values.max():.1f}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bad", type=int, default=300, help="random bad trajectories (default 300)")
    parser.add_argument("--retract-choices", type=int, default=3,
                        help="retract points per cell the evaluation's motions start from (default 3)")
    parser.add_argument("--no-write", action="store_true", help="print only; leave docs/benchmarks.md alone")
    parser.add_argument("--robot", default=DEFAULT_ROBOT, choices=robot_names(), help="the robot (default baxter)")
    args = parser.parse_args()

    robot = load_robot(args.robot)
    envelope = load_envelope(robot)
    if robot.name == DEFAULT_ROBOT:
        # the robot reports both arms, the left tucked: the bridge's joint state as the sim serves it
        state = JointState(RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS,
                           np.concatenate([robot.ik_posture, [robot.held_joints[j] for j in LEFT_ARM_JOINTS]]),
                           np.zeros(14), 0.0)
    else:
        state = JointState(robot.arm_joints, np.asarray(robot.ik_posture), np.zeros(len(robot.arm_joints)), 0.0)
        args.bad = 0
    motions = evaluation_motions(args.retract_choices, progress=lambda text: print(text, file=sys.stderr, flush=True),
                                 robot=robot)
    costs = {"trajectory": [], "pick_place": []}
    refused_own, samples, gripper = [], [], []
    for k, motion in enumerate(motions):
        if motion.kind == "pick_place":
            took, refused = _timed(lambda: envelope.check_pick_place(motion.segments, state))
        else:
            took, refused = _timed(lambda: envelope.check_trajectory(motion.segments[0], state))
        costs[motion.kind].append(took)
        if refused:
            refused_own.append(motion.label)
        for segment in motion.segments:
            samples.append(len(checked_samples(segment.times, segment.positions, envelope.reach,
                                               envelope.config.max_point_step).times))
            joint, xyz = envelope.arm.points[envelope.gripper]
            gripper.append(transform_points(forward_kinematics(envelope.arm, segment.positions)[:, [joint]],
                                            xyz[None])[:, 0])
        if k % 500 == 0:
            print(f"evaluation's motions: {k}/{len(motions)} checked", file=sys.stderr, flush=True)
    bad = bad_trajectories(args.bad) if args.bad else []
    bad_costs, passed_bad = [], []
    for label, trajectory in bad:
        took, refused = _timed(lambda: envelope.check_trajectory(trajectory, state))
        bad_costs.append(took)
        if not refused:
            passed_bad.append(label)
    gripper = np.vstack(gripper)
    low, high = gripper.min(axis=0), gripper.max(axis=0)
    own_rate = 100.0 * (1 - len(refused_own) / len(motions))
    bad_rate = 100.0 * (1 - len(passed_bad) / len(bad)) if bad else 100.0
    c = envelope.config
    if robot.name != DEFAULT_ROBOT:
        return _other_robot(robot, args, envelope, costs, own_rate, refused_own, samples, low, high)
    body = f"""`MUJOCO_GL=egl python bench/bench_envelope.py` ({machine()}; the 2 cores shared with other work).
The bridge checks every trajectory and every pick_place segment against the envelope before anything
moves (docs/zenoh_protocol.md §8.9): configurations sampled so that no point of the arm moves more
than {c.max_point_step * 1000:g} mm between two checked ones (first every {COARSE * c.max_point_step * 1000:g} mm with
{COARSE} times the allowance, then finely only where that pass cannot clear).

| | commands | cost per command, ms (median / p95 / max) | outcome | goal |
|---|---|---|---|---|
| the evaluation's pick_places (3 segments) | {len(costs['pick_place'])} | {_ms(costs['pick_place'])} | {own_rate:.1f} % of all its motions pass | 100 % |
| the evaluation's camera-clearing trajectories | {len(costs['trajectory'])} | {_ms(costs['trajectory'])} | (with the above) | |
| random trajectories through the table or the body | {len(bad)} | {_ms(bad_costs)} | {bad_rate:.1f} % refused | 100 % |

The evaluation's motions: every cell and action of movetopos and pushpull (the four grid actions over
the whole grid), from each of the first {args.retract_choices} retract points of a cell and from the
camera-clearing pose. A segment's path has {int(np.median(samples))} samples of the fine step (median; at most
{max(samples)}): the first pass checks one in {COARSE}, the second only those where the first cannot clear. The random bad ones: {args.bad} configurations within the joint limits,
the gripper frame at least 2 cm under the table top over the table or a point of the arm's centre line
in the torso's or the head's core (judged by pinocchio and the URDF), reached by a cosine move from the
untucked or the clear pose at half the velocity limits. Goals: {'met' if own_rate == 100 else 'MISSED'}
(the evaluation's own), {'met' if bad_rate == 100 else 'MISSED'} (the bad ones); the cost stays far
below the 100 ms a reply may take (§5).

Where the evaluation takes the gripper frame: x {low[0]:.3f}..{high[0]:.3f}, y {low[1]:.3f}..{high[1]:.3f},
z {low[2]:.3f}..{high[2]:.3f} m (base frame; the table's top at z = {c.table_top_z:g} m): the gripper's box
(x {c.box_lower[0]:g}..{c.box_upper[0]:g}, y {c.box_lower[1]:g}..{c.box_upper[1]:g}, z {c.box_lower[2]:g}..{c.box_upper[2]:g})
is drawn around it, robots/safety_envelope.toml.
"""
    if refused_own:
        body += "\nRefused of the evaluation's own: " + "; ".join(refused_own[:10]) + "\n"
    if passed_bad:
        body += "\nBad ones not refused: " + ", ".join(passed_bad[:10]) + "\n"
    print(body)
    if not args.no_write:
        write_section("Safety envelope", body, BENCHMARKS_MD)
    return 0 if not refused_own and not passed_bad else 1


def _other_robot(robot, args, envelope, costs, own_rate, refused_own, samples, low, high) -> int:
    """The section for a robot other than Baxter: its own motions on its own table."""
    c = envelope.config
    rules = {}
    for label in refused_own:
        rules[label.split(":")[0]] = rules.get(label.split(":")[0], 0) + 1
    body = f"""`MUJOCO_GL=egl python bench/bench_envelope.py --robot {robot.name} --retract-choices {args.retract_choices}` ({machine()}; the 2 cores shared with other work).
{robot.title} on its table (the envelope's lengths times its table's scale {robot.workspace().scale:g}): the
grid driver's motions as for Baxter, checked against robots/{robot.name}/collision_model.toml.

| | commands | cost per command, ms (median / p95 / max) | outcome | goal |
|---|---|---|---|---|
| the evaluation's pick_places (3 segments) | {len(costs['pick_place'])} | {_ms(costs['pick_place'])} | {own_rate:.1f} % of all its motions pass | 100 % |
| the evaluation's camera-clearing trajectories | {len(costs['trajectory'])} | {_ms(costs['trajectory']) if costs['trajectory'] else '-'} | (with the above) | |

A segment's path has {int(np.median(samples))} samples of the fine step ({c.max_point_step * 1000:g} mm; median; at most {max(samples)}).
Goal {'met' if own_rate == 100 else 'MISSED'}. Where the evaluation takes the TCP: x {low[0]:.3f}..{high[0]:.3f}, y {low[1]:.3f}..{high[1]:.3f},
z {low[2]:.3f}..{high[2]:.3f} m (its table's top at z = {c.table_top_z:g} m; the box x {c.box_lower[0]:.3g}..{c.box_upper[0]:.3g},
y {c.box_lower[1]:.3g}..{c.box_upper[1]:.3g}, z {c.box_lower[2]:.3g}..{c.box_upper[2]:.3g}).
"""
    if refused_own:
        body += f"\nRefused of the evaluation's own ({len(refused_own)}), the first: " + "; ".join(refused_own[:3]) + "\n"
    print(body)
    if not args.no_write:
        write_section(f"Safety envelope: {robot.name}", body, BENCHMARKS_MD)
    return 0 if not refused_own else 1


if __name__ == "__main__":
    sys.exit(main())
