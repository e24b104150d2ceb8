"""What going through the Zenoh bridge costs: one grid action, one observation and a short
evaluation, remote (``lfp bridge`` in its own process, loopback) against in-process, in one run.

    MUJOCO_GL=egl python bench/bench_zenoh_overhead.py [--repeats 10] [--passes 2]

The two paths alternate call by call (and pass by pass for the evaluation), so a change in the
machine's load during the run falls on both. Writes the "Zenoh bridge overhead" section of
docs/benchmarks.md. Goals: the remote evaluation takes <= 1.1x the in-process wall time, a
grid action <= 1.2x. Run it alone: the machine has 2 cores.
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
from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import evaluate  # noqa: E402
from lfp_baxter.core.grid import Action, Cell  # noqa: E402
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, LfPPolicy  # noqa: E402
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import get_task  # noqa: E402
from lfp_baxter.lfp.observation.grid_view import GridView  # noqa: E402

GOAL = 1.1  # evaluation, remote / in-process
ACTION_GOAL = 1.2  # one grid action
STARTS = [Cell(2, 1), Cell(12, 7), Cell(6, 3), Cell(10, 2), Cell(1, 6), Cell(13, 4)]


def _policy(view) -> LfPPolicy:
    torch.manual_seed(0)  # untrained but seeded: the same choices on both paths
    config = PredNetConfig(channels=3, height=36, width=60, stack_sizes=(3, 16, 32), r_stack_sizes=(3, 16, 32))
    return LfPPolicy(PredNet(config).eval(), ActionPredictors([PredNet(config).eval() for _ in range(4)]), view)


def _alternating_ms(drivers: dict, repeats: int, call) -> dict[str, list[float]]:
    """``call(driver, k)`` timed ``repeats`` times per driver, the drivers taking turns."""
    times = {name: [] for name in drivers}
    for k in range(repeats):
        for name, driver in drivers.items():
            t0 = time.perf_counter()
            call(driver, k)
            times[name].append((time.perf_counter() - t0) * 1000)
    return times


def _up_and_down(driver, k: int) -> None:
    driver.perform(Action.UP if k % 2 == 0 else Action.DOWN)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=6)
    parser.add_argument("--passes", type=int, default=2, help="timed evaluation passes per path")
    args = parser.parse_args()
    torch.set_num_threads(1)
    port = free_port()
    bridge = start_bridge(port, "bench", "--realtime-factor", "0")  # as the figures were measured
    try:
        with open_driver("sim") as local, open_driver(f"zenoh://127.0.0.1:{port}/bench") as remote:
            drivers = {"in-process": local, "remote": remote}
            figures = {name: {} for name in drivers}
            for driver in drivers.values():
                driver.reset_puck(Cell(7, 4))
                driver.observe()
            for key, call in (("action", _up_and_down), ("observe", lambda driver, k: driver.observe())):
                for name, times in _alternating_ms(drivers, args.repeats, call).items():
                    figures[name][key] = times
            task = get_task("movetopos")
            views = {name: GridView.from_camera(d.describe()["camera"], 36, 60) for name, d in drivers.items()}
            visited = {}
            # A first pass finds the retract points of the cells visited (once per machine, cached
            # on disk) so that the timed passes measure the loop, not that search.
            for name, driver in drivers.items():
                evaluate(driver, _policy(views[name]), task, STARTS, max_steps=args.max_steps, progress=False)
            for _ in range(args.passes):
                for name, driver in drivers.items():
                    t0 = time.perf_counter()
                    results = evaluate(driver, _policy(views[name]), task, STARTS, max_steps=args.max_steps,
                                       progress=False)
                    figures[name].setdefault("evaluate_s", []).append(time.perf_counter() - t0)
                    visited.setdefault(name, []).append([r.visited for r in results])
    finally:
        stop_bridge(bridge)
    evaluate_s = {name: float(np.median(figures[name]["evaluate_s"])) for name in figures}
    ratio = evaluate_s["remote"] / evaluate_s["in-process"]
    action_ratio = np.median(figures["remote"]["action"]) / np.median(figures["in-process"]["action"])
    same = sum(a == b for a, b in zip(visited["in-process"][-1], visited["remote"][-1]))
    rows = []
    for key, label in (("action", "one grid action (look, pick-and-place with real arm motion, look again)"),
                       ("observe", "one observation (camera frame + joint state + arm removal)")):
        a, b = np.median(figures["in-process"][key]), np.median(figures["remote"][key])
        rows.append(f"| {label} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
    body = "\n".join([
        f"Written by `python bench/bench_zenoh_overhead.py --repeats {args.repeats} --passes {args.passes}` on "
        f"{machine()}: `lfp bridge --backend sim` in its own process, the client on loopback Zenoh (protocol "
        "v2: one `pick_place` message per grid action), against the sim driver in-process, in the same run, "
        f"the two taking turns call by call. Medians of {args.repeats} calls; the evaluation: median of "
        f"{args.passes} timed passes each, after a first pass that finds and caches the retract points of the "
        "cells visited. A grid action is closed through the camera on both paths (look, pick-and-place, look).",
        "",
        "| | in-process ms | through the bridge ms | ratio |",
        "|---|---|---|---|",
        *rows,
        f"| evaluation of {len(STARTS)} movetopos starts, {args.max_steps} steps at most (s) | "
        f"{evaluate_s['in-process']:.2f} | {evaluate_s['remote']:.2f} | **{ratio:.2f}** |",
        "",
        f"Goals: the remote evaluation <= {GOAL}x the in-process wall time: {'met' if ratio <= GOAL else 'missed'}; "
        f"a grid action <= {ACTION_GOAL}x: {'met' if action_ratio <= ACTION_GOAL else 'missed'} "
        f"({action_ratio:.2f}x). The same trajectories both ways: {same} of {len(STARTS)}.",
    ])
    write_section("Zenoh bridge overhead", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
