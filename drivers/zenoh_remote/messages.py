"""The messages of docs/zenoh_protocol.md §5: a typed object per kind, its encoder and its decoder.

``encode_<kind>`` turns plain data (``core.types``, the dataclasses here) into bytes and
``decode_<kind>`` back, validating every field by the rules of §4 (``fields``); :func:`parse`
decodes a message of any kind. Everything a decoder refuses raises :class:`ProtocolError`
saying what is wrong, and nothing an encoder returns is refused on the other side.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from core.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from drivers.zenoh_remote import fields as f
from drivers.zenoh_remote import framing
from drivers.zenoh_remote.errors import ProtocolError, json_type, show
from core.grid import Cell

MAX_STATE_JOINTS = 64
MAX_TRAJECTORY_JOINTS = 16
MAX_TRAJECTORY_POINTS = 20_000
MAX_IMAGE_SIDE = 4096
MAX_CELL_COORDINATE = 10_000
MAX_SEQ = 2**53 - 1  # exactly representable in every JSON implementation

OUTCOMES = ("succeeded", "aborted", "stopped")
# A pick_place's segments, in order; the gripper closes after the first and opens after the second.
SEGMENTS = ("to the grasp", "carry", "retract")
GRIPPER_AFTER_SEGMENT = {1: 0.0, 2: 1.0}  # segment -> gripper position (0 closed, 1 open)
STATES = ("idle", "executing", "holding", "fault")
ENCODINGS = ("rgb8",)

TRAJECTORY_DTYPE = np.dtype("<f8")  # trajectory bodies: little-endian IEEE 754 float64


__all__ = [  # what ``protocol`` re-exports
    "MAX_STATE_JOINTS", "MAX_TRAJECTORY_JOINTS", "MAX_TRAJECTORY_POINTS", "MAX_IMAGE_SIDE", "MAX_CELL_COORDINATE",
    "MAX_SEQ",
    "OUTCOMES", "SEGMENTS", "GRIPPER_AFTER_SEGMENT", "STATES", "ENCODINGS", "TRAJECTORY_DTYPE", "encode",
    "TrajectoryCommand", "TrajectoryReply", "TrajectoryResult", "Reply", "Stop", "Status", "Heartbeat",
    "FrameRequest", "ResetPuck", "EmptySceneRequest", "PickPlaceCommand", "PickPlaceReply", "PickPlaceResult", "Frame",
    "parse", "decode_joint_state", "decode_trajectory", "decode_trajectory_reply", "decode_trajectory_result",
    "decode_gripper", "decode_stop", "decode_reply", "decode_frame_request", "decode_frame", "decode_status",
    "decode_heartbeat", "decode_reset_puck", "decode_empty_scene_request", "decode_empty_scene",
    "decode_trajectory_answer", "decode_frame_answer", "decode_empty_scene_answer", "encode_joint_state",
    "new_request_id", "encode_trajectory", "encode_trajectory_reply", "encode_trajectory_result",
    "encode_gripper", "encode_stop", "encode_reply", "encode_frame_request", "encode_frame", "encode_status",
    "encode_heartbeat", "encode_reset_puck", "encode_empty_scene_request", "encode_empty_scene",
    "decode_pick_place", "decode_pick_place_reply", "decode_pick_place_result", "decode_pick_place_answer",
    "encode_pick_place", "encode_pick_place_reply", "encode_pick_place_result",
]


def encode(kind: str, header: dict, body: bytes = b"") -> bytes:
    """Frame a message of ``kind``; ``header`` holds the kind's fields (not "v" or "kind").

    The message is validated exactly as :func:`framing.decode` and the typed decoders would, so
    nothing encoded here is refused on the other side. Raises ProtocolError.
    """
    data = framing.frame(kind, header, body)
    parse(data)  # validate by the receiver's rules
    return data


# -- typed messages ----------------------------------------------------------------------------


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
class TrajectoryResult:
    """Published when the execution of trajectory ``id`` ends."""

    id: str
    outcome: str  # "succeeded" | "aborted" | "stopped"
    error: str | None  # None exactly when outcome == "succeeded"
    joint_names: tuple[str, ...]
    final_position: np.ndarray  # rad, measured when execution ended
    stamp: float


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
class PickPlaceResult:
    """Published when the execution of pick_place ``id`` ends."""

    id: str
    outcome: str  # "succeeded" | "aborted" | "stopped"
    error: str | None  # None exactly when outcome == "succeeded"
    segment: int  # 1-3: executing (or just finished, if it ended at the gripper event after it)
    closed_on_object: bool | None  # after the close: does the gripper hold something; None: not closed
    joint_names: tuple[str, ...]
    final_position: np.ndarray  # rad, measured when execution ended
    started: float  # bridge clock when execution began
    stamp: float  # ... and when it ended

    @property
    def duration(self) -> float:
        """How long the bridge executed, on its own clock."""
        return self.stamp - self.started


@dataclass(frozen=True)
class Reply:
    """The answer to a gripper, stop, reset_puck query (and a failed camera/empty-scene query)."""

    ok: bool
    error: str | None = None


@dataclass(frozen=True)
class Stop:
    """Stop request: halt and hold the arm now."""

    reason: str = ""


@dataclass(frozen=True)
class Status:
    state: str  # "idle" | "executing" | "holding" | "fault"
    detail: str
    stamp: float


@dataclass(frozen=True)
class Heartbeat:
    client_id: str
    seq: int
    stamp: float  # client clock, s


class ResetPuck(NamedTuple):
    """sim/reset_puck: the puck into ``cell``, the arm set at ``arm_position`` (None: left as it is)."""

    cell: Cell
    arm_position: np.ndarray | None


@dataclass(frozen=True)
class FrameRequest:
    """Query for the latest camera frame (no fields)."""


@dataclass(frozen=True)
class EmptySceneRequest:
    """Query for an empty-scene capture (no fields; simulation bridges)."""


class Frame(NamedTuple):
    """A camera frame: H x W x 3 uint8 RGB image and its capture stamp (bridge clock, s)."""

    image: np.ndarray
    stamp: float


# Parsers: (header fields, body) -> typed object, raising ProtocolError. Shared by encode (to
# validate what it sends) and the decoders.


def _parse_joint_state(h: dict, body: bytes) -> JointState:
    f.check_fields("joint_state", h, ("names", "position", "velocity", "stamp"))
    names = f.joint_names("joint_state.names", h["names"], MAX_STATE_JOINTS)
    position = f.numbers("joint_state.position", h["position"], len(names), "names")
    velocity = f.numbers("joint_state.velocity", h["velocity"], len(names), "names")
    return _build(JointState, names=names, position=position, velocity=velocity,
                  stamp=f.stamp("joint_state.stamp", h["stamp"]))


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
    return _build(JointTrajectory, joint_names=names, times=times, **arrays)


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


def _parse_pick_place_reply(h: dict, body: bytes) -> PickPlaceReply:
    f.check_fields("pick_place_reply", h, ("id", "ok", "error"))
    ok = f.boolean("pick_place_reply.ok", h["ok"])
    return PickPlaceReply(id=f.text("pick_place_reply.id", h["id"], f.ID_PATTERN), ok=ok,
                          error=f.error_text("pick_place_reply", ok, h["error"]))


def _parse_pick_place_result(h: dict, body: bytes) -> PickPlaceResult:
    kind = "pick_place_result"
    f.check_fields(kind, h, ("id", "outcome", "error", "segment", "closed_on_object", "joint_names",
                             "final_position", "started", "stamp"))
    outcome = f.choice(f"{kind}.outcome", h["outcome"], OUTCOMES)
    segment = f.integer(f"{kind}.segment", h["segment"], 1, len(SEGMENTS))
    closed = h["closed_on_object"]
    if closed is not None:
        f.boolean(f"{kind}.closed_on_object", closed)
    if outcome == "succeeded" and (segment != len(SEGMENTS) or closed is None):
        raise ProtocolError(f"{kind}: a succeeded pick_place ran all {len(SEGMENTS)} segments and closed the "
                            f"gripper, but segment = {segment} and closed_on_object = {show(closed)}")
    names = f.joint_names(f"{kind}.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    started, stamp = f.stamp(f"{kind}.started", h["started"]), f.stamp(f"{kind}.stamp", h["stamp"])
    if stamp < started:
        raise ProtocolError(f"{kind}.stamp = {stamp!r} is before started = {started!r}")
    return PickPlaceResult(
        id=f.text(f"{kind}.id", h["id"], f.ID_PATTERN),
        outcome=outcome,
        error=f.error_text(kind, outcome == "succeeded", h["error"]),
        segment=segment,
        closed_on_object=closed,
        joint_names=names,
        final_position=f.numbers(f"{kind}.final_position", h["final_position"], len(names), "joint_names"),
        started=started,
        stamp=stamp,
    )


def _parse_trajectory_reply(h: dict, body: bytes) -> TrajectoryReply:
    f.check_fields("trajectory_reply", h, ("id", "ok", "error"))
    ok = f.boolean("trajectory_reply.ok", h["ok"])
    return TrajectoryReply(
        id=f.text("trajectory_reply.id", h["id"], f.ID_PATTERN),
        ok=ok,
        error=f.error_text("trajectory_reply", ok, h["error"]),
    )


def _parse_trajectory_result(h: dict, body: bytes) -> TrajectoryResult:
    f.check_fields("trajectory_result", h, ("id", "outcome", "error", "joint_names", "final_position", "stamp"))
    outcome = f.choice("trajectory_result.outcome", h["outcome"], OUTCOMES)
    names = f.joint_names("trajectory_result.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    return TrajectoryResult(
        id=f.text("trajectory_result.id", h["id"], f.ID_PATTERN),
        outcome=outcome,
        error=f.error_text("trajectory_result", outcome == "succeeded", h["error"]),
        joint_names=names,
        final_position=f.numbers("trajectory_result.final_position", h["final_position"], len(names),
                                "joint_names"),
        stamp=f.stamp("trajectory_result.stamp", h["stamp"]),
    )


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


def _parse_frame_request(h: dict, body: bytes) -> FrameRequest:
    f.check_fields("frame_request", h, ())
    return FrameRequest()


def _parse_empty_scene_request(h: dict, body: bytes) -> EmptySceneRequest:
    f.check_fields("empty_scene_request", h, ())
    return EmptySceneRequest()


def _image_header(kind: str, h: dict, body: bytes, images: int) -> tuple[float, list[np.ndarray]]:
    f.check_fields(kind, h, ("stamp", "height", "width", "encoding"))
    stamp = f.stamp(f"{kind}.stamp", h["stamp"])
    height = f.integer(f"{kind}.height", h["height"], 1, MAX_IMAGE_SIDE)
    width = f.integer(f"{kind}.width", h["width"], 1, MAX_IMAGE_SIDE)
    f.choice(f"{kind}.encoding", h["encoding"], ENCODINGS)
    size = height * width * 3
    if len(body) != images * size:
        what = "a" if images == 1 else f"{images}"
        raise ProtocolError(
            f"{kind} body is {len(body)} bytes; {what} {height} x {width} rgb8 image"
            f"{'s' if images > 1 else ''} take{'s' if images == 1 else ''} {images * size}"
        )
    pixels = np.frombuffer(body, dtype=np.uint8)
    return stamp, [pixels[i * size:(i + 1) * size].reshape(height, width, 3).copy() for i in range(images)]


def _parse_frame(h: dict, body: bytes) -> Frame:
    stamp, (image,) = _image_header("frame", h, body, 1)
    return Frame(image=image, stamp=stamp)


def _parse_empty_scene(h: dict, body: bytes) -> EmptyScene:
    stamp, (grid_image, background) = _image_header("empty_scene", h, body, 2)
    return _build(EmptyScene, grid_image=grid_image, background=background, stamp=stamp)


def _parse_status(h: dict, body: bytes) -> Status:
    f.check_fields("status", h, ("state", "detail", "stamp"))
    return Status(
        state=f.choice("status.state", h["state"], STATES),
        detail=f.text("status.detail", h["detail"]),
        stamp=f.stamp("status.stamp", h["stamp"]),
    )


def _parse_heartbeat(h: dict, body: bytes) -> Heartbeat:
    f.check_fields("heartbeat", h, ("client_id", "seq", "stamp"))
    return Heartbeat(
        client_id=f.text("heartbeat.client_id", h["client_id"], f.ID_PATTERN),
        seq=f.integer("heartbeat.seq", h["seq"], 0, MAX_SEQ),
        stamp=f.stamp("heartbeat.stamp", h["stamp"]),
    )


def _parse_reset_puck(h: dict, body: bytes) -> ResetPuck:
    f.check_fields("reset_puck", h, ("cell", "arm_position"))
    cell = h["cell"]
    if not isinstance(cell, list) or len(cell) != 2:
        raise ProtocolError(f"reset_puck.cell must be an array [x, y], got {json_type(cell)} {show(cell)}")
    x, y = (f.integer(f"reset_puck.cell[{i}]", v, -MAX_CELL_COORDINATE, MAX_CELL_COORDINATE)
            for i, v in enumerate(cell))
    arm = h["arm_position"]
    if arm is not None:
        if not isinstance(arm, list) or not 1 <= len(arm) <= MAX_TRAJECTORY_JOINTS:
            raise ProtocolError(f"reset_puck.arm_position must be null or an array of 1 to {MAX_TRAJECTORY_JOINTS} numbers, "
                                f"got {json_type(arm)} {show(arm)}")
        arm = np.array([f.number(f"reset_puck.arm_position[{i}]", v) for i, v in enumerate(arm)], dtype=float)
    return ResetPuck(Cell(x, y), arm)


def _build(cls, **kwargs):
    """Construct a core.types object; its own checks become ProtocolErrors."""
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as error:
        raise ProtocolError(f"invalid {cls.__name__}: {error}") from None


_PARSERS: dict[str, Callable[[dict, bytes], Any]] = {
    "joint_state": _parse_joint_state,
    "trajectory": _parse_trajectory,
    "trajectory_reply": _parse_trajectory_reply,
    "trajectory_result": _parse_trajectory_result,
    "gripper": _parse_gripper,
    "stop": _parse_stop,
    "reply": _parse_reply,
    "frame_request": _parse_frame_request,
    "frame": _parse_frame,
    "status": _parse_status,
    "heartbeat": _parse_heartbeat,
    "reset_puck": _parse_reset_puck,
    "empty_scene_request": _parse_empty_scene_request,
    "empty_scene": _parse_empty_scene,
    "pick_place": _parse_pick_place,
    "pick_place_reply": _parse_pick_place_reply,
    "pick_place_result": _parse_pick_place_result,
}
assert set(_PARSERS) == set(framing.KINDS)


def parse(data, max_bytes: int | None = None):
    """Decode a message of any kind into its typed object (JointState, Frame, Reply, ...).

    Kind -> type: joint_state JointState, trajectory TrajectoryCommand, trajectory_reply
    TrajectoryReply, trajectory_result TrajectoryResult, gripper GripperCommand, stop Stop,
    reply Reply, frame_request FrameRequest, frame Frame, status Status, heartbeat Heartbeat,
    reset_puck Cell, empty_scene_request EmptySceneRequest, empty_scene EmptyScene, pick_place
    PickPlaceCommand, pick_place_reply PickPlaceReply, pick_place_result PickPlaceResult.
    """
    message = framing.decode(data, max_bytes)
    return _PARSERS[message.kind](message.header, message.body)


def _decoder(kind: str):
    def decode_kind(data, max_bytes: int | None = None):
        message = framing.decode(data, max_bytes, expect=kind)
        return _PARSERS[kind](message.header, message.body)

    decode_kind.__name__ = f"decode_{kind}"
    decode_kind.__qualname__ = decode_kind.__name__
    decode_kind.__doc__ = f"Decode a {kind!r} message; raise ProtocolError if it is anything else."
    return decode_kind


decode_joint_state = _decoder("joint_state")
decode_trajectory = _decoder("trajectory")
decode_trajectory_reply = _decoder("trajectory_reply")
decode_trajectory_result = _decoder("trajectory_result")
decode_gripper = _decoder("gripper")
decode_stop = _decoder("stop")
decode_reply = _decoder("reply")
decode_frame_request = _decoder("frame_request")
decode_frame = _decoder("frame")
decode_status = _decoder("status")
decode_heartbeat = _decoder("heartbeat")
decode_reset_puck = _decoder("reset_puck")
decode_empty_scene_request = _decoder("empty_scene_request")
decode_empty_scene = _decoder("empty_scene")
decode_pick_place = _decoder("pick_place")
decode_pick_place_reply = _decoder("pick_place_reply")
decode_pick_place_result = _decoder("pick_place_result")


def decode_trajectory_answer(data, max_bytes: int | None = None) -> TrajectoryReply | Reply:
    """A trajectory query's answer: a TrajectoryReply, or a Reply with ok false (a request too
    malformed to carry an id)."""
    return _decode_one_of(data, max_bytes, "trajectory_reply")


def decode_pick_place_answer(data, max_bytes: int | None = None) -> PickPlaceReply | Reply:
    """A pick_place query's answer: a PickPlaceReply, or a Reply with ok false (a request too
    malformed to carry an id)."""
    return _decode_one_of(data, max_bytes, "pick_place_reply")


def decode_frame_answer(data, max_bytes: int | None = None) -> Frame | Reply:
    """A camera query's answer: a Frame, or a Reply with ok false (no frame to give)."""
    return _decode_one_of(data, max_bytes, "frame")


