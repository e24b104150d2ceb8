"""What an evaluation under one fault recorded, judged: the row of the suite's table.

From the evaluation's own files (``trajectories-TASK-MODE.jsonl`` and its ``.spec.json``: the
starts it was to run) and the bridge's log (``lfp -v bridge``: "executing KIND ID" as a command
begins, "KIND ID succeeded" as it ends). Recovery is timed from the fault's end to the start of
the first command that then succeeded (0 where one in flight through the fault succeeded):
the chain works again from that moment; the command's own length (a pick-and-place takes ~1.9 s
at real time) is not recovery, and is in ``succeeded_s``. The goals: every start appears
exactly once (none lost, none scored twice); the fault ends in a run where no start failed, or
in one failed start with its reason; and recovery within ``RECOVERY_GOAL_S``.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

from bench.faults.chain import COMMAND_SUCCEEDED
from bench.faults.inject import Landed
from bench.faults.logged_process import LoggedProcess
from bench.faults.scenarios import Fault

__all__ = ["RECOVERY_GOAL_S", "Verdict", "handed_back", "judge", "read_evaluation"]

RECOVERY_GOAL_S = 2.0


@dataclass(frozen=True)
class Verdict:
    fault: dict
    landed: dict
    starts: int  # the evaluation's starts (its spec)
    recorded: str  # in words: "no start failed", "1 failed: <reason>", "1 handed back"
    failed: list[dict]  # {"start", "error"} of every failed start with an error
    handed_back: int  # starts the evaluation handed back and ran again
    went_on: bool  # the evaluation finished every start with no one's help (after a killed client: resumed)
    hung: bool  # the evaluation was still running at the suite's timeout
    recovery_s: float | None  # the fault's end to the start of the next command that succeeded
    succeeded_s: float | None  # the fault's end to that command's success
    lost: list[list[int]]
    twice: list[list[int]]
    client_exit: int | None

    @property
    def passed(self) -> bool:
        # No command after the fault's end while nothing failed: the run never needed to recover.
        unneeded = self.recovery_s is None and not self.failed and not self.handed_back
        return (not self.lost and not self.twice and not self.hung and len(self.failed) <= 1 and self.went_on
                and (unneeded or self.recovery_s is not None and self.recovery_s <= RECOVERY_GOAL_S))

    def to_dict(self) -> dict:
        return {**asdict(self), "passed": self.passed}


def handed_back(line: dict) -> int:
    """How many runs of a result line's start were handed back (its ``handed_back``: their errors)."""
    return len(line.get("handed_back") or ())


def read_evaluation(out: Path, task: str, mode: str) -> tuple[list[list[int]], list[dict]]:
    """The starts an evaluation in ``out`` was to run, and the result lines it wrote (a torn last line skipped)."""
    log = Path(out) / f"trajectories-{task}-{mode}.jsonl"
    spec = log.with_name(log.name.removesuffix(".jsonl") + ".spec.json")
    starts = json.loads(spec.read_text())["starts"] if spec.exists() else []
    lines = []
    for text in (log.read_text().splitlines() if log.exists() else []):
        try:
            lines.append(json.loads(text))
        except json.JSONDecodeError:
            pass
    return starts, lines


def judge(fault: Fault, landed: Landed, out: Path, task: str, mode: str, bridge: LoggedProcess,
          client_exit: int | None, hung: bool) -> Verdict:
    starts, lines = read_evaluation(out, task, mode)
    counts = Counter(tuple(line["start"]) for line in lines)
    lost = [list(s) for s in starts if counts[tuple(s)] == 0]
    twice = [list(s) for s, n in counts.items() if n > 1]
    failed = [{"start": line["start"], "error": line["error"]} for line in lines if line.get("error")]
    handed = sum(handed_back(line) for line in lines)
    began, succeeded = _next_success(bridge, landed.ended)
    words = []
    if handed:
        words.append(f"{handed} handed back (" + "; ".join(sorted({e for line in lines for e in line.get("handed_back") or ()}))[:200] + ")")
    if failed:
        words.append(f"{len(failed)} failed: " + "; ".join(sorted({f['error'] for f in failed}))[:300])
    return Verdict(fault=fault.to_dict(), landed=landed.to_dict(), starts=len(starts),
                   recorded=", ".join(words) or "no start failed", failed=failed, handed_back=handed,
                   went_on=client_exit == 0 and not lost and not hung, hung=hung,
                   recovery_s=None if began is None else round(max(0.0, began - landed.ended), 3),
                   succeeded_s=None if succeeded is None else round(succeeded - landed.ended, 3),
                   lost=lost, twice=twice, client_exit=client_exit)


def _next_success(bridge: LoggedProcess, after: float) -> tuple[float | None, float | None]:
    """When the first command to succeed after ``after`` began and when it succeeded (wall times)."""
    began: dict[str, float] = {}
    for when, line in bridge.lines_since(0.0):
        words = line.split()
        if "executing" in words and len(words) > words.index("executing") + 2:
            began[words[words.index("executing") + 2]] = when
        elif line.rstrip().endswith(COMMAND_SUCCEEDED.strip()) and when >= after and len(words) >= 2:
            return began.get(words[-2], when), when
    return None, None
