"""A command's output folder (``--out``): what is there that is not its own is never overwritten.

A command that writes into a folder leaves a mark there, ``.lfp-output.json`` naming it
(``{"command": "lfp evaluate"}``). Its :class:`OutputLayout` names what it writes (glob patterns
relative to the folder; ``"*"``: the folder is replaced whole). Before anything runs,
:func:`check_output_folder` holds the folder to this:

* marked by this command: its files are its own (a rerun, a resumed run);
* marked by another command: refused, naming that command;
* not marked: every entry that matches what the command writes is refused by name
  (``OutputFolderError``), unless ``recognise`` knows it as the command's own by its content (a
  folder written before the mark existed); entries it does not write are kept as they are.

A command that replaces its folder whole (``writes=("*",)``, ``lfp calibrate``) leaves no mark (it
would go with the folder): there every entry must be recognised as its own.

:func:`mark_output_folder` makes the folder and leaves the mark, where the command opens it;
:func:`claim_output_folder` is both at once.
"""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.core.atomic_files import write_json_atomic

__all__ = ["MARK", "OutputFolderError", "OutputLayout", "check_output_folder", "claim_output_folder",
           "json_has_keys", "mark_output_folder"]

MARK = ".lfp-output.json"
_NAMED = 5  # foreign entries named in the error at most (the rest counted)


class OutputFolderError(ValueError):
    """An output folder holds what its command would overwrite and did not write."""


@dataclass(frozen=True)
class OutputLayout:
    """What ``command`` (``"lfp evaluate"``) writes in its folder: ``writes``, glob patterns of
    entry names (``"trajectories-*.jsonl"``; ``"*"``: everything, the folder replaced whole);
    ``recognise(path)``: whether an entry is the command's own by its content."""

    command: str
    writes: tuple[str, ...]
    recognise: Callable[[Path], bool] | None = None

    @property
    def replaces_whole(self) -> bool:
        """The folder is replaced whole (``writes`` is ``"*"``): a mark in it would go with it."""
        return self.writes == ("*",)

    def would_write(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, pattern) for pattern in self.writes)


def check_output_folder(folder: str | Path | None, layout: OutputLayout, option: str = "--out") -> None:
    """``OutputFolderError`` (a ValueError, naming the entries) for a folder ``layout``'s command
    would overwrite what is not its own in; see the module docstring. Writes nothing."""
    if folder is None:
        return
    folder = Path(folder)
    for existing in (folder, *folder.parents):  # the words of lfp_baxter.lfp.app.cli.common.check_folder
        if existing.exists():
            if not existing.is_dir():
                where = f"{option} {folder}" if existing == folder else f"{option} {folder}: {existing}"
                raise OutputFolderError(f"{where} is a file, not a folder")
            break
    if not folder.is_dir():
        return  # made afresh: nothing in it is anybody's
    where = f"{option} {folder}"
    owner = _owner(folder)
    if owner == layout.command:
        return
    if owner is not None:
        raise OutputFolderError(f"{where}: the folder is {owner}'s ({folder / MARK}), not {layout.command}'s: "
                                f"give {layout.command} a folder of its own")
    foreign = sorted(entry for entry in folder.iterdir()
                     if entry.name != MARK and layout.would_write(entry.name)
                     and not (layout.recognise is not None and _recognised(layout.recognise, entry)))
    if foreign:
        named = ", ".join(str(entry) for entry in foreign[:_NAMED])
        more = f" and {len(foreign) - _NAMED} more" if len(foreign) > _NAMED else ""
        many = len(foreign) > 1
        not_its = f"{'they are' if many else 'it is'} not {layout.command}'s"
        away = f"move {'them' if many else 'it'} away or give another {option}"
        if layout.replaces_whole:
            raise OutputFolderError(f"{where}: {named}{more} would be lost ({layout.command} replaces the folder "
                                    f"whole), and {not_its}: {away}")
        raise OutputFolderError(
            f"{where}: {named}{more} would be overwritten, and {not_its} (the folder has no {MARK}, the mark "
            f"{layout.command} leaves in its folders): {away}; if {folder} is an earlier {layout.command}'s, mark it "
            f"so: echo '{{\"command\": \"{layout.command}\"}}' > {folder / MARK}")


def mark_output_folder(folder: str | Path, layout: OutputLayout) -> Path:
    """``folder`` (made if need be) marked as ``layout``'s command's; returns it."""
    if layout.replaces_whole:
        raise ValueError(f"{layout.command} replaces its folder whole: a mark would go with it")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if _owner(folder) != layout.command:
        write_json_atomic(folder / MARK, {"command": layout.command})
    return folder


def claim_output_folder(folder: str | Path, layout: OutputLayout, option: str = "--out") -> Path:
    """:func:`check_output_folder`, then :func:`mark_output_folder`."""
    check_output_folder(folder, layout, option)
    return mark_output_folder(folder, layout)


def json_has_keys(path: Path, *keys: str) -> bool:
    """Whether ``path`` is a JSON object with every one of ``keys``: a ``recognise``'s usual test."""
    try:
        found = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(found, dict) and all(key in found for key in keys)


def _owner(folder: Path) -> str | None:
    """The command the folder's mark names; None for no mark; a mark that is not one: refused."""
    mark = folder / MARK
    if not mark.exists():
        return None
    try:
        command = json.loads(mark.read_text(encoding="utf-8"))["command"]
        if not isinstance(command, str):
            raise TypeError("command is not a string")
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise OutputFolderError(f"{mark} is not an output folder's mark ({type(error).__name__}: {error}): "
                                f'it holds {{"command": "lfp COMMAND"}}') from None
    return command


def _recognised(recognise: Callable[[Path], bool], entry: Path) -> bool:
    try:
        return bool(recognise(entry))
    except (OSError, ValueError, KeyError, TypeError):  # unreadable or another format: not its own
        return False
