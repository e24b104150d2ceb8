"""What the Gymnasium environment costs over its driver: ``env.step`` against the driver's own
``perform`` + ``observe``, the same actions on the same sim, many steps.

    MUJOCO_GL=egl python bench/bench_gym_env.py [--steps 200] [--driver sim --driver sim+kinematic]

For each driver spec and each observation (``image``; ``grid``, whose driver path also rectifies
the image with the same ``GridView``), one environment is made with ``gymnasium.make`` (its
wrappers included, as a user gets it) and the two paths take turns on its one driver, a square of
four actions each (up, right, down, left: the puck ends where it began, away from the goal), so
a change in the machine's load falls on both. Writes the "Gymnasium environment step overhead"
section of docs/benchmarks.md. Goal: env.step <= 1.05x perform + observe (medians). Run it alone:
the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import lfp_baxter.lfp.app.envs  # noqa: E402,F401  (registers the ids)
from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.grid import ACTIONS, Action  # noqa: E402

GOAL = 1.05  # env.step / (perform + observe)
SQUARE = (Action.UP, Action.RIGHT, Action.DOWN, Action.LEFT)
START = (5, 2)  # pushpull: the square (5, 2) (5, 3) (6, 3) (6, 2) holds no goal


def _measure(spec: str, observation: str, steps: int, bar) -> dict:
    """Per-step milliseconds of each path on one environment's driver, the paths taking turns."""
    env = gym.make("lfp/PushPull-v0", driver=spec, observation=observation, max_steps=10 * steps + 10)
    inner = env.unwrapped
    driver, view = inner.driver, inner.grid_view
    try:
        env.reset(options={"start": START})
        times = {"env": [], "driver": []}
        seen = {"env": [], "driver": []}
        for action in SQUARE:  # warm-up: the retract points of the square's cells are found once
            env.step(ACTIONS.index(action))
        while len(times["env"]) < steps:
            for action in SQUARE:
                t0 = time.perf_counter()
                _, _, terminated, truncated, info = env.step(ACTIONS.index(action))
                times["env"].append((time.perf_counter() - t0) * 1000)
                seen["env"].append(info["cell"])
                if terminated or truncated or info["error"]:
                    raise RuntimeError(f"the square left the episode: {info}")
            for action in SQUARE:
                t0 = time.perf_counter()
                outcome = driver.perform(action)
                image = driver.observe().image
                if view is not None:
                    view(image)
                times["driver"].append((time.perf_counter() - t0) * 1000)
                seen["driver"].append((outcome.cell.x, outcome.cell.y))
            bar.update(len(SQUARE))
    finally:
        env.close()
    env_ms, driver_ms = float(np.median(times["env"])), float(np.median(times["driver"]))
    return {"env_ms": env_ms, "driver_ms": driver_ms, "ratio": env_ms / driver_ms,
            "mean_ratio": float(np.mean(times["env"]) / np.mean(times["driver"])),
            "same_cells": seen["env"] == seen["driver"], "steps": len(times["env"])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="timed steps per path, per driver and observation")
    parser.add_argument("--driver", action="append", help="a driver spec (repeatable; default: sim, sim+kinematic)")
    args = parser.parse_args()
    if args.steps < len(SQUARE):
        parser.error(f"--steps must be at least {len(SQUARE)}")
    specs = args.driver or ["sim", "sim+kinematic"]
    cases = [(spec, observation) for spec in specs for observation in ("image", "grid")]
    figures = {}
    with tqdm(total=len(cases) * args.steps, desc="bench_gym_env", unit="step", file=sys.stderr) as bar:
        for spec, observation in cases:
            bar.set_postfix_str(f"{spec}, {observation}")
            figures[spec, observation] = _measure(spec, observation, args.steps, bar)
    rows = []
    for (spec, observation), f in figures.items():
        driver_path = "perform + observe" + (" + GridView" if observation == "grid" else "")
        rows.append(f"| `{spec}` | `{observation}` | {driver_path} | {f['driver_ms']:.1f} | {f['env_ms']:.1f} | "
                    f"**{f['ratio']:.3f}** | {f['mean_ratio']:.3f} |")
    worst = max(f["ratio"] for f in figures.values())
    same = all(f["same_cells"] for f in figures.values())
    command = f"python bench/bench_gym_env.py --steps {args.steps}" + "".join(f" --driver {s}" for s in specs)
    body = "\n".join([
        f"Written by `{command}` on {machine()}: `gymnasium.make(\"lfp/PushPull-v0\", driver=..., "
        "observation=...)` (Gymnasium's wrappers included) against the same environment's driver called "
        f"directly, the two paths taking turns, a square of four actions each (up, right, down, left from {START}), "
        f"after one warm-up square. Medians (and the ratio of means) of {args.steps} steps per path. The `grid` "
        "driver path also rectifies the image with the environment's own `GridView`, as a policy does.",
        "",
        "| driver | observation | driver path | driver path ms | env.step ms | ratio (medians) | ratio (means) |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Goal: env.step <= {GOAL}x the driver's own calls: {'met' if worst <= GOAL else 'missed'} "
        f"(worst {worst:.3f}x). The same cells on both paths: {'yes' if same else 'no'}.",
    ])
    write_section("Gymnasium environment step overhead", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
