"""What going through the Zenoh bridge costs: one grid action, one observation and a short
evaluation, remote (``lfp bridge`` in its own process, loopback) against in-process, in one run.

    MUJOCO_GL=egl python bench/bench_zenoh_overhead.py [--repeats 10]

Writes the "Zenoh bridge overhead" section of docs/benchmarks.md. Goal: the remote evaluation
takes <= 1.1x the in-process wall time. Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from drivers.registry import open_driver  # noqa: E402
from drivers.zenoh_remote.process import free_port, start_bridge, stop_bridge  # noqa: E402
from lfp.evaluate import evaluate  # noqa: E402
from lfp.grid import Action, Cell  # noqa: E402
from lfp.policy import ActionPredictors, LfPPolicy  # noqa: E402
from lfp.prednet import PredNet, PredNetConfig  # noqa: E402
from lfp.tasks import get_task  # noqa: E402
from lfp.view import GridView  # noqa: E402

GOAL = 1.1
STARTS = [Cell(2, 1), Cell(12, 7), Cell(6, 3), Cell(10, 2), Cell(1, 6), Cell(13, 4)]


def _policy(view) -> LfPPolicy:
    torch.manual_seed(0)  # untrained but seeded: the same choices on both paths
    config = PredNetConfig(channels=3, height=36, width=60, stack_sizes=(3, 16, 32), r_stack_sizes=(3, 16, 32))
    return LfPPolicy(PredNet(config).eval(), ActionPredictors([PredNet(config).eval() for _ in range(4)]), view)


def _action_ms(driver, repeats: int) -> list[float]:
    driver.reset_puck(Cell(7, 4))
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        driver.perform(Action.UP if k % 2 == 0 else Action.DOWN)
        times.append((time.perf_counter() - t0) * 1000)
    return times


def _observe_ms(driver, repeats: int) -> list[float]:
    driver.observe()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        driver.observe()
        times.append((time.perf_counter() - t0) * 1000)
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=6)
    args = parser.parse_args()
    torch.set_num_threads(1)
    port = free_port()
    bridge = start_bridge(port, "bench")
    try:
        with open_driver("sim") as local, open_driver(f"zenoh://127.0.0.1:{port}/bench") as remote:
            figures = {"in-process": {}, "remote": {}}
            for name, driver in (("in-process", local), ("remote", remote)):
                figures[name]["action"] = _action_ms(driver, args.repeats)
                figures[name]["observe"] = _observe_ms(driver, args.repeats)
            task = get_task("movetopos")
            visited = {}
            for name, driver in (("in-process", local), ("remote", remote)):
                view = GridView.from_camera(driver.describe()["camera"], 36, 60)
                # A first pass finds the retract points of the cells visited (once per machine,
                # cached on disk) so that the timed pass measures the loop, not that search.
                evaluate(driver, _policy(view), task, STARTS, max_steps=args.max_steps, progress=False)
                t0 = time.perf_counter()
                results = evaluate(driver, _policy(view), task, STARTS, max_steps=args.max_steps, progress=False)
                figures[name]["evaluate_s"] = time.perf_counter() - t0
                visited[name] = [r.visited for r in results]
    finally:
        stop_bridge(bridge)
    ratio = figures["remote"]["evaluate_s"] / figures["in-process"]["evaluate_s"]
    same = sum(a == b for a, b in zip(visited["in-process"], visited["remote"]))
    rows = []
    for key, label in (("action", "one grid action (plan + execute pick-and-place, real arm motion)"),
                       ("observe", "one observation (camera frame + joint state + arm removal)")):
        a, b = np.median(figures["in-process"][key]), np.median(figures["remote"][key])
        rows.append(f"| {label} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
    body = "\n".join([
        f"Written by `python bench/bench_zenoh_overhead.py --repeats {args.repeats}` on {machine()}: `lfp bridge "
        "--backend sim` in its own process, the client on loopback Zenoh, against the sim driver in-process, in "
        f"the same run. Medians of {args.repeats} calls; the evaluation timed on its second pass (the first finds "
        "and caches the retract points of the cells visited).",
        "",
        "| | in-process ms | through the bridge ms | ratio |",
        "|---|---|---|---|",
        *rows,
        f"| evaluation of {len(STARTS)} movetopos starts, {args.max_steps} steps at most (s) | "
        f"{figures['in-process']['evaluate_s']:.2f} | {figures['remote']['evaluate_s']:.2f} | **{ratio:.2f}** |",
        "",
        f"Goal: the remote evaluation <= {GOAL}x the in-process wall time: "
        f"{'met' if ratio <= GOAL else 'missed'}. The same trajectories both ways: {same} of {len(STARTS)}.",
    ])
    write_section("Zenoh bridge overhead", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
