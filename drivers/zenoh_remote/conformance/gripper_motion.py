"""The gripper acts: commanded to close and to open, its fingers move; in a pick_place, they close
with the arm at the grasp and open with it at the release.

What shows the gripper is the joint states' finger joints (the robot's ``[gripper] joints``:
Baxter's electric gripper's finger on ``/robot/joint_states``, in m; the Panda's finger1; the
SO-101's jaw, in rad); a bridge whose joint states carry none of them fails these checks, saying
so. A reply alone says nothing: a gripper that acknowledges every command and never moves answers
ok. How far open the gripper is: the share of the way from the robot's ``[gripper] closed`` (0)
to its ``open`` (1), whatever the joint's unit and sense (the SO-101's jaw closes through 0).
"""

from __future__ import annotations

import time

import numpy as np

from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.pick_place import executed_pick_place
from lfp_baxter.drivers.zenoh_remote.conformance.settings import GRIPPER_TIMEOUT_S
from lfp_baxter.drivers.zenoh_remote.conformance.tracking import arm_series
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.robots.description import RobotDescription

__all__ = ["fingers", "gripper_moves", "opening", "pick_place_grasp"]


def fingers(state: protocol.JointState, joints: tuple[str, ...]) -> np.ndarray:
    """The finger joints' positions in ``state`` (``joints``: the robot's, ``Kit.gripper_joints``);
    Failed if it carries none."""
    present = [n for n in joints if n in state.names]
    if not present:
        raise Failed(f"the joint states carry no finger joint ({', '.join(joints)}): what the gripper does "
                     "cannot be seen")
    return np.array([state.position[state.names.index(n)] for n in present], dtype=float)


def _command(kit: Kit, position: float) -> float:
    """Send the gripper to ``position`` (0 closed, 1 open); how far the fingers moved (the most of any)."""
    before = fingers(kit.fresh_state().message, kit.gripper_joints)
    what = "close" if position == 0.0 else "open"
    data = kit.ask(kit.keys.gripper, protocol.encode_gripper(protocol.GripperCommand(position)), GRIPPER_TIMEOUT_S)
    kit.accepted(data, protocol.decode_reply, f"a gripper {what}", GRIPPER_TIMEOUT_S)
    time.sleep(kit.settings.gripper_settle_s)
    return float(np.abs(fingers(kit.fresh_state().message, kit.gripper_joints) - before).max())


def gripper_moves(kit: Kit) -> Outcome:
    s = kit.settings
    kit.link.heartbeats.on()
    closed = _command(kit, 0.0)
    opened = _command(kit, 1.0)
    travel = min(closed, opened)
    detail = (f"the fingers ({', '.join(kit.gripper_joints)} in the joint states) moved {closed * 1000:.1f} mm "
              f"closing and {opened * 1000:.1f} mm opening")
    figures = {"close_m": closed, "open_m": opened}
    if travel < s.min_finger_travel:
        raise Failed(f"the gripper answered ok but its fingers barely moved: {detail}", travel, figures)
    return Outcome(travel, detail, figures=figures)


def _closes(stamps: np.ndarray, share_open: np.ndarray, since: float, threshold: float) -> float | None:
    """The first stamp at or after ``since`` where the gripper's ``share_open`` is more than
    ``threshold`` below what it was at ``since``; None if it never is."""
    start = np.flatnonzero(stamps >= since)
    if not len(start):
        return None
    moved = np.flatnonzero(share_open[start[0]:] < share_open[start[0]] - threshold)
    return float(stamps[start[0] + moved[0]]) if len(moved) else None


def _opens(stamps: np.ndarray, share_open: np.ndarray, since: float, threshold: float) -> float | None:
    """The first stamp after ``since`` where ``share_open`` is more than ``threshold`` above the
    least it has been since then; None if it never is."""
    after = np.flatnonzero(stamps >= since)
    if not len(after):
        return None
    tail = share_open[after[0]:]
    moved = np.flatnonzero(tail > np.minimum.accumulate(tail) + threshold)
    return float(stamps[after[0] + moved[0]]) if len(moved) else None


def opening(state: protocol.JointState, robot: RobotDescription) -> float:
    """How far open ``robot``'s gripper is in ``state``: 0 at its ``[gripper] closed``, 1 at its
    ``open`` (the mean over its finger joints); Failed if the state carries none of them."""
    closed, open_ = robot.gripper_closed, robot.gripper_open
    return float(((fingers(state, robot.gripper_joints) - closed) / (open_ - closed)).mean())


def _openings(states: list[Arrived], robot: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (each once) and how far open the gripper is at each (``opening``)."""
    stamps, values = [], []
    for a in states:
        if a.message.stamp not in stamps[-1:]:
            stamps.append(a.message.stamp)
            values.append(opening(a.message, robot))
    return np.array(stamps), np.array(values)


def pick_place_grasp(kit: Kit) -> Outcome:
    s = kit.settings
    p = executed_pick_place(kit)
    stamps, positions = arm_series(kit, p.states)
    finger_stamps, share_open = _openings(p.states, kit.robot)
    grasp, release = p.segments[0].positions[-1], p.segments[1].positions[-1]
    acted = s.finger_act_share
    closes = _closes(finger_stamps, share_open, p.result.started, acted)
    opens = None if closes is None else _opens(finger_stamps, share_open, closes, acted)
    if closes is None or opens is None:
        raise Failed(f"the fingers did not {'close' if closes is None else 'open'} in a succeeded pick_place "
                     f"(they moved at most {np.ptp(share_open) * 100:.1f} % of their travel from closed to open in "
                     "all): the gripper answered but did not act", None)

    def off(at: float, point: np.ndarray) -> float:  # how far the arm was from ``point`` at ``at``
        i = min(int(np.searchsorted(stamps, at)), len(stamps) - 1)
        return float(np.abs(positions[i] - point).max())

    close_off, open_off = off(closes, grasp), off(opens, release)
    worst = max(close_off, open_off)
    planned_grasp = p.result.started + p.segments[0].duration
    detail = (f"the fingers closed {closes - planned_grasp:+.2f} s after the grasp time (the end of segment 1 from the "
              f"result's started), the arm {close_off * 1000:.2f} mrad from the grasp; they opened "
              f"{opens - closes:.2f} s later, the arm {open_off * 1000:.2f} mrad from the release")
    figures = {"close_off_rad": close_off, "open_off_rad": open_off, "close_after_grasp_time_s": closes - planned_grasp}
    if worst > s.tracking_tolerance_rad:
        raise Failed(f"the gripper acted away from where the pick_place has it act: {detail}", worst, figures)
    return Outcome(worst, detail, figures=figures)
