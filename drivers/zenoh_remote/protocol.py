"""Wire protocol, version 1, between the stack (client) and a bridge next to a robot.

The client plans motion and sends timed joint trajectories; the bridge executes them (as a
FollowJointTrajectory server would), streams joint states and status, and serves camera frames.
Both sides talk over Zenoh, but nothing here imports Zenoh: this module turns plain data
(``drivers.types``) into bytes and back, and holds the safety check a bridge applies before it
moves. It needs only numpy, the standard library and this repository's plain-data modules
(``drivers.types``, ``drivers.errors``, ``lfp.grid``), so a bridge can vendor the four files.
``docs/zenoh_protocol.md`` is the specification; this module is its reference implementation.

Message layout (all integers big-endian)::

    offset 0   4 bytes   magic b"LFP1"
    offset 4   4 bytes   header length H (uint32)
    offset 8   H bytes   header: a UTF-8 JSON object {"v": 1, "kind": ..., <fields of the kind>}
    offset 8+H rest      body (raw bytes; only "trajectory", "frame" and "empty_scene" have one)

Every decoder validates completely and raises :class:`ProtocolError` saying what is wrong; a
bridge can put ``str(error)`` into its error reply as it is. :func:`check_trajectory_command`
raises :class:`CommandRefused` for a well-formed trajectory that must not be executed.
"""

from __future__ import annotations

import json
import math
import re
import struct
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from drivers.errors import CommandRefusedError
from drivers.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from lfp.grid import Cell

if TYPE_CHECKING:  # the bridge passes a JointLimits; importing it here would pull in ruckig
    from drivers.motion.trajectory import JointLimits

PROTOCOL_VERSION = 1
MAGIC = b"LFP1"
PREFIX_BYTES = 8  # magic + header length

ROBOT_ID_PATTERN = r"[A-Za-z0-9_-]{1,64}"
ID_PATTERN = ROBOT_ID_PATTERN  # request ids (a str(uuid.uuid4()) fits) and client ids
JOINT_NAME_PATTERN = r"[A-Za-z0-9_./-]{1,64}"

MiB = 1 << 20
MAX_HEADER_BYTES = 1 * MiB
MAX_TEXT_CHARS = 4096  # error, detail and reason strings
MAX_STATE_JOINTS = 64
MAX_TRAJECTORY_JOINTS = 16
MAX_TRAJECTORY_POINTS = 20_000
MAX_IMAGE_SIDE = 4096
MAX_CELL_COORDINATE = 10_000
MAX_SEQ = 2**53 - 1  # exactly representable in every JSON implementation
MAX_JSON_INT_DIGITS = 30

DEFAULT_MAX_BYTES = 4 * MiB
# Largest message accepted per kind: a 4096 x 4096 rgb8 frame is 48 MiB, an empty scene two of
# them, the largest trajectory (20,000 points x 16 joints, float64) about 7.5 MiB.
MAX_MESSAGE_BYTES = {
    "frame": 64 * MiB,
    "empty_scene": 128 * MiB,
    "trajectory": 16 * MiB,
}

KINDS = (
    "joint_state",
    "trajectory",
    "trajectory_reply",
    "trajectory_result",
    "gripper",
    "stop",
    "reply",
    "frame_request",
    "frame",
    "status",
    "heartbeat",
    "reset_puck",
    "empty_scene_request",
    "empty_scene",
)
BODY_KINDS = frozenset({"trajectory", "frame", "empty_scene"})
OUTCOMES = ("succeeded", "aborted", "stopped")
STATES = ("idle", "executing", "holding", "fault")
ENCODINGS = ("rgb8",)

TRAJECTORY_DTYPE = np.dtype("<f8")  # trajectory bodies: little-endian IEEE 754 float64

# Safety check defaults (see check_trajectory_command).
MAX_TRAJECTORY_DURATION_S = 120.0
VELOCITY_SLACK = 0.05


class ProtocolError(ValueError):
    """A message that is not protocol version 1, or not well formed; the text says why."""


class CommandRefused(CommandRefusedError):
    """A well-formed command the bridge must not execute (over a limit, discontinuous, ...)."""


def max_message_bytes(kind: str) -> int:
    """The largest message of ``kind`` a decoder accepts by default."""
    return MAX_MESSAGE_BYTES.get(kind, DEFAULT_MAX_BYTES)


