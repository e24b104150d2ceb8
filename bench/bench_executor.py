"""One full evaluation with ``--executor local`` and with ``--executor ray``, start-up included.

    MUJOCO_GL=egl python bench/bench_executor.py [--task movetopos --mode sequence --sample 0
        --driver sim --max-steps 50 --threads 1]

Runs ``lfp evaluate`` (a process of its own each time, timed from its start to its exit: imports,
Ray's start-up or joining, the actors' sims and policies, every start) four ways on the same
starts: the local executor; Ray on one node with one actor (the like-for-like cost of Ray: one sim,
as the local executor has); Ray on one node with its default actors (the CPUs // ``--threads``);
and Ray on a two-node cluster on loopback (``ray.cluster_utils.Cluster``: a head with one CPU and
resource ``node-a``, a worker node with one CPU and ``node-b``; ``RAY_ADDRESS`` names it). Checks
that every way gives the local executor's trajectories start for start (with the same
``--threads``, exactly: every field of every line) and so the same figures. Writes the "Executors:
local and Ray" section of docs/benchmarks.md. Run it alone on a quiet machine.

``--sample 0`` (the default) is every start of the task (movetopos: about 500); ``--sample N``
about N evenly spread, ``--driver sim+kinematic`` for a quicker run without arm motion.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import BENCHMARKS_MD, machine, write_section  # noqa: E402
from lfp_baxter.lfp.runtime.executors.ray_cluster import LOOPBACK, keep_to_loopback  # noqa: E402

keep_to_loopback()  # this process's Ray and every lfp evaluate it starts (they inherit its environment)

MODELS = ROOT / "docs" / "results" / "models"
GOAL = 1.15  # Ray on one node at most this many times the local executor's wall time


def run_evaluate(args, out: Path, extra: list[str], env: dict) -> float:
    """Wall seconds of one ``lfp evaluate`` into ``out``, start-up included."""
    command = [sys.executable, "-m", "lfp_baxter.lfp.app.cli", "evaluate", "--models", str(args.models), "--out", str(out),
               "--task", args.task, "--mode", args.mode, "--sample", str(args.sample), "--driver", args.driver,
               "--max-steps", str(args.max_steps), "--threads", str(args.threads), "--no-progress", *extra]
    started = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return wall


def trajectories(out: Path, task: str, mode: str) -> list[dict]:
    """The log's lines, less the robot that ran each (a Ray fleet names its actors)."""
    lines = (out / f"trajectories-{task}-{mode}.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k != "robot"} for line in lines]


def _path(line: dict) -> tuple:
    """What a trajectory is, less its scores: where the puck was seen, what was done, the verdict."""
    return tuple(json.dumps(line.get(key)) for key in ("start", "visited", "actions", "success", "steps", "deviated",
                                                       "first_action_correct", "error"))


def _figures(log: list[dict]) -> tuple[int, int, int]:
    """(successes, successes without deviation, first actions right): what the tables count."""
    return (sum(line["success"] for line in log), sum(line["success"] and not line["deviated"] for line in log),
            sum(line["first_action_correct"] for line in log))


def _largest_score_gap(log: list[dict], reference: list[dict]) -> float:
    """The largest difference of any score between the two logs' lines, start for start."""
    gap = 0.0
    for line, other in zip(log, reference):
        for step, other_step in zip(line["scores"], other["scores"]):
            for metric, by_action in step.items():
                for action, score in by_action.items():
                    gap = max(gap, abs(score - other_step.get(metric, {}).get(action, score)))
    return gap


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="movetopos")
    parser.add_argument("--mode", default="sequence", choices=("sequence", "single"))
    parser.add_argument("--sample", type=int, default=0, help="about this many evenly spread starts (0: all)")
    parser.add_argument("--driver", default="sim", help="sim (real arm motion) or sim+kinematic")
    parser.add_argument("--max-steps", type=int, default=50)
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the local run and of each actor")
    parser.add_argument("--models", type=Path, default=MODELS)
    parser.add_argument("--markdown", type=Path, default=BENCHMARKS_MD, help="the page the section is written to")
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    load_before = os.getloadavg()[0]
    walls: dict[str, float] = {}
    logs: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-executor-") as folder:
        folder = Path(folder)

        def way(label: str, extra: list[str], environment: dict) -> None:
            out = folder / label.replace(" ", "-").replace(",", "")
            walls[label] = run_evaluate(args, out, extra, environment)
            logs[label] = trajectories(out, args.task, args.mode)
            print(f"{label}: {walls[label]:.1f} s", file=sys.stderr, flush=True)

        way("local", ["--executor", "local"], env)
        way("ray, one node, 1 actor", ["--executor", "ray", "--actors", "1"], env)
        way("ray, one node, default actors", ["--executor", "ray"], env)

        from ray.cluster_utils import Cluster

        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "resources": {"node-a": 1},
                                                                "include_dashboard": False, "node_ip_address": LOOPBACK})
        try:
            cluster.add_node(num_cpus=1, resources={"node-b": 1}, node_ip_address=LOOPBACK)
            cluster.wait_for_nodes()
            way("ray, two nodes on loopback", ["--executor", "ray"], {**env, "RAY_ADDRESS": cluster.address})
        finally:
            cluster.shutdown()

    reference = logs["local"]
    starts = len(reference)
    identical = {label: log == reference for label, log in logs.items()}
    same_path = {label: [_path(line) for line in log] == [_path(line) for line in reference]
                 for label, log in logs.items()}
    figures = {label: _figures(log) for label, log in logs.items()}
    score_gap = {label: _largest_score_gap(log, reference) for label, log in logs.items()}
    successes = sum(line["success"] for line in reference)
    steps = sum(line["steps"] for line in reference)
    rows = [f"| {label} | {walls[label]:.1f} | {walls[label] / walls['local']:.2f}x | "
            f"{'yes' if same_path[label] else '**no**'} | {'yes' if figures[label] == figures['local'] else '**no**'} | "
            f"{'yes' if identical[label] else f'no: scores apart by up to {score_gap[label]:.1e}'} |"
            for label in walls]
    ratio = walls["ray, one node, 1 actor"] / walls["local"]
    default = walls["ray, one node, default actors"] / walls["local"]
    body = "\n".join([
        f"Written by `python bench/bench_executor.py --task {args.task} --mode {args.mode} --sample {args.sample} "
        f"--driver {args.driver} --max-steps {args.max_steps} --threads {args.threads}` on {machine()}: "
        f"`lfp evaluate` of {args.task} in {args.mode} mode from {starts} starts ({steps} steps, "
        f"{successes} successes), the committed predictors, {args.threads} torch thread(s) in the local run and in "
        "each actor. Each wall time is one `lfp evaluate` process from its start to its exit: imports, Ray's "
        "start-up (or joining the cluster), the actors' sims and policies, every start.",
        "",
        "| executor | wall time s | of local | the same trajectories (cells, actions, verdicts), start for start "
        "| the same figures | every field of every line equal |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"`--executor ray` on one node as a user runs it (its default actors) costs **{default:.2f}x** the local "
        f"executor's wall time (goal: <= {GOAL}x: {'met' if default <= GOAL else '**missed**'}); with one actor (the "
        f"local executor's one sim, on Ray: Ray's own cost, like for like) **{ratio:.2f}x**. The default actors "
        "are the node's CPUs // `--threads`; the two-node cluster is a head and a worker node on this machine, "
        "one CPU each (`ray.cluster_utils.Cluster`, separate raylet processes), one actor on each. Where several "
        "sims share the starts, each sim's arm comes to each start from another pose than the one sim's does, so "
        "the puck comes to rest a hair's breadth apart and the scores differ in their last digits (as between "
        "two robots of a fleet, lfp/runtime/fleet.py); the cells, actions and verdicts do not. The machine's load "
        f"average (1 min) was {load_before:.1f} at the start and {os.getloadavg()[0]:.1f} at the end.",
    ])
    write_section("Executors: local and Ray", body, args.markdown)
    print(body)
    return 0 if all(same_path.values()) and all(f == figures["local"] for f in figures.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