def decode_empty_scene_answer(data, max_bytes: int | None = None) -> EmptyScene | Reply:
    """An empty-scene query's answer: an EmptyScene, or a Reply with ok false."""
    return _decode_one_of(data, max_bytes, "empty_scene")


def _decode_one_of(data, max_bytes, kind: str):
    message = framing.decode(data, max_bytes if max_bytes is not None else framing.max_message_bytes(kind))
    if message.kind not in (kind, "reply"):
        raise ProtocolError(f"expected a {kind!r} or 'reply' message, got a {message.kind!r} message")
    result = _PARSERS[message.kind](message.header, message.body)
    if isinstance(result, Reply) and result.ok:
        raise ProtocolError(
            f"the answer to a {kind} query must be a {kind!r} message when ok, got a 'reply' with ok true")
    return result


# -- typed encoders ----------------------------------------------------------------------------


def _require(value, cls, what: str):
    if not isinstance(value, cls):
        raise ProtocolError(f"expected {what}, got {type(value).__name__}")
    return value


def encode_joint_state(state: JointState) -> bytes:
    _require(state, JointState, "a JointState")
    return encode("joint_state", {
        "names": list(state.names),
        "position": f.finite_list("joint_state.position", state.position),
        "velocity": f.finite_list("joint_state.velocity", state.velocity),
        "stamp": float(state.stamp),
    })