# -- key expressions ---------------------------------------------------------------------------


def check_robot_id(robot_id) -> str:
    """Return ``robot_id`` if it matches ROBOT_ID_PATTERN, else raise ProtocolError naming it."""
    if not isinstance(robot_id, str) or re.fullmatch(ROBOT_ID_PATTERN, robot_id) is None:
        raise ProtocolError(
            f"invalid robot id {_show(robot_id)}: it must match {ROBOT_ID_PATTERN} "
            "(1-64 letters, digits, '_' or '-')"
        )
    return robot_id


@dataclass(frozen=True)
class Keys:
    """Every key expression of one robot, all under ``lfp/<robot_id>/``.

    Who declares what (P: publication, Q: queryable, L: liveliness token):
    bridge: alive (L), status (P), joint_states (P), trajectory_result (P), camera, trajectory,
    gripper, stop, sim_reset_puck, sim_empty_scene (Q; the last two only on simulation bridges);
    client: heartbeat (P).
    """

    robot_id: str

    def __post_init__(self) -> None:
        check_robot_id(self.robot_id)

    @property
    def prefix(self) -> str:
        return f"lfp/{self.robot_id}"

    @property
    def all(self) -> str:
        """Matches every key of this robot (for access control rules)."""
        return f"{self.prefix}/**"

    @property
    def alive(self) -> str:
        return f"{self.prefix}/bridge/alive"

    @property
    def status(self) -> str:
        return f"{self.prefix}/bridge/status"

    @property
    def joint_states(self) -> str:
        return f"{self.prefix}/arm/joint_states"

    @property
    def camera(self) -> str:
        return f"{self.prefix}/camera/overhead"

    @property
    def trajectory(self) -> str:
        return f"{self.prefix}/arm/trajectory"

    @property
    def trajectory_result(self) -> str:
        return f"{self.prefix}/arm/trajectory/result"

    @property
    def gripper(self) -> str:
        return f"{self.prefix}/arm/gripper"

    @property
    def stop(self) -> str:
        return f"{self.prefix}/arm/stop"

    @property
    def heartbeat(self) -> str:
        return f"{self.prefix}/client/heartbeat"

    @property
    def sim_reset_puck(self) -> str:
        return f"{self.prefix}/sim/reset_puck"

    @property
    def sim_empty_scene(self) -> str:
        return f"{self.prefix}/sim/empty_scene"

    def as_dict(self) -> dict[str, str]:
        """Name -> key expression, for every key of the protocol."""
        return {name: getattr(self, name) for name in KEY_NAMES}


KEY_NAMES = (
    "alive", "status", "joint_states", "camera", "trajectory", "trajectory_result", "gripper",
    "stop", "heartbeat", "sim_reset_puck", "sim_empty_scene",
)


