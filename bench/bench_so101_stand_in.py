"""The SO-101 over its servo bus (the vendor's SDK, a pty, the sim-backed stand-in) against the
sim-direct SO-101, start for start.

    MUJOCO_GL=egl python bench/bench_so101_stand_in.py [--sample 8] [--metric mse-minus-change]

The chain: ``lfp bridge --backend so101 --stand-in --no-envelope`` (``So101Hardware`` over
``ServoBus`` over the unmodified ``scservo_sdk``, talking STS3215 packets through a pseudo-terminal
to the stand-in, whose servos are the MuJoCo SO-101 read through a mounting of its own) and the
Zenoh driver in this process, against ``open_driver("sim+robot=so101")`` in this process. Both run
the Baxter's committed networks (no retraining) from every ``--sample``-th start of both tasks in
both modes; the two paths must agree on every start (success, steps, the cells visited, the
actions). Writes the "The SO-101 over its servo bus" section of docs/benchmarks.md. Run it alone:
the machine has 2 cores, and the bridge paces the servos in real time.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT, free_port, start_bridge, stop_bridge  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import evaluate  # noqa: E402
from lfp_baxter.lfp.policy.config import PolicyConfig  # noqa: E402
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import get_task  # noqa: E402

MODELS = ROOT / "docs" / "results" / "models"
COMPARED = ("success", "steps", "visited", "actions")


def _run(driver, task, mode: str, metric: str, starts) -> tuple[list, float]:
    policy = CheckpointPolicy(MODELS, mode, PolicyConfig(metric=metric))(driver, task)
    started = time.perf_counter()
    results = evaluate(driver, policy, task, starts, 50, progress=True)
    return results, time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=8, help="every N-th start of each task (default 8)")
    parser.add_argument("--metric", default="mse-minus-change", help="the policy's metric (default mse-minus-change)")
    args = parser.parse_args()
    if args.sample < 1:
        parser.error("--sample must be at least 1")
    torch.set_num_threads(1)
    port = free_port()
    bridge = start_bridge(port, "benchso101", "--backend", "so101", "--stand-in", "--no-envelope")
    rows, differing, wall = [], [], {"bus": 0.0, "direct": 0.0}
    try:
        with open_driver("sim+robot=so101") as direct, open_driver(f"zenoh://127.0.0.1:{port}/benchso101") as bus:
            for name in ("movetopos", "pushpull"):
                task = get_task(name)
                starts = list(task.starts)[::args.sample]
                for mode in ("single", "sequence"):
                    print(f"bench: {name} {mode}: {len(starts)} starts on each path", file=sys.stderr, flush=True)
                    on_bus, bus_s = _run(bus, task, mode, args.metric, starts)
                    on_sim, sim_s = _run(direct, task, mode, args.metric, starts)
                    wall["bus"] += bus_s
                    wall["direct"] += sim_s
                    same = 0
                    for a, b in zip(on_bus, on_sim, strict=True):
                        if all(getattr(a, k) == getattr(b, k) for k in COMPARED):
                            same += 1
                        else:
                            differing.append(f"{name} {mode} from {a.start}")
                    rows.append((name, mode, len(starts), same, sum(r.success for r in on_bus),
                                 sum(r.success for r in on_sim)))
    finally:
        stop_bridge(bridge)
    total = sum(r[2] for r in rows)
    body = [
        f"`MUJOCO_GL=egl python bench/bench_so101_stand_in.py --sample {args.sample} --metric {args.metric}` "
        f"({machine()}). The Baxter's committed networks, no retraining, on the SO-101 through its servo bus "
        "(the vendor's SDK over a pty to the sim-backed stand-in, `lfp bridge --backend so101 --stand-in`) and "
        "on the sim-direct SO-101, from the same starts.",
        "",
        "| task | mode | starts | equal start for start | success through the bus | success sim-direct |",
        "|---|---|---|---|---|---|",
        *(f"| {t} | {m} | {n} | {s} | {b} | {d} |" for t, m, n, s, b, d in rows),
        "",
        f"{total - len(differing)} of {total} starts equal (success, steps, cells visited, actions)"
        + (f"; differing: {', '.join(differing)}" if differing else "")
        + f". Wall time: {wall['bus'] / 60:.1f} min through the bus (servos paced in real time), "
        f"{wall['direct'] / 60:.1f} min sim-direct.",
    ]
    write_section("The SO-101 over its servo bus", "\n".join(body))
    print("\n".join(body))
    return 0 if not differing else 1


if __name__ == "__main__":
    sys.exit(main())
