"""``lfp reproduce`` on the local executor against Ray's: wall time, and the same figures.

    python bench/bench_reproduce_executors.py --out DIR [--repeats 2] [--task T ...] [-- EXTRA REPRODUCE OPTIONS]

Collects the quick recipe's demonstrations once (``DIR/data``, not timed), then runs
``lfp reproduce --quick --data DIR/data --out DIR/<executor>-<k> --executor <executor>``
alternately for ``local`` and ``ray``, ``--repeats`` times each, every run training and
evaluating from scratch (a fresh out folder). Ray's run includes starting its one-node instance
(or joining ``RAY_ADDRESS``). Prints a markdown table: each run's wall time and its
train-and-evaluate stage (metrics.json ``timing_s``), the ratio of the medians, and whether every
run's success figures are the local executor's; writes that table to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import machine, publish, write_section  # noqa: E402
from lfp_baxter.lfp.runtime.executors import EXECUTORS  # noqa: E402


def _reproduce(out: Path, data: Path, executor: str, tasks: list[str], extra: list[str]) -> float:
    command = [sys.executable, "-m", "lfp_baxter.lfp.app.cli", "reproduce", "--quick", "--data", str(data), "--out", str(out),
               "--executor", executor, *(p for t in tasks for p in ("--task", t)), *extra]
    started = time.perf_counter()
    subprocess.run(command, check=True)
    return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--task", action="append", default=[])
    parser.add_argument("extra", nargs="*", help="more lfp reproduce options (after --)")
    args = parser.parse_args()
    data = args.out / "data"
    warm = args.out / "collect"
    if not (warm / "metrics.json").exists():  # the demonstrations, once, and every cache warmed
        _reproduce(warm, data, "local", args.task, args.extra)
    runs = []
    for k in range(args.repeats):
        for executor in EXECUTORS:
            out = args.out / f"{executor}-{k}"
            shutil.rmtree(out, ignore_errors=True)
            wall = _reproduce(out, data, executor, args.task, args.extra)
            metrics = json.loads((out / "metrics.json").read_text())
            runs.append({"executor": executor, "wall_s": wall, "stage_s": metrics["timing_s"]["train_and_evaluate"],
                         "tasks": metrics["tasks"]})
            print(f"bench_reproduce_executors: {executor} run {k + 1}: {wall:.1f} s", flush=True)
    reference = runs[0]["tasks"]
    median = {e: statistics.median(r["wall_s"] for r in runs if r["executor"] == e) for e in EXECUTORS}
    lines = [f"`python bench/bench_reproduce_executors.py --out DIR --repeats {args.repeats}` on {machine()}", "",
             "| run | executor | wall s | train and evaluate s | figures as local's |", "|---|---|---|---|---|"]
    for index, run in enumerate(runs, 1):
        lines.append(f"| {index} | {run['executor']} | {run['wall_s']:.1f} | {run['stage_s']:.1f} | "
                     f"{'yes' if run['tasks'] == reference else 'NO'} |")
    lines += ["", f"ray / local (median wall time): {median['ray'] / median['local']:.3f}x"]
    text = "\n".join(lines) + "\n"
    write_section("lfp reproduce on the local executor and on Ray", text)
    publish(text, args.out / "executors.md")
    return 0 if all(run["tasks"] == reference for run in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