def zenoh_config(role: str, port: int, host: str = "127.0.0.1") -> dict:
    """The default Zenoh configuration, as a dict for ``zenoh.Config.from_json5(json.dumps(...))``.

    Peer mode, loopback TCP only, no multicast or gossip scouting: the bridge (``role="bridge"``)
    listens on tcp/<host>:<port>, the client (``role="client"``) connects there.
    """
    if role not in ("bridge", "client"):
        raise ValueError(f"role must be 'bridge' or 'client', got {role!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port must be an int in 1..65535, got {port!r}")
    endpoint = [f"tcp/{host}:{port}"]
    return {
        "mode": "peer",
        "listen": {"endpoints": endpoint if role == "bridge" else []},
        "connect": {"endpoints": endpoint if role == "client" else []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }


# -- framing -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """One decoded message: its kind, its header fields (without "v" and "kind"), its body."""

    kind: str
    header: dict
    body: bytes = b""


def encode(kind: str, header: dict, body: bytes = b"") -> bytes:
    """Frame a message of ``kind``; ``header`` holds the kind's fields (not "v" or "kind").

    The message is validated exactly as :func:`decode` and the typed decoders would, so nothing
    encoded here is refused on the other side. Raises ProtocolError.
    """
    _check_kind(kind)
    if not isinstance(header, dict):
        raise ProtocolError(f"header must be a dict, got {type(header).__name__}")
    for reserved in ("v", "kind"):
        if reserved in header:
            raise ProtocolError(f"header must not contain {reserved!r}: encode adds it")
    if not isinstance(body, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"body must be bytes, got {type(body).__name__}")
    try:
        text = json.dumps(
            {"v": PROTOCOL_VERSION, "kind": kind, **header},
            allow_nan=False,
            separators=(",", ":"),
        )
    except (TypeError, ValueError) as error:  # NaN/inf, numpy ints, other objects
        raise ProtocolError(f"{kind} header cannot be sent as JSON: {error}") from None
    header_bytes = text.encode("utf-8")
    data = b"".join([MAGIC, struct.pack(">I", len(header_bytes)), header_bytes, bytes(body)])
    parse(data)  # validate by the receiver's rules
    return data


def decode(data, max_bytes: int | None = None, expect: str | None = None) -> Message:
    """Split ``data`` into a :class:`Message`, checking the framing, version and kind.

    ``max_bytes`` defaults to :func:`max_message_bytes` of the message's kind (of ``expect`` when
    given, which must then be the message's kind). Field contents are checked by the typed
    decoders (or :func:`parse`). Raises ProtocolError.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ProtocolError(f"a message must be bytes, got {type(data).__name__}")
    if expect is not None:
        _check_kind(expect)
    try:
        view = memoryview(data).cast("B")
    except TypeError as error:  # a non-contiguous buffer
        raise ProtocolError(f"a message must be a contiguous byte buffer: {error}") from None
    size = len(view)
    limit = max_bytes
    if limit is None:
        limit = max_message_bytes(expect) if expect else max(MAX_MESSAGE_BYTES.values())
    if size > limit:
        raise ProtocolError(f"message of {size} bytes is over the limit of {limit} bytes")
    if size < PREFIX_BYTES:
        raise ProtocolError(
            f"truncated message: {size} bytes, but magic and header length alone take {PREFIX_BYTES}"
        )
    if view[:4] != MAGIC:
        raise ProtocolError(f"wrong magic {bytes(view[:4])!r}: expected {MAGIC!r} (not an LFP message)")
    (header_length,) = struct.unpack(">I", view[4:8])
    if header_length > MAX_HEADER_BYTES:
        raise ProtocolError(f"header length {header_length} is over the limit of {MAX_HEADER_BYTES} bytes")
    if PREFIX_BYTES + header_length > size:
        raise ProtocolError(
            f"header length {header_length} runs past the end of the {size}-byte message (truncated?)"
        )
    header = _load_header(bytes(view[PREFIX_BYTES:PREFIX_BYTES + header_length]))
    kind = header.pop("kind")
    if expect is not None and kind != expect:
        raise ProtocolError(f"expected a {expect!r} message, got a {kind!r} message")
    if max_bytes is None and size > max_message_bytes(kind):
        raise ProtocolError(
            f"{kind} message of {size} bytes is over the limit of {max_message_bytes(kind)} bytes"
        )
    body = bytes(view[PREFIX_BYTES + header_length:])
    if body and kind not in BODY_KINDS:
        raise ProtocolError(f"a {kind!r} message has no body, but {len(body)} bytes follow its header")
    return Message(kind=kind, header=header, body=body)


def _load_header(raw: bytes) -> dict:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ProtocolError(f"header is not UTF-8: {error}") from None
    try:
        header = json.loads(
            text,
            parse_constant=_refuse_constant,
            parse_float=_parse_float,
            parse_int=_parse_int,
            object_pairs_hook=_unique_object,
        )
    except ProtocolError:
        raise
    except RecursionError:
        raise ProtocolError("header is not valid JSON: nested too deeply") from None
    except ValueError as error:  # JSONDecodeError, int conversion limits
        raise ProtocolError(f"header is not valid JSON: {error}") from None
    if not isinstance(header, dict):
        raise ProtocolError(f"header must be a JSON object, got {_json_type(header)}")
    if "v" not in header:
        raise ProtocolError(
            f"header has no protocol version 'v' (this side speaks version {PROTOCOL_VERSION})"
        )
    version = header.pop("v")
    if isinstance(version, bool) or not isinstance(version, int) or version != PROTOCOL_VERSION:
        raise ProtocolError(
            f"protocol version {_show(version)} received; this side speaks version {PROTOCOL_VERSION}"
        )
    if "kind" not in header:
        raise ProtocolError("header has no message 'kind'")
    _check_kind(header["kind"])
    return header


def _refuse_constant(name: str):
    raise ProtocolError(f"header contains {name}: numbers must be finite")


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ProtocolError(f"header contains the number {_show(text)}, which is not finite as a double")
    return value


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_JSON_INT_DIGITS:
        raise ProtocolError(f"header contains an integer of {digits} digits (at most {MAX_JSON_INT_DIGITS})")
    return int(text)


def _unique_object(pairs) -> dict:
    result = {}
    for key, value in pairs:
        if key in result:
            raise ProtocolError(f"header has the field {_show(key)} twice")
        result[key] = value
    return result


def _check_kind(kind) -> None:
    if not isinstance(kind, str) or kind not in KINDS:
        raise ProtocolError(f"unknown message kind {_show(kind)} (known: {', '.join(KINDS)})")


# -- field validation --------------------------------------------------------------------------


def _show(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _json_type(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _fields(kind: str, header: dict, names: tuple[str, ...]) -> None:
    """The header must hold exactly ``names``."""
    for name in names:
        if name not in header:
            raise ProtocolError(f"{kind} header is missing the field {name!r}")
    extra = sorted(set(header) - set(names))
    if extra:
        raise ProtocolError(
            f"{kind} header has unknown field(s) {', '.join(_show(k) for k in extra)} "
            f"(expected {', '.join(names)})"
        )


def _number(path: str, value, low: float | None = None, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProtocolError(f"{path} must be a number, got {_json_type(value)} {_show(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise ProtocolError(f"{path} = {_show(value)} is too large") from None
    if not math.isfinite(number):
        raise ProtocolError(f"{path} is {number}, not a finite number")
    if low is not None and number < low:
        raise ProtocolError(f"{path} = {number!r} is below {low}")
    if high is not None and number > high:
        raise ProtocolError(f"{path} = {number!r} is above {high}")
    return number


def _stamp(path: str, value) -> float:
    return _number(path, value, low=0.0)


def _integer(path: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{path} must be an integer, got {_json_type(value)} {_show(value)}")
    if not low <= value <= high:
        raise ProtocolError(f"{path} = {value} is outside [{low}, {high}]")
    return value


def _boolean(path: str, value) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(f"{path} must be true or false, got {_json_type(value)} {_show(value)}")
    return value


def _string(path: str, value, pattern: str | None = None, max_chars: int = MAX_TEXT_CHARS) -> str:
    if not isinstance(value, str):
        raise ProtocolError(f"{path} must be a string, got {_json_type(value)} {_show(value)}")
    if pattern is not None and re.fullmatch(pattern, value) is None:
        length = f" ({len(value)} characters)" if len(value) > 64 else ""
        raise ProtocolError(f"{path} = {_show(value)}{length} does not match {pattern}")
    if len(value) > max_chars:
        raise ProtocolError(f"{path} has {len(value)} characters, over the limit of {max_chars}")
    return value


def _choice(path: str, value, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ProtocolError(f"{path} must be one of {', '.join(choices)}; got {_show(value)}")
    return value


def _error_text(kind: str, ok: bool, error) -> str | None:
    """``error`` is null exactly when the outcome is good, else a non-empty reason."""
    if ok:
        if error is not None:
            raise ProtocolError(f"{kind}.error must be null when the outcome is good, got {_show(error)}")
        return None
    if error is None:
        raise ProtocolError(f"{kind}.error is null, but a failure must say why")
    text = _string(f"{kind}.error", error)
    if not text:
        raise ProtocolError(f"{kind}.error is empty, but a failure must say why")
    return text


def _names(path: str, value, max_count: int) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise ProtocolError(f"{path} must be an array of joint names, got {_json_type(value)}")
    if not 1 <= len(value) <= max_count:
        raise ProtocolError(f"{path} has {len(value)} names; 1 to {max_count} are allowed")
    names = tuple(_string(f"{path}[{i}]", name, JOINT_NAME_PATTERN) for i, name in enumerate(value))
    if len(set(names)) != len(names):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        raise ProtocolError(f"{path} names joint(s) {', '.join(duplicates)} more than once")
    return names


def _numbers(path: str, value, length: int, length_of: str) -> np.ndarray:
    if not isinstance(value, list):
        raise ProtocolError(f"{path} must be an array of numbers, got {_json_type(value)}")
    if len(value) != length:
        raise ProtocolError(f"{path} has {len(value)} values but {length_of} has {length}")
    return np.array([_number(f"{path}[{i}]", v) for i, v in enumerate(value)], dtype=float)


def _clip(text: str) -> str:
    """Shorten a free-text field to what the protocol carries."""
    text = str(text)
    return text if len(text) <= MAX_TEXT_CHARS else text[: MAX_TEXT_CHARS - 3] + "..."


def _finite_list(path: str, values) -> list[float]:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ProtocolError(f"{path} contains NaN or infinite values")
    return array.tolist()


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
    _fields("joint_state", h, ("names", "position", "velocity", "stamp"))
    names = _names("joint_state.names", h["names"], MAX_STATE_JOINTS)
    position = _numbers("joint_state.position", h["position"], len(names), "names")
    velocity = _numbers("joint_state.velocity", h["velocity"], len(names), "names")
    return _build(JointState, names=names, position=position, velocity=velocity,
                  stamp=_stamp("joint_state.stamp", h["stamp"]))


def _parse_trajectory(h: dict, body: bytes) -> TrajectoryCommand:
    _fields("trajectory", h, ("id", "joint_names", "points"))
    request_id = _string("trajectory.id", h["id"], ID_PATTERN)
    names = _names("trajectory.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    n = _integer("trajectory.points", h["points"], 1, MAX_TRAJECTORY_POINTS)
    j = len(names)
    expected = n * (1 + 3 * j) * TRAJECTORY_DTYPE.itemsize
    if len(body) != expected:
        raise ProtocolError(
            f"trajectory body is {len(body)} bytes; {n} points of {j} joints take {expected} "
            f"(times, positions, velocities, accelerations as float64)"
        )
    values = np.frombuffer(body, dtype=TRAJECTORY_DTYPE).astype(float)
    times = values[:n]
    arrays = {}
    for k, name in enumerate(("positions", "velocities", "accelerations")):
        start = n + k * n * j
        arrays[name] = values[start:start + n * j].reshape(n, j)
    for name, array in (("times", times), *arrays.items()):
        bad = np.argwhere(~np.isfinite(array))
        if len(bad):
            index = ", ".join(str(int(i)) for i in bad[0])
            raise ProtocolError(f"trajectory {name}[{index}] is {array[tuple(bad[0])]}, not a finite number")
    if abs(times[0]) > 1e-9:
        raise ProtocolError(f"trajectory times must start at 0, got times[0] = {float(times[0]):.9g}")
    steps = np.flatnonzero(np.diff(times) <= 0)
    if len(steps):
        i = int(steps[0])
        raise ProtocolError(
            f"trajectory times must increase strictly: times[{i + 1}] = {float(times[i + 1]):.9g} "
            f"follows times[{i}] = {float(times[i]):.9g}"
        )
    trajectory = _build(JointTrajectory, joint_names=names, times=times, **arrays)
    return TrajectoryCommand(id=request_id, trajectory=trajectory)


def _parse_trajectory_reply(h: dict, body: bytes) -> TrajectoryReply:
    _fields("trajectory_reply", h, ("id", "ok", "error"))
    ok = _boolean("trajectory_reply.ok", h["ok"])
    return TrajectoryReply(
        id=_string("trajectory_reply.id", h["id"], ID_PATTERN),
        ok=ok,
        error=_error_text("trajectory_reply", ok, h["error"]),
    )


def _parse_trajectory_result(h: dict, body: bytes) -> TrajectoryResult:
    _fields("trajectory_result", h, ("id", "outcome", "error", "joint_names", "final_position", "stamp"))
    outcome = _choice("trajectory_result.outcome", h["outcome"], OUTCOMES)
    names = _names("trajectory_result.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    return TrajectoryResult(
        id=_string("trajectory_result.id", h["id"], ID_PATTERN),
        outcome=outcome,
        error=_error_text("trajectory_result", outcome == "succeeded", h["error"]),
        joint_names=names,
        final_position=_numbers("trajectory_result.final_position", h["final_position"], len(names),
                                "joint_names"),
        stamp=_stamp("trajectory_result.stamp", h["stamp"]),
    )


def _parse_gripper(h: dict, body: bytes) -> GripperCommand:
    _fields("gripper", h, ("position",))
    return GripperCommand(position=_number("gripper.position", h["position"], 0.0, 1.0))


def _parse_stop(h: dict, body: bytes) -> Stop:
    _fields("stop", h, ("reason",))
    return Stop(reason=_string("stop.reason", h["reason"]))


def _parse_reply(h: dict, body: bytes) -> Reply:
    _fields("reply", h, ("ok", "error"))
    ok = _boolean("reply.ok", h["ok"])
    return Reply(ok=ok, error=_error_text("reply", ok, h["error"]))


def _parse_frame_request(h: dict, body: bytes) -> FrameRequest:
    _fields("frame_request", h, ())
    return FrameRequest()


def _parse_empty_scene_request(h: dict, body: bytes) -> EmptySceneRequest:
    _fields("empty_scene_request", h, ())
    return EmptySceneRequest()


def _image_header(kind: str, h: dict, body: bytes, images: int) -> tuple[float, list[np.ndarray]]:
    _fields(kind, h, ("stamp", "height", "width", "encoding"))
    stamp = _stamp(f"{kind}.stamp", h["stamp"])
    height = _integer(f"{kind}.height", h["height"], 1, MAX_IMAGE_SIDE)
    width = _integer(f"{kind}.width", h["width"], 1, MAX_IMAGE_SIDE)
    _choice(f"{kind}.encoding", h["encoding"], ENCODINGS)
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
    _fields("status", h, ("state", "detail", "stamp"))
    return Status(
        state=_choice("status.state", h["state"], STATES),
        detail=_string("status.detail", h["detail"]),
        stamp=_stamp("status.stamp", h["stamp"]),
    )


def _parse_heartbeat(h: dict, body: bytes) -> Heartbeat:
    _fields("heartbeat", h, ("client_id", "seq", "stamp"))
    return Heartbeat(
        client_id=_string("heartbeat.client_id", h["client_id"], ID_PATTERN),
        seq=_integer("heartbeat.seq", h["seq"], 0, MAX_SEQ),
        stamp=_stamp("heartbeat.stamp", h["stamp"]),
    )


def _parse_reset_puck(h: dict, body: bytes) -> Cell:
    _fields("reset_puck", h, ("cell",))
    cell = h["cell"]
    if not isinstance(cell, list) or len(cell) != 2:
        raise ProtocolError(f"reset_puck.cell must be an array [x, y], got {_json_type(cell)} {_show(cell)}")
    x, y = (_integer(f"reset_puck.cell[{i}]", v, -MAX_CELL_COORDINATE, MAX_CELL_COORDINATE)
            for i, v in enumerate(cell))
    return Cell(x, y)


def _build(cls, **kwargs):
    """Construct a drivers.types object; its own checks become ProtocolErrors."""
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
}
assert set(_PARSERS) == set(KINDS)


def parse(data, max_bytes: int | None = None):
    """Decode a message of any kind into its typed object (JointState, Frame, Reply, ...).

    Kind -> type: joint_state JointState, trajectory TrajectoryCommand, trajectory_reply
    TrajectoryReply, trajectory_result TrajectoryResult, gripper GripperCommand, stop Stop,
    reply Reply, frame_request FrameRequest, frame Frame, status Status, heartbeat Heartbeat,
    reset_puck Cell, empty_scene_request EmptySceneRequest, empty_scene EmptyScene.
    """
    message = decode(data, max_bytes)
    return _PARSERS[message.kind](message.header, message.body)


def _decoder(kind: str):
    def decode_kind(data, max_bytes: int | None = None):
        message = decode(data, max_bytes, expect=kind)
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


def decode_trajectory_answer(data, max_bytes: int | None = None) -> TrajectoryReply | Reply:
    """A trajectory query's answer: a TrajectoryReply, or a Reply with ok false (a request too
    malformed to carry an id)."""
    return _decode_one_of(data, max_bytes, "trajectory_reply")


def decode_frame_answer(data, max_bytes: int | None = None) -> Frame | Reply:
    """A camera query's answer: a Frame, or a Reply with ok false (no frame to give)."""
    return _decode_one_of(data, max_bytes, "frame")


