"""One evaluation over two robots against one: two ``lfp bridge`` sims (each its own process, real
arm motion, loopback Zenoh), the committed predictors, the same starts.

    MUJOCO_GL=egl python bench/bench_fleet.py [--starts 12 --max-steps 6 --repeats 3]

Times, in one run: the evaluation on one bridge as ``lfp evaluate --driver A`` runs it (the
driver in-process), on a fleet of that one robot (``lfp_baxter.lfp.runtime.fleet``: the robot in a child process),
and on a fleet of both (``--driver A --driver B``), each after its robots are connected; the
ratio one bridge / two bridges is the speed-up. Checks that every pass gives the first pass's
results, start for start. Writes the "Fleet: one evaluation over two robots" section of
docs/benchmarks.md. Run it alone: on 2 cores, two bridges and two clients share them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import evaluate  # noqa: E402
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy, Fleet  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import get_task  # noqa: E402

MODELS = ROOT / "docs" / "results" / "models"


def _trajectories(results) -> list[dict]:
    """Every field of every result but the robot and the scores: the trajectory and its verdict."""
    return [{k: v for k, v in r.to_dict().items() if k not in ("robot", "scores")} for r in results]


def _score_gap(results, reference) -> float:
    """The largest difference of any score from the reference's (same trajectories)."""
    return max((abs(step[m][a] - ref[m][a]) for r, q in zip(results, reference) for step, ref in zip(r.scores, q.scores)
                for m in ref for a in ref[m]), default=0.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=12, help="movetopos starts, evenly spread")
    parser.add_argument("--max-steps", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=3, help="timed passes of each way, taking turns (median)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    load_before = os.getloadavg()[0]
    task = get_task("movetopos")
    starts = task.starts[:: max(1, len(task.starts) // args.starts)][: args.starts]
    policy = CheckpointPolicy(MODELS, "sequence", "mse-minus-change")
    wanted = [(free_port(), "bench-a"), (free_port(), "bench-b")]
    with ThreadPoolExecutor(2) as pool:
        bridges = list(pool.map(lambda port_id: start_bridge(*port_id, "--realtime-factor", "0"), wanted))
    specs = [f"zenoh://127.0.0.1:{port}/{robot_id}" for port, robot_id in wanted]
    times: dict[str, list[float]] = {"one bridge, in-process": [], "one bridge, fleet": [], "two bridges, fleet": []}
    connect_s: dict[str, list[float]] = {label: [] for label in times}
    reference, same, passes, gaps = None, 0, 0, {label: 0.0 for label in times}

    def in_process(spec):  # today's lfp evaluate --driver A: (connect, run a pass)
        driver = open_driver(spec).connect()
        return driver, lambda: evaluate(driver, policy(driver, task), task, starts, args.max_steps, progress=False)

    def fleet_of(robots):  # lfp evaluate --driver A [--driver B]
        fleet = Fleet.open(robots, progress=False, open_driver=open_driver)
        return fleet, lambda: fleet.evaluate(policy, task, starts, args.max_steps, progress=False)

    ways = {"one bridge, in-process": lambda: in_process(specs[0]),
            "one bridge, fleet": lambda: fleet_of(specs[:1]), "two bridges, fleet": lambda: fleet_of(specs)}
    try:
        # An untimed pass finds the retract points of the cells visited (once per machine, cached
        # on disk when the driver closes): the timed passes measure the loop. The ways then take
        # turns, each opened afresh (connecting is timed apart), so that the machine's drift
        # reaches all alike; the first timed pass is the reference every other must equal.
        driver, run = in_process(specs[0])
        run()
        driver.close()
        for _ in range(args.repeats):
            for label, way in ways.items():
                t0 = time.perf_counter()
                opened, run = way()
                connect_s[label].append(time.perf_counter() - t0)
                try:
                    t0 = time.perf_counter()
                    results = run()
                    times[label].append(time.perf_counter() - t0)
                finally:
                    opened.close()
                reference = reference or results
                same, passes = same + (_trajectories(results) == _trajectories(reference)), passes + 1
                gaps[label] = max(gaps[label], _score_gap(results, reference))
        ran = {name: [r.robot for r in results].count(name) for name in specs}  # in the last two-bridge pass
    finally:
        for bridge in bridges:
            stop_bridge(bridge)
    median = {label: float(np.median(values)) for label, values in times.items()}
    ratio = median["one bridge, in-process"] / median["two bridges, fleet"]
    steps = sum(r.steps for r in reference)
    ran_text = ", ".join(f"{name.rsplit('/', 1)[-1]} {count}" for name, count in ran.items())
    rows = [f"| {label} | {median[label]:.1f} | {median[label] / steps * 1000:.0f} | "
            f"{np.median(connect_s[label]):.1f} | {gaps[label]:.1e} |" for label in times]
    body = "\n".join([
        f"Written by `python bench/bench_fleet.py --starts {args.starts} --max-steps {args.max_steps} --repeats "
        f"{args.repeats}` on {machine()}: two `lfp bridge --backend sim` processes (real arm motion), loopback "
        f"Zenoh, the committed predictors (`docs/results/models`), movetopos in sequence mode from {len(starts)} "
        f"evenly spread starts, at most {args.max_steps} steps ({steps} steps a pass), one torch thread per "
        f"client. Medians of {args.repeats} timed passes each, the three ways taking turns, each opened afresh, "
        "after an untimed pass that caches the retract points of the cells visited; connecting: opening the driver "
        "(the fleet: starting its robots' processes and connecting them side by side), timed apart.",
        "",
        "| evaluation | wall time s | per step ms | connecting s | largest score difference from the first timed pass |",
        "|---|---|---|---|---|",
        *rows,
        "",
        f"Two bridges against one (`lfp evaluate --driver A --driver B` against `--driver A`): **{ratio:.2f}x** "
        f"faster. Starts run per robot in the last two-bridge pass: {ran_text}. Every timed pass gave the first "
        f"timed pass's trajectories and verdicts, start for start, in every field but the scores: {same} of "
        f"{passes}. The scores differ as much between one robot's own passes as between robots: with real arm "
        "motion the puck comes to rest a hair's breadth apart run to run (scores are about 1e-3).",
        "",
        "On this 2-core machine the two bridges' physics and rendering and the two clients' planning, arm "
        "removal and networks share two cores, so the speed-up is bounded well below 2x; each robot of a "
        "fleet brings its own machine in a real deployment. The machine's load average (1 min) was "
        f"{load_before:.1f} at the start and {os.getloadavg()[0]:.1f} at the end (other work shares it; the "
        "ratio moves with it).",
    ])
    write_section("Fleet: one evaluation over two robots", body)
    print(body)
    return 0 if same == passes else 1


if __name__ == "__main__":
    sys.exit(main())
