"""What the client asks the arm to do, and the bridge's answers: ``trajectory``, ``pick_place``,
``gripper``, ``stop`` and their replies (§5).

A trajectory body holds times, positions, velocities and accelerations as little-endian float64,
row-major; a pick_place body is its three segments' bodies one after the other.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire import fields as f
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, json_type, show
from lfp_baxter.drivers.zenoh_remote.wire.messages.codec import build, decode_one_of, decoder, encode, require

MAX_TRAJECTORY_JOINTS = 16
MAX_TRAJECTORY_POINTS = 20_000
# A pick_place's segments, in order; the gripper closes after the first and opens after the second.
SEGMENTS = ("to the grasp", "carry", "retract")
GRIPPER_AFTER_SEGMENT = {1: 0.0, 2: 1.0}  # segment -> gripper position (0 closed, 1 open)

TRAJECTORY_DTYPE = np.dtype("<f8")  # trajectory bodies: little-endian IEEE 754 float64


@dataclass(frozen=True)
class TrajectoryCommand:
    """A trajectory request: what to execute, and the id its reply and result carry."""

    id: str
    trajectory: JointTrajectory


@dataclass(frozen=True)
class TrajectoryReply:
    """The bridge's answer to a trajectory request: accepted (ok) or refused, with the reason."""

    id: str
    ok: bool
    error: str | None = None


@dataclass(frozen=True)
class PickPlaceCommand:
    """One pick-and-place (§5): three segments, the gripper closing after the first and opening
    after the second, executed by the bridge as one unit."""

    id: str
    segments: tuple[JointTrajectory, JointTrajectory, JointTrajectory]


@dataclass(frozen=True)
class PickPlaceReply:
    """The bridge's answer to a pick_place request: accepted (ok) or refused, with the reason."""

    id: str
    ok: bool
    error: str | None = None


@dataclass(frozen=True)
class Reply:
    """The answer to a gripper, stop, reset_puck query (and a failed camera/empty-scene query)."""

    ok: bool
    error: str | None = None


@dataclass(frozen=True)
class Stop:
    """Stop request: halt and hold the arm now."""

    reason: str = ""