def new_request_id() -> str:
    """A fresh trajectory request id (a UUID4 string)."""
    return str(uuid.uuid4())


def encode_trajectory(request_id: str, trajectory: JointTrajectory) -> bytes:
    """A trajectory request; the body holds times, positions, velocities, accelerations."""
    _require(trajectory, JointTrajectory, "a JointTrajectory")
    n, j = len(trajectory.times), len(trajectory.joint_names)
    body = _trajectory_body(trajectory)
    assert len(body) == n * (1 + 3 * j) * 8
    return encode("trajectory", {"id": request_id, "joint_names": list(trajectory.joint_names), "points": n},
                  body)


def encode_trajectory_reply(request_id: str, ok: bool, error: str | None = None) -> bytes:
    """Accepted (``ok``) or refused with ``error`` (clipped to MAX_TEXT_CHARS)."""
    return encode("trajectory_reply", {"id": request_id, "ok": ok,
                                       "error": None if error is None else f.clip(error)})


def encode_trajectory_result(result: TrajectoryResult) -> bytes:
    _require(result, TrajectoryResult, "a TrajectoryResult")
    return encode("trajectory_result", {
        "id": result.id,
        "outcome": result.outcome,
        "error": None if result.error is None else f.clip(result.error),
        "joint_names": list(result.joint_names),
        "final_position": f.finite_list("trajectory_result.final_position", result.final_position),
        "stamp": float(result.stamp),
    })


