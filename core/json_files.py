"""Reading a JSON object from a file, with one error that names the file and what is wrong."""

from __future__ import annotations

import json
from pathlib import Path


def read_json_object(path: Path, error: type[Exception], label: str | None = None) -> dict:
    """The JSON object in ``path``, else ``error`` saying ``LABEL: unreadable: why`` (a file that
    cannot be read or parsed) or ``LABEL: not a JSON object``. ``label`` defaults to the path."""
    label = str(path) if label is None else label
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as problem:
        raise error(f"{label}: unreadable: {problem}") from None
    if not isinstance(value, dict):
        raise error(f"{label}: not a JSON object")
    return value
