"""What a message is on the wire: magic, header length, a JSON header, a body (docs/zenoh_protocol.md §3-4).

Message layout (all integers big-endian)::

    offset 0   4 bytes   magic b"LFP1"
    offset 4   4 bytes   header length H (uint32)
    offset 8   H bytes   header: a UTF-8 JSON object {"v": <version>, "kind": ..., <fields of the kind>}
    offset 8+H rest      body (raw bytes; only the kinds in BODY_KINDS have one)

:func:`decode` checks everything that is the same for every kind (the framing, the size limit,
the JSON rules, the version, the kind) and leaves the fields to ``messages``.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass

from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, json_type, show

PROTOCOL_VERSION = 2
SUPERSEDED = {1: "version 1 ran a pick-and-place as five queries; version 2 sends it as one pick_place"}
MAGIC = b"LFP1"  # the framing's magic: it names the layout, not the protocol version ("v")
PREFIX_BYTES = 8  # magic + header length

MiB = 1 << 20
MAX_HEADER_BYTES = 1 * MiB
MAX_JSON_INT_DIGITS = 30

DEFAULT_MAX_BYTES = 4 * MiB
# Largest message accepted per kind: a 4096 x 4096 rgb8 frame is 48 MiB, an empty scene two of
# them, the largest trajectory (20,000 points x 16 joints, float64) about 7.5 MiB.
MAX_MESSAGE_BYTES = {
    "frame": 64 * MiB,
    "empty_scene": 128 * MiB,
    "trajectory": 16 * MiB,
    "pick_place": 48 * MiB,  # three trajectories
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
    "pick_place",
    "pick_place_reply",
    "pick_place_result",
)
BODY_KINDS = frozenset({"trajectory", "frame", "empty_scene", "pick_place"})


def max_message_bytes(kind: str) -> int:
    """The largest message of ``kind`` a decoder accepts by default."""
    return MAX_MESSAGE_BYTES.get(kind, DEFAULT_MAX_BYTES)


@dataclass(frozen=True)
class Message:
    """One decoded message: its kind, its header fields (without "v" and "kind"), its body."""

    kind: str
    header: dict
    body: bytes = b""


def frame(kind: str, header: dict, body: bytes = b"") -> bytes:
    """The bytes of a message of ``kind``: magic, header length, header (with "v" and "kind"), body.

    Checks the kind and that the header can be sent as JSON, not the kind's fields:
    ``messages.encode`` does that (it frames, then parses the result by the receiver's rules).
    Raises ProtocolError.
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
    return b"".join([MAGIC, struct.pack(">I", len(header_bytes)), header_bytes, bytes(body)])


def decode(data, max_bytes: int | None = None, expect: str | None = None) -> Message:
    """Split ``data`` into a :class:`Message`, checking the framing, version and kind.

    ``max_bytes`` defaults to :func:`max_message_bytes` of the message's kind (of ``expect`` when
    given, which must then be the message's kind). Field contents are checked by the typed
    decoders (``messages.parse``). Raises ProtocolError.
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
        raise ProtocolError(f"header must be a JSON object, got {json_type(header)}")
    if "v" not in header:
        raise ProtocolError(
            f"header has no protocol version 'v' (this side speaks version {PROTOCOL_VERSION})"
        )
    version = header.pop("v")
    if isinstance(version, bool) or not isinstance(version, int) or version != PROTOCOL_VERSION:
        raise ProtocolError(version_refusal(version))
    if "kind" not in header:
        raise ProtocolError("header has no message 'kind'")
    _check_kind(header["kind"])
    return header


def _refuse_constant(name: str):
    raise ProtocolError(f"header contains {name}: numbers must be finite")


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ProtocolError(f"header contains the number {show(text)}, which is not finite as a double")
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
            raise ProtocolError(f"header has the field {show(key)} twice")
        result[key] = value
    return result


def _check_kind(kind) -> None:
    if not isinstance(kind, str) or kind not in KINDS:
        raise ProtocolError(f"unknown message kind {show(kind)} (known: {', '.join(KINDS)})")


def version_refusal(version) -> str:
    """Why a message of another protocol version is refused: which version came, which is spoken."""
    text = f"protocol version {show(version)} received; this side speaks version {PROTOCOL_VERSION}"
    if not isinstance(version, bool) and isinstance(version, int) and version in SUPERSEDED:
        text = f"{text}: version {version} is not supported any more ({SUPERSEDED[version]})"
    return text


def peek_version(data) -> int | None:
    """The integer ``"v"`` of ``data``'s header, or None if there is no such header to read.

    For a bridge that answers a client of an older version in that client's own framing
    (:func:`refusal_for_version`), so that client can show why it was refused.
    """
    try:
        view = memoryview(data).cast("B")
        if len(view) < PREFIX_BYTES or view[:4] != MAGIC:
            return None
        (length,) = struct.unpack(">I", view[4:8])
        if length > MAX_HEADER_BYTES or PREFIX_BYTES + length > len(view):
            return None
        header = json.loads(bytes(view[PREFIX_BYTES:PREFIX_BYTES + length]))
    except (TypeError, ValueError, RecursionError):
        return None
    version = header.get("v") if isinstance(header, dict) else None
    return version if isinstance(version, int) and not isinstance(version, bool) else None


def refusal_for_version(version: int, error: str) -> bytes:
    """A failed ``reply`` in the framing of protocol ``version`` (< PROTOCOL_VERSION).

    Version 1's ``reply`` is ``{"v": 1, "kind": "reply", "ok": false, "error": <text>}``, the
    same fields as today's; every version 1 query accepts it as its answer (§9).
    """
    if version not in SUPERSEDED:
        raise ValueError(f"no framing known for protocol version {version!r}")
    reason = error if len(error) <= 4096 else error[:4093] + "..."
    header = json.dumps({"v": version, "kind": "reply", "ok": False, "error": reason or "refused"},
                        separators=(",", ":")).encode("utf-8")
    return b"".join([MAGIC, struct.pack(">I", len(header)), header])