def decode_empty_scene_answer(data, max_bytes: int | None = None) -> EmptyScene | Reply:
    """An empty-scene query's answer: an EmptyScene, or a Reply with ok false."""
    return _decode_one_of(data, max_bytes, "empty_scene")


def _decode_one_of(data, max_bytes, kind: str):
    message = decode(data, max_bytes if max_bytes is not None else max_message_bytes(kind))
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
        "position": _finite_list("joint_state.position", state.position),
        "velocity": _finite_list("joint_state.velocity", state.velocity),
        "stamp": float(state.stamp),
    })


def new_request_id() -> str:
    """A fresh trajectory request id (a UUID4 string)."""
    return str(uuid.uuid4())


def encode_trajectory(request_id: str, trajectory: JointTrajectory) -> bytes:
    """A trajectory request; the body holds times, positions, velocities, accelerations."""
    _require(trajectory, JointTrajectory, "a JointTrajectory")
    n, j = len(trajectory.times), len(trajectory.joint_names)
    body = np.concatenate([
        trajectory.times, trajectory.positions.ravel(), trajectory.velocities.ravel(),
        trajectory.accelerations.ravel(),
    ]).astype(TRAJECTORY_DTYPE).tobytes()
    assert len(body) == n * (1 + 3 * j) * 8
    return encode("trajectory", {"id": request_id, "joint_names": list(trajectory.joint_names), "points": n},
                  body)