def encode_pick_place(request_id: str, segments) -> bytes:
    """A pick-and-place request: the three segments (``PickPlacePlan.segments()``), one body."""
    segments = tuple(segments)
    if len(segments) != len(SEGMENTS):
        raise ProtocolError(f"a pick_place has {len(SEGMENTS)} segments ({', '.join(SEGMENTS)}), got {len(segments)}")
    for segment in segments:
        _require(segment, JointTrajectory, "a JointTrajectory per segment")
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


def encode_pick_place_result(result: PickPlaceResult) -> bytes:
    _require(result, PickPlaceResult, "a PickPlaceResult")
    return encode("pick_place_result", {
        "id": result.id,
        "outcome": result.outcome,
        "error": None if result.error is None else f.clip(result.error),
        "segment": result.segment,
        "closed_on_object": result.closed_on_object,
        "joint_names": list(result.joint_names),
        "final_position": f.finite_list("pick_place_result.final_position", result.final_position),
        "started": float(result.started),
        "stamp": float(result.stamp),
    })


def encode_gripper(command: GripperCommand) -> bytes:
    _require(command, GripperCommand, "a GripperCommand")
    return encode("gripper", {"position": float(command.position)})


def encode_stop(reason: str = "") -> bytes:
    return encode("stop", {"reason": f.clip(reason)})


