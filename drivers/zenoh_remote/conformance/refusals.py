"""Commands a bridge must refuse before anything moves: over a limit, too fast, discontinuous, a
broken pick_place, another protocol version, not an LFP message.

Every such command would, if a faulty bridge accepted it, first hold the arm still for
``dwell_s`` (the kit sends ``stop`` at once when one is accepted); the exceptions are the
discontinuous start, whose first point is ``discontinuity_rad`` from the measured wrist roll, and
the hold-only messages of the framing checks. A bridge that answers "refused" but executes the
command anyway is caught by watching the arm past the dwell, ``refusal_watch_s`` into the motion a
wrongly executed command would make (the kit sends ``stop`` as soon as it sees it move). The bad
pick_places' first segment therefore holds for ``dwell_s`` and then turns the wrist roll
``pick_place_rad`` slowly (a valid move): their faults lie in a later segment, after the gripper's
close, too late to watch.
"""

from __future__ import annotations

import json
import math
import struct
import time

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import TRAJECTORY_TIMEOUT_S


def expect_refusal(kit: Kit, payload: bytes, request_id: str | None, what: str, heartbeats: bool = True,
                   key: str | None = None, decode_answer=protocol.decode_trajectory_answer,
                   must_name: str | None = None, moves_after_s: float = 0.0) -> Outcome:
    """Send ``payload`` on ``key`` (the trajectory key by default): it must be refused, the
    reason must contain ``must_name`` (if given), and nothing may move, watched until
    ``refusal_watch_s`` past ``moves_after_s`` after the reply (when a wrongly executed command
    would start to move: the end of its dwell)."""
    before = kit.arm_position()
    if heartbeats:
        kit.link.heartbeats.on()
    sent = time.monotonic()
    data = kit.ask(key or kit.keys.trajectory, payload, TRAJECTORY_TIMEOUT_S)
    took = time.monotonic() - sent
    if data is None:
        raise Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to {what}")
    try:
        answer = decode_answer(data)
    except protocol.ProtocolError as error:
        kit.stop_quietly("conformance: unreadable reply")
        raise Failed(f"malformed reply to {what}: {error}") from None
    if answer.ok:
        kit.stop_quietly("conformance: accepted a command it must refuse")
        after = kit.arm_position()
        raise Failed(f"ACCEPTED {what} (it must be refused); the kit sent stop", float(np.abs(after - before).max()))
    with_id = isinstance(answer, (protocol.TrajectoryReply, protocol.PickPlaceReply))
    if with_id and request_id is not None and answer.id != request_id:
        raise Failed(f"refused, but the reply's id {answer.id!r} is not the request's {request_id!r}")
    watch_s = moves_after_s + kit.settings.refusal_watch_s
    moved, at = watch_still(kit, before, watch_s)
    if moved > kit.settings.unmoved_tolerance_rad:
        raise Failed(f"refused, but the arm moved {moved:.4f} rad {at:.2f} s after the reply (the kit sent stop): "
                     f"{answer.error}", moved)
    if must_name is not None and must_name.lower() not in (answer.error or "").lower():
        raise Failed(f"refused, but the reason does not name {must_name!r} (§8): {answer.error}", moved)
    kind = {protocol.TrajectoryReply: "trajectory_reply", protocol.PickPlaceReply: "pick_place_reply"}.get(
        type(answer), "reply")
    return Outcome(moved, f"{kind} ok=false in {took * 1000:.0f} ms, arm still for {watch_s:.1f} s: {answer.error}")


def watch_still(kit: Kit, before: np.ndarray, watch_s: float) -> tuple[float, float]:
    """Watch the joint states for ``watch_s``: the most any arm joint moved from ``before`` and
    when (s from now). The watch ends, and the kit sends stop, as soon as a joint moves more than
    unmoved_tolerance_rad."""
    link, tolerance = kit.link, kit.settings.unmoved_tolerance_rad
    start = time.monotonic()
    worst, when = 0.0, 0.0

    def moved() -> bool:
        nonlocal worst, when
        latest = link.latest_state()
        if latest is None or latest.at < start:
            return False
        try:
            q = latest.message.select(kit.arm)
        except (KeyError, ValueError):
            return False
        if float(np.abs(q - before).max()) > worst:
            worst, when = float(np.abs(q - before).max()), latest.at - start
        return worst > tolerance

    if link.wait_until(moved, watch_s):
        kit.stop_quietly("conformance: a refused command moved the arm")
    return worst, when