def encode_trajectory_reply(request_id: str, ok: bool, error: str | None = None) -> bytes:
    """Accepted (``ok``) or refused with ``error`` (clipped to MAX_TEXT_CHARS)."""
    return encode("trajectory_reply", {"id": request_id, "ok": ok,
                                       "error": None if error is None else _clip(error)})


def encode_trajectory_result(result: TrajectoryResult) -> bytes:
    _require(result, TrajectoryResult, "a TrajectoryResult")
    return encode("trajectory_result", {
        "id": result.id,
        "outcome": result.outcome,
        "error": None if result.error is None else _clip(result.error),
        "joint_names": list(result.joint_names),
        "final_position": _finite_list("trajectory_result.final_position", result.final_position),
        "stamp": float(result.stamp),
    })


def encode_gripper(command: GripperCommand) -> bytes:
    _require(command, GripperCommand, "a GripperCommand")
    return encode("gripper", {"position": float(command.position)})


def encode_stop(reason: str = "") -> bytes:
    return encode("stop", {"reason": _clip(reason)})


def encode_reply(ok: bool, error: str | None = None) -> bytes:
    return encode("reply", {"ok": ok, "error": None if error is None else _clip(error)})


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
    return encode("status", {"state": status.state, "detail": _clip(status.detail), "stamp": float(status.stamp)})