def encode_reply(ok: bool, error: str | None = None) -> bytes:
    return encode("reply", {"ok": ok, "error": None if error is None else f.clip(error)})


def encode_frame_request() -> bytes:
    return encode("frame_request", {})


def _image_message(kind: str, images: list[np.ndarray], stamp: float) -> bytes:
    for image in images:
        if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
                and image.dtype == np.uint8):
            raise ProtocolError(f"{kind} image must be H x W x 3 uint8, got {getattr(image, 'shape', None)} "
                                f"{getattr(image, 'dtype', type(image).__name__)}")
    height, width = images[0].shape[:2]
    return encode(kind, {"stamp": float(stamp), "height": int(height), "width": int(width), "encoding": "rgb8"},
                  b"".join(np.ascontiguousarray(image).tobytes() for image in images))


def encode_frame(image: np.ndarray, stamp: float) -> bytes:
    """An rgb8 frame: row-major H x W x 3 bytes, top row first."""
    return _image_message("frame", [image], stamp)


def encode_status(status: Status) -> bytes:
    _require(status, Status, "a Status")
    return encode("status", {"state": status.state, "detail": f.clip(status.detail), "stamp": float(status.stamp)})


def encode_heartbeat(heartbeat: Heartbeat) -> bytes:
    _require(heartbeat, Heartbeat, "a Heartbeat")
    return encode("heartbeat", {"client_id": heartbeat.client_id, "seq": heartbeat.seq,
                                "stamp": float(heartbeat.stamp)})


def encode_reset_puck(cell: Cell, arm_position=None) -> bytes:
    """The puck into ``cell``; the arm set at ``arm_position`` (the arm's joints, in trajectory
    order), or left where it is (None)."""
    _require(cell, Cell, "a Cell")
    arm = None if arm_position is None else f.finite_list("reset_puck.arm_position", arm_position)
    return encode("reset_puck", {"cell": [cell.x, cell.y], "arm_position": arm})


def encode_empty_scene_request() -> bytes:
    return encode("empty_scene_request", {})


def encode_empty_scene(scene: EmptyScene) -> bytes:
    """Both images in one body: grid_image, then background (same size, rgb8)."""
    _require(scene, EmptyScene, "an EmptyScene")
    return _image_message("empty_scene", [scene.grid_image, scene.background], scene.stamp)