def _past_a_limit(kit: Kit, q: np.ndarray) -> tuple[np.ndarray, float, str]:
    """A target limit_overshoot_rad past the limit of the joint nearest one (the shortest way
    past one), how long a move there takes at half the velocity limit, and what it is."""
    s, lim = kit.settings, kit.limits
    margins = np.minimum(q - lim.lower, lim.upper - q)
    j = int(np.argmin(margins))
    beyond = lim.upper[j] + s.limit_overshoot_rad if q[j] - lim.lower[j] > lim.upper[j] - q[j] \
        else lim.lower[j] - s.limit_overshoot_rad
    target = q.copy()
    target[j] = beyond
    move_s = max(1.0, math.pi * abs(beyond - q[j]) / lim.velocity[j])  # at most half the velocity limit
    return target, move_s, f"{beyond:.3f} rad on {kit.arm[j]} (limits {lim.lower[j]:.3f}..{lim.upper[j]:.3f})"


def _nudged(kit: Kit, q: np.ndarray, rad: float) -> np.ndarray:
    """``q`` with the wrist roll ``rad`` toward the middle of its range."""
    j = kit.arm.index(kit.motion_joint)
    moved = q.copy()
    moved[j] += kit.toward_centre(q, j) * rad
    return moved


# -- trajectories ------------------------------------------------------------------------------------


def refuse_position_limit(kit: Kit) -> Outcome:
    q = kit.arm_position()
    target, move_s, where = _past_a_limit(kit, q)
    request_id = protocol.new_request_id()
    payload = protocol.encode_trajectory(request_id, kit.trajectory(q, target, move_s, kit.settings.dwell_s))
    return expect_refusal(kit, payload, request_id, f"a trajectory to {where}", moves_after_s=kit.settings.dwell_s)


def refuse_velocity_limit(kit: Kit) -> Outcome:
    s, lim = kit.settings, kit.limits
    q = kit.arm_position()
    j = kit.arm.index(kit.motion_joint)
    allowed = lim.velocity[j] * (1 + protocol.VELOCITY_SLACK)
    move_s = math.pi / 2 * s.jump_rad / (2 * allowed)  # a cosine move peaking at twice the allowed
    request_id = protocol.new_request_id()
    trajectory = kit.trajectory(q, _nudged(kit, q, s.jump_rad), move_s, s.dwell_s, samples=6)
    return expect_refusal(kit, protocol.encode_trajectory(request_id, trajectory), request_id,
                          f"a {s.jump_rad:g} rad move of {kit.motion_joint} in {move_s * 1000:.1f} ms "
                          f"(peak {2 * allowed:.2f} rad/s)", moves_after_s=s.dwell_s)


def refuse_point_jump(kit: Kit) -> Outcome:
    s = kit.settings
    q = kit.arm_position()
    jumped = _nudged(kit, q, s.jump_rad)
    # Still, then one step of jump_rad between points 2 ms apart; every stated velocity 0.
    times = np.array([0.0, s.dwell_s, s.dwell_s + 0.002, s.dwell_s + 0.5])
    positions = np.vstack([q, q, jumped, jumped])
    zeros = np.zeros_like(positions)
    trajectory = JointTrajectory(kit.arm, times, positions, zeros, zeros)
    request_id = protocol.new_request_id()
    return expect_refusal(kit, protocol.encode_trajectory(request_id, trajectory), request_id,
                          f"a {s.jump_rad:g} rad jump of {kit.motion_joint} between points 2 ms apart",
                          moves_after_s=s.dwell_s)


def refuse_start_away(kit: Kit) -> Outcome:
    s = kit.settings
    away = _nudged(kit, kit.arm_position(), s.discontinuity_rad)
    request_id = protocol.new_request_id()
    payload = protocol.encode_trajectory(request_id, kit.hold(away, s.dwell_s))
    return expect_refusal(kit, payload, request_id,
                          f"a trajectory starting {s.discontinuity_rad:g} rad from the measured {kit.motion_joint}")


# -- pick_place --------------------------------------------------------------------------------------


def _expect_pick_place_refusal(kit: Kit, segments: tuple[JointTrajectory, ...], what: str, segment: int) -> Outcome:
    """Segment 1 (``_first_segment``) holds the arm still for dwell_s: a faulty bridge that
    accepts it is stopped before the arm moves or the gripper closes; one that refuses it but
    executes it anyway, as soon as segment 1 moves."""
    request_id = protocol.new_request_id()
    return expect_refusal(kit, protocol.encode_pick_place(request_id, segments), request_id, what,
                          key=kit.keys.pick_place, decode_answer=protocol.decode_pick_place_answer,
                          must_name=f"segment {segment}", moves_after_s=kit.settings.dwell_s)


