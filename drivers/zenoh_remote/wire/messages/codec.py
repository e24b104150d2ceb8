"""What every message module shares: one table of parsers (kind -> typed object), framing a
message validated by it (``encode``), decoding any kind (``parse``) or one (``decoder``).

A parser takes a message's header fields and body and returns its typed object, raising
ProtocolError; the same parser validates what ``encode`` sends and what a decoder receives,
so nothing encoded here is refused on the other side.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lfp_baxter.drivers.zenoh_remote.wire import framing
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError

Parser = Callable[[dict, bytes], Any]
_PARSERS: dict[str, Parser] = {}  # filled by the message modules, one kind each


def encode(kind: str, header: dict, body: bytes = b"") -> bytes:
    """Frame a message of ``kind``; ``header`` holds the kind's fields (not "v" or "kind").

    The message is validated exactly as :func:`framing.decode` and the typed decoders would, so
    nothing encoded here is refused on the other side. Raises ProtocolError.
    """
    data = framing.frame(kind, header, body)
    parse(data)  # validate by the receiver's rules
    return data


def parse(data, max_bytes: int | None = None):
    """Decode a message of any kind into its typed object (JointState, Frame, Reply, ...).

    Kind -> type: joint_state JointState, trajectory TrajectoryCommand, trajectory_reply
    TrajectoryReply, trajectory_result TrajectoryExecutionResult, gripper GripperCommand, stop Stop,
    reply Reply, frame_request FrameRequest, frame Frame, status Status, heartbeat Heartbeat,
    reset_puck ResetPuck, empty_scene_request EmptySceneRequest, empty_scene EmptyScene, pick_place
    PickPlaceCommand, pick_place_reply PickPlaceReply, pick_place_result PickPlaceResult.
    """
    message = framing.decode(data, max_bytes)
    return _PARSERS[message.kind](message.header, message.body)


def decoder(kind: str, parser: Parser):
    """Register ``parser`` as the one for ``kind``; return ``decode_<kind>``."""
    if kind not in framing.KINDS or kind in _PARSERS:
        raise ValueError(f"{kind!r} is not a kind of framing.KINDS still without a parser")
    _PARSERS[kind] = parser

    def decode_kind(data, max_bytes: int | None = None):
        message = framing.decode(data, max_bytes, expect=kind)
        return _PARSERS[kind](message.header, message.body)

    decode_kind.__name__ = f"decode_{kind}"
    decode_kind.__qualname__ = decode_kind.__name__
    decode_kind.__doc__ = f"Decode a {kind!r} message; raise ProtocolError if it is anything else."
    return decode_kind


def decode_one_of(data, max_bytes, kind: str):
    """A query's answer: a ``kind`` message, or a ``reply`` with ok false."""
    message = framing.decode(data, max_bytes if max_bytes is not None else framing.max_message_bytes(kind))
    if message.kind not in (kind, "reply"):
        raise ProtocolError(f"expected a {kind!r} or 'reply' message, got a {message.kind!r} message")
    result = _PARSERS[message.kind](message.header, message.body)
    if message.kind == "reply" and result.ok:
        raise ProtocolError(
            f"the answer to a {kind} query must be a {kind!r} message when ok, got a 'reply' with ok true")
    return result


def missing_kinds() -> set[str]:
    """The kinds of framing.KINDS no module has a parser for (none, once all are imported)."""
    return set(framing.KINDS) - set(_PARSERS)


def build(cls, **kwargs):
    """Construct a lfp_baxter.core.types object; its own checks become ProtocolErrors."""
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as error:
        raise ProtocolError(f"invalid {cls.__name__}: {error}") from None


def require(value, cls, what: str):
    if not isinstance(value, cls):
        raise ProtocolError(f"expected {what}, got {type(value).__name__}")
    return value
