"""Success of ``lfp evaluate`` runs against the committed closed-loop run of the four action
networks, on the same starts (docs/results/action_conditional.md).

    python bench/compare_closed_loop.py EVAL_DIR [EVAL_DIR ...]

Each EVAL_DIR holds ``<task>/trajectories-<task>-<mode>.jsonl`` (one ``lfp evaluate --task <task>
--out EVAL_DIR/<task>`` per task). The reference is docs/results/closed-loop's JSON lines under
the same metric, restricted to the starts each run has. Prints a markdown table: per task and
mode, the starts that ran, success, no deviation (of the successes, as lfp_baxter.lfp.evaluation.evaluate counts it),
first single-image action correct, errors.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REFERENCE = Path(__file__).resolve().parents[1] / "docs" / "results" / "closed-loop"


def read_lines(path: Path) -> dict[tuple[int, int], dict]:
    return {tuple(line["start"]): line for line in map(json.loads, path.read_text().splitlines()) if line}


def figures(lines: list[dict]) -> str:
    n = len(lines)
    rate = lambda key: f"{sum(bool(l[key]) for l in lines)}/{n}"  # noqa: E731
    first = rate("first_action_correct") if lines and lines[0]["mode"] == "single" else ""
    errors = sum(l["error"] is not None for l in lines)
    successes = [l for l in lines if l["success"]]  # as lfp_baxter.lfp.evaluation.evaluate.summarise: deviation of the successes
    return f"{rate('success')} | {sum(not l['deviated'] for l in successes)}/{len(successes)} | {first} | {errors}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+")
    args = parser.parse_args()
    print("| run | task | mode | starts | success | no deviation | first action correct | errors |")
    print("|---|---|---|---|---|---|---|---|")
    for run in args.runs:
        for log in sorted(run.glob("*/trajectories-*-*.jsonl")):
            task, mode = log.stem.split("-")[1:3]
            lines = read_lines(log)
            if not lines:
                continue
            metric = next(iter(lines.values()))["metric"]
            reference = read_lines(REFERENCE / f"{metric}-{task}-{mode}.jsonl")
            starts = [s for s in lines if s in reference]
            missing = len(lines) - len(starts)
            print(f"| {run.name} | {task} | {mode} | {len(lines)} | {figures([lines[s] for s in lines])} |")
            print(f"| four networks (committed, same starts{f'; {missing} not in it' if missing else ''}) | {task} | "
                  f"{mode} | {len(starts)} | {figures([reference[s] for s in starts])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