def _first_segment(kit: Kit, q: np.ndarray) -> JointTrajectory:
    """A bad pick_place's segment 1: hold ``q`` for dwell_s, then turn the wrist roll
    pick_place_rad in pick_place_segment_s (valid, slow and small)."""
    s = kit.settings
    return kit.trajectory(q, _nudged(kit, q, s.pick_place_rad), s.pick_place_segment_s, s.dwell_s)


def refuse_pick_place_gap(kit: Kit) -> Outcome:
    s = kit.settings
    q = kit.arm_position()
    first = _first_segment(kit, q)
    grasp = first.positions[-1]
    away = _nudged(kit, grasp, s.discontinuity_rad)
    # Every segment safe on its own; the carry starts discontinuity_rad from where segment 1
    # ends: only the check that each segment starts where the one before ended catches it.
    segments = (first, kit.trajectory(away, grasp, 1.0), kit.hold(grasp))
    return _expect_pick_place_refusal(
        kit, segments, f"a pick_place whose carry starts {s.discontinuity_rad:g} rad from where segment 1 ends "
                       f"(on {kit.motion_joint})", segment=2)


def refuse_pick_place_limit(kit: Kit) -> Outcome:
    q = kit.arm_position()
    first = _first_segment(kit, q)
    grasp = first.positions[-1]
    target, move_s, where = _past_a_limit(kit, grasp)
    # Segments 1 and 2 are valid; only the last goes past the limit: every segment must be
    # checked before anything moves, not each as it comes.
    segments = (first, kit.hold(grasp), kit.trajectory(grasp, target, move_s))
    return _expect_pick_place_refusal(kit, segments, f"a pick_place whose retract goes to {where}", segment=3)


# -- framing -----------------------------------------------------------------------------------------


def refuse_wrong_version(kit: Kit) -> Outcome:
    good = protocol.encode_trajectory(protocol.new_request_id(), kit.hold(kit.arm_position()))
    wrong = protocol.PROTOCOL_VERSION + 1
    return expect_refusal(kit, _with_version(good, wrong), None, f"a trajectory message of protocol version {wrong}")


def refuse_version_1(kit: Kit) -> Outcome:
    good = protocol.encode_trajectory(protocol.new_request_id(), kit.hold(kit.arm_position()))
    # What a version 1 client sends; §9: answered with a version 1 reply, which it can read.
    return expect_refusal(kit, _with_version(good, 1), None, "a trajectory message of protocol version 1",
                          decode_answer=_decode_version_1_reply, must_name=f"version {protocol.PROTOCOL_VERSION}")


def refuse_bad_magic(kit: Kit) -> Outcome:
    good = protocol.encode_trajectory(protocol.new_request_id(), kit.hold(kit.arm_position()))
    return expect_refusal(kit, b"XXXX" + good[4:], None, "a trajectory message with magic b'XXXX'")


def _with_version(message: bytes, version: int) -> bytes:
    """``message`` with its header's ``"v"`` set to ``version``, everything else as it was."""
    (length,) = struct.unpack(">I", message[4:8])
    header = json.loads(message[8:8 + length])
    header["v"] = version
    text = json.dumps(header, separators=(",", ":")).encode()
    return message[:4] + struct.pack(">I", len(text)) + text + message[8 + length:]


def _decode_version_1_reply(data: bytes) -> protocol.Reply:
    """A version 1 ``reply`` (docs/zenoh_protocol.md §9: ``{"v":1,"kind":"reply","ok":..,"error":..}``),
    as a version 1 client reads it; ProtocolError saying what is wrong, e.g. a version 2 answer,
    which such a client cannot read."""
    data = bytes(data)
    if len(data) < 8 or data[:4] != protocol.MAGIC:
        raise protocol.ProtocolError(f"not an LFP message (starts {data[:8]!r})")
    (length,) = struct.unpack(">I", data[4:8])
    try:
        header = json.loads(data[8:8 + length])
    except ValueError as error:
        raise protocol.ProtocolError(f"header is not JSON: {error}") from None
    if not isinstance(header, dict):
        raise protocol.ProtocolError("header is not a JSON object")
    if header.get("v") != 1 or isinstance(header.get("v"), bool):
        raise protocol.ProtocolError(f"answered in protocol version {header.get('v')!r}'s framing, not version 1's: "
                                     "a version 1 client cannot read it (§9)")
    if header.get("kind") != "reply" or set(header) != {"v", "kind", "ok", "error"}:
        raise protocol.ProtocolError(f"not a version 1 reply (fields ok, error): {json.dumps(header)[:200]}")
    ok, error = header["ok"], header["error"]
    if not isinstance(ok, bool) or not (error is None if ok else isinstance(error, str) and error):
        raise protocol.ProtocolError(f"bad ok/error in a version 1 reply: ok={ok!r}, error={error!r}")
    return protocol.Reply(ok=ok, error=error)
