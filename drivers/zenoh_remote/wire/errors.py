"""The protocol's two refusals, and how their messages show the offending value.

:class:`ProtocolError`: a message that is not well formed (framing, version, kind, a field);
:class:`CommandRefused`: a well-formed command the bridge must not execute (safety check, §8).
A bridge puts ``str(error)`` into its error reply as it is (docs/zenoh_protocol.md §6).
"""

from __future__ import annotations

from lfp_baxter.core.errors import CommandRefusedError


class ProtocolError(ValueError):
    """A message this side cannot accept: another protocol version, or not well formed; the text says why."""


class CommandRefused(CommandRefusedError):
    """A well-formed command the bridge must not execute (over a limit, discontinuous, ...)."""


def show(value, limit: int = 60) -> str:
    """``repr(value)``, shortened for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def json_type(value) -> str:
    """What a decoded JSON value is, in words ("a string", "null", ...)."""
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
