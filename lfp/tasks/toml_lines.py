"""Reading a TOML data file (a task file, a recipe) with errors that name the file and the line.

``tomllib`` gives values, not positions: :class:`KeyLines` finds where each key and table is
written, and :class:`TomlReader` turns a problem with a value into the file's own error class
(a ``ValueError``), ``PATH line N: what is wrong``.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable
from pathlib import Path

from lfp_baxter.core.grid import Cell

__all__ = ["KeyLines", "TomlReader", "read_toml"]


def read_toml(path: Path, what: str, error: type[ValueError]) -> tuple[dict, str]:
    """The values and text of the TOML file ``path``; ``error`` naming the file (``what`` it is)
    where it cannot be read or is no TOML."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as failure:
        raise error(f"cannot read {what} {path}: {failure.strerror or failure}") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as failure:  # its message names the line and column
        raise error(f"{path}: not valid TOML: {failure}") from None


class KeyLines:
    """Where each key of a TOML file is stated."""

    _HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.-]+)\s*\]\]?")
    _KEY = re.compile(r"^\s*([A-Za-z0-9_-]+)\s*=")

    def __init__(self, text: str) -> None:
        self.text_lines = text.splitlines()
        self.keys: dict[tuple[str, int | None, str], int] = {}
        self.tables: dict[tuple[str, int | None], int] = {}
        table, index, counts = "", None, {}
        for number, line in enumerate(self.text_lines, 1):
            header = self._HEADER.match(line)
            if header:
                table = header.group(2)
                if header.group(1) == "[[":
                    index = counts.get(table, 0)
                    counts[table] = index + 1
                else:
                    index = None
                self.tables[table, index] = number
                continue
            key = self._KEY.match(line)
            if key:
                self.keys.setdefault((table, index, key.group(1)), number)

    def of(self, table: str, index: int | None, key: str | None = None) -> int | None:
        """The line of ``key`` in ``table`` (the ``index``-th of an array of tables; "" the top
        level), else of the table's header; None where neither is written."""
        if key is not None and (table, index, key) in self.keys:
            return self.keys[table, index, key]
        if key is not None and table == "":  # a top-level key written as a table: [key] or [[key]]
            found = self.tables.get((key, None)) or self.tables.get((key, 0))
            if found is not None:
                return found
        return self.tables.get((table, index))

    def of_cell(self, line: int | None, cell: Cell) -> int | None:
        """The line at or after ``line`` (a key's) that writes ``cell`` as ``[x, y]``."""
        if line is None:
            return None
        pattern = re.compile(rf"\[\s*{cell.x}\s*,\s*{cell.y}\s*\]")
        for number in range(line, min(line + 200, len(self.text_lines)) + 1):
            if pattern.search(self.text_lines[number - 1]):
                return number
            if number > line and self._KEY.match(self.text_lines[number - 1]):
                break
        return line


class TomlReader:
    """A TOML file being checked: its path, where its keys are, and its error class."""

    def __init__(self, path: Path, text: str, error: type[ValueError]) -> None:
        self.path = path
        self.lines = KeyLines(text)
        self.error = error

    def fail(self, line: int | None, message: str) -> ValueError:
        """The error to raise: ``message`` at ``line`` of this file (the file alone where None)."""
        where = f"{self.path} line {line}" if line is not None else str(self.path)
        return self.error(f"{where}: {message}")

    def check_keys(self, data: dict, allowed: Iterable[str], table: str, index: int | None, what: str) -> None:
        """Refuse a key of ``data`` (the table ``table``, described as ``what``) not in ``allowed``."""
        allowed = set(allowed)
        for key in data:
            if key not in allowed:
                raise self.fail(self.lines.of(table, index, key),
                                f"unknown key {key!r} in {what}; expected one of: {', '.join(sorted(allowed))}")
