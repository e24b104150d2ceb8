"""Resumable evaluation: a stopped ``lfp evaluate`` keeps the starts it finished.

An evaluation's JSON-lines log (``trajectories-TASK-MODE.jsonl``) has its *spec* beside it
(``trajectories-TASK-MODE.spec.json``, written atomically before the first line): what makes its
trajectories what they are. That is the models' fingerprints (a SHA-256 of every file the policy
reads: the expert, the action predictors, ``room.npz``), the task (its file's content), the mode,
the starts, every field of the policy's :class:`lfp_baxter.lfp.policy.config.PolicyConfig` (metric,
horizon, recovery, normalise: a field added there is in the spec without a line here), max steps,
the driver specs and the calibration's files. Not in it: where the work runs (``--executor``, the
number of actors, the torch threads, the device).

On a rerun, :meth:`ResumableLog.open` reads the log when the spec is the same: a torn last line
(the run was killed while writing it) is dropped, every finished start is kept, and only the
others are run; :meth:`ResumableLog.finish` then rewrites the log in the order of the starts, so
it equals an uninterrupted run's line for line. A spec that differs (or a log with no spec) starts
afresh, and says so on stderr.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lfp_baxter.core.atomic_files import write_json_atomic, write_text_atomic
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

__all__ = ["SPEC_VERSION", "ResumableLog", "evaluation_spec", "file_digest", "folder_digest",
           "policy_fingerprint", "spec_path", "task_fingerprint"]

SPEC_VERSION = 2  # 2: the policy's options as PolicyConfig.spec() gives them


def file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def folder_digest(folder: Path | None) -> dict[str, str] | None:
    """Every file under ``folder`` (relative path -> SHA-256); None for no folder."""
    if folder is None:
        return None
    folder = Path(folder)
    return {str(p.relative_to(folder)): file_digest(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def policy_fingerprint(policy, task_name: str) -> dict[str, str]:
    """The SHA-256 of every file a :class:`lfp_baxter.lfp.policy.checkpoint_policy.CheckpointPolicy` reads for
    ``task_name`` (its ``files``: the expert, the action predictors, the room reference)."""
    return {name: file_digest(Path(policy.models) / name) for name in policy.files(task_name)}


def task_fingerprint(task) -> str:
    """The task file's content hash; a task with no file: a hash of what defines it."""
    if task.source is not None and Path(task.source).is_file():
        return file_digest(Path(task.source))
    return hashlib.sha256(repr(task).encode() + repr(task.rules).encode()).hexdigest()


def evaluation_spec(policy, task, starts: Sequence[Cell], max_steps: int, drivers: Sequence[str],
                    calibration: Path | None = None) -> dict:
    """What makes one (task, mode) evaluation's trajectories what they are (the module docstring)."""
    return {"version": SPEC_VERSION, "task": task.name, "task_sha256": task_fingerprint(task),
            "mode": policy.mode, "models": policy_fingerprint(policy, task.name),
            # every field of the policy's config (lfp_baxter.lfp.policy.config.PolicyConfig.spec): one added there is here
            **policy.config.spec(), "max_steps": max_steps,
            # identical sims in a fleet give one sim's trajectories: the set of specs, not their count
            "drivers": sorted(set(drivers)), "calibration": folder_digest(calibration),
            "starts": [s.as_list() for s in starts]}


def spec_path(log: Path) -> Path:
    """``trajectories-TASK-MODE.jsonl`` -> ``trajectories-TASK-MODE.spec.json``."""
    return log.with_name(log.name.removesuffix(".jsonl") + ".spec.json")


@dataclass
class ResumableLog:
    """One evaluation's log and spec; see the module docstring."""

    path: Path
    spec: dict
    starts: tuple[Cell, ...]
    kept: dict[Cell, tuple[str, TrajectoryResult]] = field(default_factory=dict)  # start -> (line, result)

    @classmethod
    def open(cls, path: str | Path, spec: dict, starts: Sequence[Cell], progress: bool = True) -> ResumableLog:
        """The log at ``path`` made ready to append to: its finished starts kept if its spec is
        ``spec``, else removed (and the new spec written)."""
        path = Path(path)
        log = cls(path, spec, tuple(starts))
        path.parent.mkdir(parents=True, exist_ok=True)
        reason = log._reason_to_start_afresh()
        if reason is None:
            log._read()
            # A torn last line is gone from the file too: the lines appended next start on a line of their own.
            write_text_atomic(path, "".join(line + "\n" for line, _ in log.kept.values()))
            if progress:
                print(f"evaluate: {spec['task']} {spec['mode']}: {len(log.kept)} of {len(log.starts)} starts kept "
                      f"from {path}; running the other {len(log.todo)}", file=sys.stderr, flush=True)
            return log
        if path.exists():  # (a spec whose log was removed: nothing to resume, nothing to say)
            print(f"evaluate: {path} is not resumed ({reason}): starting afresh", file=sys.stderr, flush=True)
        path.unlink(missing_ok=True)
        write_json_atomic(spec_path(path), spec)
        return log

    @property
    def todo(self) -> list[Cell]:
        """The starts still to run, in order."""
        return [s for s in self.starts if s not in self.kept]

    def finish(self, results: Iterable[TrajectoryResult]) -> list[TrajectoryResult]:
        """Every start's result in the order of the starts (the kept ones and ``results``, those
        just run), the log rewritten in that order."""
        lines = dict(self.kept)
        for result in results:
            lines[result.start] = (result.to_json(), result)
        missing = [s for s in self.starts if s not in lines]
        if missing:
            raise ValueError(f"{self.path}: no result for {len(missing)} starts, e.g. {missing[0]}")
        ordered = [lines[s] for s in self.starts]
        write_text_atomic(self.path, "".join(line + "\n" for line, _ in ordered))
        return [result for _, result in ordered]

    def _reason_to_start_afresh(self) -> str | None:
        spec_file = spec_path(self.path)
        if not spec_file.exists():
            return "it has no spec file" if self.path.exists() else "nothing to resume"
        try:
            found = json.loads(spec_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            return f"its spec {spec_file} cannot be read: {error}"
        if found == self.spec:
            return None if self.path.exists() else "its log is gone"
        changed = sorted(k for k in set(found) | set(self.spec) if found.get(k) != self.spec.get(k))
        return f"its spec differs in {', '.join(changed)}"

    def _read(self) -> None:
        text = self.path.read_text(encoding="utf-8")
        lines = text.split("\n")
        torn = lines.pop()  # what follows the last newline: "" unless a kill cut a line short
        wanted = set(self.starts)
        for number, line in enumerate(lines, 1):
            try:
                result = TrajectoryResult.from_dict(json.loads(line))
            except (ValueError, KeyError, TypeError) as error:
                raise ValueError(f"{self.path} line {number} is not a trajectory ({error}); "
                                 f"remove the file to start afresh") from None
            if result.start in wanted and result.start not in self.kept:
                self.kept[result.start] = (line, result)
        if torn:
            print(f"evaluate: {self.path}: dropped a torn last line (the run was stopped while writing it)",
                  file=sys.stderr, flush=True)