def encode_heartbeat(heartbeat: Heartbeat) -> bytes:
    _require(heartbeat, Heartbeat, "a Heartbeat")
    return encode("heartbeat", {"client_id": heartbeat.client_id, "seq": heartbeat.seq,
                                "stamp": float(heartbeat.stamp)})


def encode_reset_puck(cell: Cell) -> bytes:
    _require(cell, Cell, "a Cell")
    return encode("reset_puck", {"cell": [cell.x, cell.y]})


def encode_empty_scene_request() -> bytes:
    return encode("empty_scene_request", {})


def encode_empty_scene(scene: EmptyScene) -> bytes:
    """Both images in one body: grid_image, then background (same size, rgb8)."""
    _require(scene, EmptyScene, "an EmptyScene")
    return _image_message("empty_scene", [scene.grid_image, scene.background], scene.stamp)


# -- the bridge's safety check -----------------------------------------------------------------


def check_trajectory_command(
    trajectory: JointTrajectory,
    limits: JointLimits,
    current_position,
    start_tolerance_rad: float,
    max_duration_s: float = MAX_TRAJECTORY_DURATION_S,
    velocity_slack: float = VELOCITY_SLACK,
) -> None:
    """Refuse, with CommandRefused saying why, a trajectory the arm must not execute.

    ``limits`` is a :class:`drivers.motion.trajectory.JointLimits` of the arm (anything with its
    ``names``, ``lower``, ``upper``, ``velocity`` and ``check_positions`` will do);
    ``current_position`` the measured positions of ``limits.names`` (rad). In order:

    1. the joint names equal the limits' names, in order;
    2. the duration is positive (more than one point) and at most ``max_duration_s``;
    3. every point lies within the position limits (JointLimits.check_positions);
    4. every given velocity is within the velocity limit plus ``velocity_slack`` (5 %);
    5. so is the finite-difference velocity between consecutive points;
    6. every acceleration is finite;
    7. the first point is within ``start_tolerance_rad`` of ``current_position`` on every
       joint: the arm must not jump to a discontinuous command.
    """
    if not (isinstance(start_tolerance_rad, (int, float)) and math.isfinite(start_tolerance_rad)
            and start_tolerance_rad >= 0):
        raise ValueError(f"start_tolerance_rad must be a finite number >= 0, got {start_tolerance_rad!r}")
    if not (math.isfinite(max_duration_s) and max_duration_s > 0):
        raise ValueError(f"max_duration_s must be a positive number, got {max_duration_s!r}")
    if not (math.isfinite(velocity_slack) and velocity_slack >= 0):
        raise ValueError(f"velocity_slack must be a finite number >= 0, got {velocity_slack!r}")
    if not isinstance(trajectory, JointTrajectory):
        raise CommandRefused(f"expected a JointTrajectory, got {type(trajectory).__name__}")
    names = tuple(limits.names)
    if tuple(trajectory.joint_names) != names:
        raise CommandRefused(
            f"trajectory joints {list(trajectory.joint_names)} are not the arm's joints {list(names)} "
            "(same names, same order)")
    times, positions = trajectory.times, trajectory.positions
    duration = trajectory.duration
    if not duration > 0:
        raise CommandRefused("trajectory has a single point (duration 0 s): nothing to execute")
    if duration > max_duration_s:
        raise CommandRefused(f"trajectory lasts {duration:.3f} s, longer than the {max_duration_s:g} s allowed")

    lower, upper = np.asarray(limits.lower, dtype=float), np.asarray(limits.upper, dtype=float)
    outside = ~np.isfinite(positions) | (positions < lower) | (positions > upper)
    if outside.any():
        i = int(np.flatnonzero(outside.any(axis=1))[0])
        what = f"trajectory point {i} (t = {times[i]:.4f} s)"
        try:
            limits.check_positions(positions[i], what)
        except CommandRefusedError as error:
            raise CommandRefused(str(error)) from None
        raise CommandRefused(f"{what} is outside the position limits")  # check_positions disagreed

    allowed = np.asarray(limits.velocity, dtype=float) * (1.0 + velocity_slack)
    slack = f"{velocity_slack:.0%}"
    velocities = trajectory.velocities
    _refuse_excess(np.where(np.isfinite(velocities), np.abs(velocities), np.inf) - allowed, velocities,
                   limits, allowed, slack, lambda i: f"at t = {times[i]:.4f} s", "velocity")
    differences = np.diff(positions, axis=0) / np.diff(times)[:, None]
    _refuse_excess(np.abs(differences) - allowed, differences, limits, allowed, slack,
                   lambda i: f"between t = {times[i]:.4f} and {times[i + 1]:.4f} s",
                   "finite-difference velocity")
    bad = np.argwhere(~np.isfinite(trajectory.accelerations))
    if len(bad):
        i, j = (int(k) for k in bad[0])
        raise CommandRefused(f"acceleration of joint {names[j]} at t = {times[i]:.4f} s is "
                             f"{trajectory.accelerations[i, j]}, not a finite number")

    try:
        current = np.asarray(current_position, dtype=float)
    except (TypeError, ValueError):
        raise CommandRefused(f"current position {_show(current_position)} is not numbers") from None
    if current.shape != (len(names),) or not np.all(np.isfinite(current)):
        raise CommandRefused(
            f"current position must be {len(names)} finite values (joints {', '.join(names)}), "
            f"got {_show(current_position)}: cannot check where the trajectory starts")
    jump = np.abs(positions[0] - current)
    j = int(np.argmax(jump))
    if jump[j] > start_tolerance_rad:
        raise CommandRefused(
            f"discontinuous command: trajectory starts {jump[j]:.4f} rad from the current position of "
            f"joint {names[j]} ({positions[0, j]:.4f} vs {current[j]:.4f} rad; "
            f"at most {start_tolerance_rad:g} rad allowed)")


def _refuse_excess(excess, values, limits, allowed, slack, when, quantity) -> None:
    if excess.size == 0:
        return
    i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    if excess[i, j] > 0:
        raise CommandRefused(
            f"{quantity} of joint {limits.names[j]} is {values[i, j]:.6g} rad/s {when(i)}, over the "
            f"{allowed[j]:.6g} rad/s allowed (its limit {float(limits.velocity[j]):.6g} rad/s + {slack})")