def _parse_trajectory(h: dict, body: bytes) -> TrajectoryCommand:
    f.check_fields("trajectory", h, ("id", "joint_names", "points"))
    request_id = f.text("trajectory.id", h["id"], f.ID_PATTERN)
    names = f.joint_names("trajectory.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    n = f.integer("trajectory.points", h["points"], 1, MAX_TRAJECTORY_POINTS)
    j = len(names)
    expected = n * (1 + 3 * j) * TRAJECTORY_DTYPE.itemsize
    if len(body) != expected:
        raise ProtocolError(
            f"trajectory body is {len(body)} bytes; {n} points of {j} joints take {expected} "
            f"(times, positions, velocities, accelerations as float64)"
        )
    values = np.frombuffer(body, dtype=TRAJECTORY_DTYPE).astype(float)
    return TrajectoryCommand(id=request_id, trajectory=_trajectory_of("trajectory", names, n, values))


def _trajectory_of(what: str, names: tuple[str, ...], n: int, values: np.ndarray) -> JointTrajectory:
    """``n`` points of a trajectory body (times, positions, velocities, accelerations), checked."""
    j = len(names)
    times = values[:n]
    arrays = {}
    for k, name in enumerate(("positions", "velocities", "accelerations")):
        start = n + k * n * j
        arrays[name] = values[start:start + n * j].reshape(n, j)
    for name, array in (("times", times), *arrays.items()):
        bad = np.argwhere(~np.isfinite(array))
        if len(bad):
            index = ", ".join(str(int(i)) for i in bad[0])
            raise ProtocolError(f"{what} {name}[{index}] is {array[tuple(bad[0])]}, not a finite number")
    if abs(times[0]) > 1e-9:
        raise ProtocolError(f"{what} times must start at 0, got times[0] = {float(times[0]):.9g}")
    steps = np.flatnonzero(np.diff(times) <= 0)
    if len(steps):
        i = int(steps[0])
        raise ProtocolError(
            f"{what} times must increase strictly: times[{i + 1}] = {float(times[i + 1]):.9g} "
            f"follows times[{i}] = {float(times[i]):.9g}"
        )
    return build(JointTrajectory, joint_names=names, times=times, **arrays)


def _trajectory_body(trajectory: JointTrajectory) -> bytes:
    """Times, positions, velocities, accelerations as little-endian float64, row-major."""
    return np.concatenate([
        trajectory.times, trajectory.positions.ravel(), trajectory.velocities.ravel(),
        trajectory.accelerations.ravel(),
    ]).astype(TRAJECTORY_DTYPE).tobytes()


def _parse_pick_place(h: dict, body: bytes) -> PickPlaceCommand:
    f.check_fields("pick_place", h, ("id", "joint_names", "points"))
    request_id = f.text("pick_place.id", h["id"], f.ID_PATTERN)
    names = f.joint_names("pick_place.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    points = h["points"]
    if not isinstance(points, list) or len(points) != len(SEGMENTS):
        raise ProtocolError(f"pick_place.points must be an array of {len(SEGMENTS)} point counts (one per "
                            f"segment), got {json_type(points)} {show(points)}")
    counts = [f.integer(f"pick_place.points[{k}]", n, 1, MAX_TRAJECTORY_POINTS) for k, n in enumerate(points)]
    j = len(names)
    expected = sum(counts) * (1 + 3 * j) * TRAJECTORY_DTYPE.itemsize
    if len(body) != expected:
        raise ProtocolError(
            f"pick_place body is {len(body)} bytes; segments of {', '.join(map(str, counts))} points of {j} "
            f"joints take {expected} (each: times, positions, velocities, accelerations as float64)")
    values = np.frombuffer(body, dtype=TRAJECTORY_DTYPE).astype(float)
    segments, start = [], 0
    for k, n in enumerate(counts):
        size = n * (1 + 3 * j)
        segments.append(_trajectory_of(f"pick_place segment {k + 1}", names, n, values[start:start + size]))
        start += size
    return PickPlaceCommand(id=request_id, segments=tuple(segments))


def _parse_trajectory_reply(h: dict, body: bytes) -> TrajectoryReply:
    f.check_fields("trajectory_reply", h, ("id", "ok", "error"))
    ok = f.boolean("trajectory_reply.ok", h["ok"])
    return TrajectoryReply(
        id=f.text("trajectory_reply.id", h["id"], f.ID_PATTERN),
        ok=ok,
        error=f.error_text("trajectory_reply", ok, h["error"]),
    )


def _parse_pick_place_reply(h: dict, body: bytes) -> PickPlaceReply:
    f.check_fields("pick_place_reply", h, ("id", "ok", "error"))
    ok = f.boolean("pick_place_reply.ok", h["ok"])
    return PickPlaceReply(id=f.text("pick_place_reply.id", h["id"], f.ID_PATTERN), ok=ok,
                          error=f.error_text("pick_place_reply", ok, h["error"]))


def _parse_gripper(h: dict, body: bytes) -> GripperCommand:
    f.check_fields("gripper", h, ("position",))
    return GripperCommand(position=f.number("gripper.position", h["position"], 0.0, 1.0))


def _parse_stop(h: dict, body: bytes) -> Stop:
    f.check_fields("stop", h, ("reason",))
    return Stop(reason=f.text("stop.reason", h["reason"]))


def _parse_reply(h: dict, body: bytes) -> Reply:
    f.check_fields("reply", h, ("ok", "error"))
    ok = f.boolean("reply.ok", h["ok"])
    return Reply(ok=ok, error=f.error_text("reply", ok, h["error"]))


decode_trajectory = decoder("trajectory", _parse_trajectory)
decode_trajectory_reply = decoder("trajectory_reply", _parse_trajectory_reply)
decode_pick_place = decoder("pick_place", _parse_pick_place)
decode_pick_place_reply = decoder("pick_place_reply", _parse_pick_place_reply)
decode_gripper = decoder("gripper", _parse_gripper)
decode_stop = decoder("stop", _parse_stop)
decode_reply = decoder("reply", _parse_reply)


def decode_trajectory_answer(data, max_bytes: int | None = None) -> TrajectoryReply | Reply:
    """A trajectory query's answer: a TrajectoryReply, or a Reply with ok false (a request too
    malformed to carry an id)."""
    return decode_one_of(data, max_bytes, "trajectory_reply")


def decode_pick_place_answer(data, max_bytes: int | None = None) -> PickPlaceReply | Reply:
    """A pick_place query's answer: a PickPlaceReply, or a Reply with ok false (a request too
    malformed to carry an id)."""
    return decode_one_of(data, max_bytes, "pick_place_reply")


def new_request_id() -> str:
    """A fresh trajectory request id (a UUID4 string)."""
    return str(uuid.uuid4())


def encode_trajectory(request_id: str, trajectory: JointTrajectory) -> bytes:
    """A trajectory request; the body holds times, positions, velocities, accelerations."""
    require(trajectory, JointTrajectory, "a JointTrajectory")
    n, j = len(trajectory.times), len(trajectory.joint_names)
    body = _trajectory_body(trajectory)
    assert len(body) == n * (1 + 3 * j) * 8
    return encode("trajectory", {"id": request_id, "joint_names": list(trajectory.joint_names), "points": n},
                  body)


def encode_trajectory_reply(request_id: str, ok: bool, error: str | None = None) -> bytes:
    """Accepted (``ok``) or refused with ``error`` (clipped to MAX_TEXT_CHARS)."""
    return encode("trajectory_reply", {"id": request_id, "ok": ok,
                                       "error": None if error is None else f.clip(error)})


def encode_pick_place(request_id: str, segments) -> bytes:
    """A pick-and-place request: the three segments (``PickPlacePlan.segments()``), one body."""
    segments = tuple(segments)
    if len(segments) != len(SEGMENTS):
        raise ProtocolError(f"a pick_place has {len(SEGMENTS)} segments ({', '.join(SEGMENTS)}), got {len(segments)}")
    for segment in segments:
        require(segment, JointTrajectory, "a JointTrajectory per segment")
    names = segments[0].joint_names
    if any(tuple(s.joint_names) != tuple(names) for s in segments):
        raise ProtocolError("the segments of a pick_place must command the same joints in the same order")
    return encode("pick_place", {"id": request_id, "joint_names": list(names),
                                 "points": [len(s.times) for s in segments]},
                  b"".join(_trajectory_body(s) for s in segments))


def encode_pick_place_reply(request_id: str, ok: bool, error: str | None = None) -> bytes:
    """Accepted (``ok``) or refused with ``error`` (clipped to MAX_TEXT_CHARS)."""
    return encode("pick_place_reply", {"id": request_id, "ok": ok,
                                       "error": None if error is None else f.clip(error)})


def encode_gripper(command: GripperCommand) -> bytes:
    require(command, GripperCommand, "a GripperCommand")
    return encode("gripper", {"position": float(command.position)})


def encode_stop(reason: str = "") -> bytes:
    return encode("stop", {"reason": f.clip(reason)})


def encode_reply(ok: bool, error: str | None = None) -> bytes:
    return encode("reply", {"ok": ok, "error": None if error is None else f.clip(error)})
