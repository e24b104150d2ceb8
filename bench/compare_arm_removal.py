"""The learning core's evaluation with arm removal in the loop, against the renderer's oracle.

    python bench/compare_arm_removal.py --models MODELS --out DIR [--jobs 2] [--executor local|ray]
                                        [--publish docs/results/arm_removal.md]

Runs ``lfp evaluate`` for both tasks in both modes twice with the same trained predictors: with
the sim's default robot images (the arm removed by the robot model and the calibrated camera) and
with ``--driver sim+robot-hidden`` (the robot hidden by the renderer). Evaluations already
finished in DIR are kept. Writes DIR/comparison.md (and ``--publish``es it): success, no
deviation and how many trajectories are the same start for start. The evaluations run as the
jobs of :mod:`lfp_baxter.lfp.runtime.job_graph`, ``--jobs`` at a time: worker processes here, or with ``--executor ray``
tasks of the Ray cluster at ``RAY_ADDRESS`` (else of a one-node instance; MODELS and DIR on a path
every node sees).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import machine, publish  # noqa: E402
from lfp_baxter.lfp.runtime.job_graph import EXECUTORS, Job, lfp_command, run_jobs  # noqa: E402

IMAGES = {"removed": "sim", "hidden": "sim+robot-hidden"}
RUNS = [(task, mode) for task in ("movetopos", "pushpull") for mode in ("sequence", "single")]


def evaluate_jobs(models: Path, out: Path) -> list[Job]:
    """An ``lfp evaluate`` per robot-image kind, task and mode not finished in ``out`` yet."""
    jobs = []
    for task, mode in RUNS:
        for images in IMAGES:
            folder = out / images / f"{task}-{mode}"
            if not (folder / "summary.json").exists():
                jobs.append(Job(f"evaluate {task} {mode} ({images})", lfp_command(
                    "evaluate", "--models", str(models), "--out", str(folder), "--task", task, "--mode", mode,
                    "--driver", IMAGES[images], "--threads", "1"), folder / "evaluate.log"))
    return jobs


def _trajectories(folder: Path, task: str, mode: str) -> dict:
    lines = (folder / f"trajectories-{task}-{mode}.jsonl").read_text().splitlines()
    return {tuple(t["start"]): t for t in map(json.loads, lines)}


def comparison(out: Path) -> str:
    rows = ["| task | mode | starts | success %, arm removed | success %, robot hidden | no deviation %, removed "
            "/ hidden | same trajectory |", "|---|---|---|---|---|---|---|"]
    for task, mode in RUNS:
        figures, runs = {}, {}
        for images in IMAGES:
            folder = out / images / f"{task}-{mode}"
            figures[images] = json.loads((folder / "summary.json").read_text())["tasks"][task][mode]
            runs[images] = _trajectories(folder, task, mode)
        same = sum(runs["removed"][s]["visited"] == runs["hidden"][s]["visited"] for s in runs["hidden"])

        def pct(value):
            return "-" if value is None else f"{100 * value:.1f}"

        removed, hidden = figures["removed"], figures["hidden"]
        rows.append(f"| {task} | {mode} | {hidden['trajectories']} | {pct(removed['success_rate'])} | "
                    f"{pct(hidden['success_rate'])} | {pct(removed.get('no_deviation_rate'))} / "
                    f"{pct(hidden.get('no_deviation_rate'))} | {same} of {len(runs['hidden'])} |")
    return "\n".join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, required=True, help="folder written by lfp train")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--jobs", type=int, default=2, help="evaluations at a time")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local: worker processes here (default); ray: tasks of the Ray cluster at RAY_ADDRESS, "
                             "else of a one-node instance")
    parser.add_argument("--publish", type=Path, help="also write the comparison here")
    args = parser.parse_args()
    run_jobs(evaluate_jobs(args.models, args.out), args.jobs, 1, executor=args.executor)
    text = "\n".join([
        "# Arm removal in the loop",
        "",
        f"Written by `python bench/compare_arm_removal.py --models {args.models} --out {args.out}` on {machine()}.",
        "The same trained predictors (the committed run's, [report.md](report.md)), the default metric, every start,",
        "real arm motion; the robot's images made by model-based arm removal (the default) or by the renderer",
        "hiding the robot (the oracle, `--driver sim+robot-hidden`).",
        "",
        comparison(args.out),
        "",
    ])
    publish(text, args.out / "comparison.md", args.publish)
    return 0


if __name__ == "__main__":
    sys.exit(main())
