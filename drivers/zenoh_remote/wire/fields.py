"""The field types of docs/zenoh_protocol.md §4, checked one header field at a time.

*number* (finite), *integer* (no fraction), *bool*, *text* (at most 4096 characters), *id*,
*joint name*, *stamp*; each checker takes the field's path for the error ("joint_state.stamp")
and raises :class:`ProtocolError` naming the field, what it got and what is allowed.
"""

from __future__ import annotations

import math
import re

import numpy as np

from lfp_baxter.core.driver_spec import ROBOT_ID_PATTERN
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, json_type, show

ID_PATTERN = ROBOT_ID_PATTERN  # §4 *id*: request ids (a str(uuid.uuid4()) fits), client ids; a robot id's characters
JOINT_NAME_PATTERN = r"[A-Za-z0-9_./-]{1,64}"
MAX_TEXT_CHARS = 4096  # error, detail and reason strings


def check_fields(kind: str, header: dict, names: tuple[str, ...]) -> None:
    """The header must hold exactly ``names``."""
    for name in names:
        if name not in header:
            raise ProtocolError(f"{kind} header is missing the field {name!r}")
    extra = sorted(set(header) - set(names))
    if extra:
        raise ProtocolError(
            f"{kind} header has unknown field(s) {', '.join(show(k) for k in extra)} "
            f"(expected {', '.join(names)})"
        )


def number(path: str, value, low: float | None = None, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProtocolError(f"{path} must be a number, got {json_type(value)} {show(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise ProtocolError(f"{path} = {show(value)} is too large") from None
    if not math.isfinite(result):
        raise ProtocolError(f"{path} is {result}, not a finite number")
    if low is not None and result < low:
        raise ProtocolError(f"{path} = {result!r} is below {low}")
    if high is not None and result > high:
        raise ProtocolError(f"{path} = {result!r} is above {high}")
    return result


def stamp(path: str, value) -> float:
    return number(path, value, low=0.0)


def integer(path: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{path} must be an integer, got {json_type(value)} {show(value)}")
    if not low <= value <= high:
        raise ProtocolError(f"{path} = {value} is outside [{low}, {high}]")
    return value


def boolean(path: str, value) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(f"{path} must be true or false, got {json_type(value)} {show(value)}")
    return value


def text(path: str, value, pattern: str | None = None, max_chars: int = MAX_TEXT_CHARS) -> str:
    if not isinstance(value, str):
        raise ProtocolError(f"{path} must be a string, got {json_type(value)} {show(value)}")
    if pattern is not None and re.fullmatch(pattern, value) is None:
        length = f" ({len(value)} characters)" if len(value) > 64 else ""
        raise ProtocolError(f"{path} = {show(value)}{length} does not match {pattern}")
    if len(value) > max_chars:
        raise ProtocolError(f"{path} has {len(value)} characters, over the limit of {max_chars}")
    return value


def choice(path: str, value, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ProtocolError(f"{path} must be one of {', '.join(choices)}; got {show(value)}")
    return value


def error_text(kind: str, ok: bool, error) -> str | None:
    """``error`` is null exactly when the outcome is good, else a non-empty reason."""
    if ok:
        if error is not None:
            raise ProtocolError(f"{kind}.error must be null when the outcome is good, got {show(error)}")
        return None
    if error is None:
        raise ProtocolError(f"{kind}.error is null, but a failure must say why")
    reason = text(f"{kind}.error", error)
    if not reason:
        raise ProtocolError(f"{kind}.error is empty, but a failure must say why")
    return reason


def joint_names(path: str, value, max_count: int) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise ProtocolError(f"{path} must be an array of joint names, got {json_type(value)}")
    if not 1 <= len(value) <= max_count:
        raise ProtocolError(f"{path} has {len(value)} names; 1 to {max_count} are allowed")
    names = tuple(text(f"{path}[{i}]", name, JOINT_NAME_PATTERN) for i, name in enumerate(value))
    if len(set(names)) != len(names):
        duplicates = sorted({n for n in names if names.count(n) > 1})
        raise ProtocolError(f"{path} names joint(s) {', '.join(duplicates)} more than once")
    return names


def numbers(path: str, value, length: int, length_of: str) -> np.ndarray:
    if not isinstance(value, list):
        raise ProtocolError(f"{path} must be an array of numbers, got {json_type(value)}")
    if len(value) != length:
        raise ProtocolError(f"{path} has {len(value)} values but {length_of} has {length}")
    return np.array([number(f"{path}[{i}]", v) for i, v in enumerate(value)], dtype=float)


def clip(message: str) -> str:
    """Shorten a free-text field to what the protocol carries."""
    message = str(message)
    return message if len(message) <= MAX_TEXT_CHARS else message[: MAX_TEXT_CHARS - 3] + "..."


def finite_list(path: str, values) -> list[float]:
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ProtocolError(f"{path} contains NaN or infinite values")
    return array.tolist()
