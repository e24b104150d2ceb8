"""Cost of one policy step (Algorithm 1: grid view + expert prediction + four action predictions
+ argmin) on the CPU, at step 1 and step 40 of a trajectory, in both modes.

    python bench/bench_policy_step.py [--threads 2]

The networks are built as ``lfp reproduce``'s default recipes build them (``lfp.reproduce.FULL``:
the expert and the action predictors may differ). Writes the "Policy step" section of
docs/benchmarks.md. The networks are untrained: the cost does not depend on the weights.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.report import machine, time_call, write_section  # noqa: E402
from lfp.policy import ActionPredictors, LfPPolicy  # noqa: E402
from lfp.prednet import PredNet  # noqa: E402
from lfp.reproduce import FULL  # noqa: E402
from lfp.view import GridView  # noqa: E402

GOAL_MS = 10.0


def time_steps(policy: LfPPolicy, images: list[np.ndarray], repeats: int) -> dict[int, float]:
    """Median wall time (ms) of decide() at each step index, over ``repeats`` trajectories."""
    times = np.zeros((repeats, len(images)))
    for r in range(repeats):
        policy.reset()
        for t, image in enumerate(images):
            t0 = time.perf_counter()
            policy.decide(image)
            times[r, t] = (time.perf_counter() - t0) * 1000
    return {t: float(np.median(times[:, t])) for t in range(len(images))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    expert_config, action_config = FULL.recipes["pushpull"].model, FULL.recipes["up"].model
    actions = ActionPredictors([PredNet(action_config).eval() for _ in range(4)])
    height, width = FULL.view_size
    view = GridView(((96.7, 373.2), (542.3, 373.2), (542.3, 105.8), (96.7, 105.8)), height, width)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(40)]
    rows, policies = {}, {}
    for mode in ("sequence", "single"):
        policy = policies[mode] = LfPPolicy(PredNet(expert_config).eval(), actions, view, mode=mode)
        time_steps(policy, images[:3], 1)  # warm-up
        per_step = time_steps(policy, images, args.repeats)
        rows[mode] = (per_step[0], per_step[39])
    view_ms = time_call(lambda: view(images[0]))
    with torch.inference_mode():
        state = torch.from_numpy(view(images[0]))
        policies["sequence"].reset()
        expert_ms = time_call(lambda: policies["sequence"].expert.observe(state))
        actions_ms = time_call(lambda: actions.predict(state))
        single_ms = time_call(lambda: policies["single"].predict(state))

    worst = max(max(v) for v in rows.values())
    body = f"""
Command: `python bench/bench_policy_step.py --threads {args.threads}`
({machine()}, CPU, {args.threads} torch threads). The default networks: the expert
{expert_config.stack_sizes} with coordinate channels, the action predictors {action_config.stack_sizes}, at
{height} x {width}. One `LfPPolicy.decide` on a 480 x 640 image: the grid view, the expert's prediction,
the four action predictions (one grouped-convolution pass; in single mode one pass of all five
networks), both metrics and the argmin. Median of {args.repeats} trajectories of 40 steps.

| mode | step 1 (ms) | step 40 (ms) | goal |
|---|---|---|---|
| sequence | {rows['sequence'][0]:.1f} | {rows['sequence'][1]:.1f} | <= {GOAL_MS:.0f} ms, flat |
| single | {rows['single'][0]:.1f} | {rows['single'][1]:.1f} | <= {GOAL_MS:.0f} ms, flat |

Of which: grid view {view_ms:.1f} ms; sequence mode: expert step {expert_ms:.1f} ms, four action predictions
{actions_ms:.1f} ms; single mode: the five networks' single-image predictions {single_ms:.1f} ms.
Goal {'met' if worst <= GOAL_MS else f'MISSED by {worst - GOAL_MS:.1f} ms (worst {worst:.1f} ms)'}; the step does not grow with
the trajectory's length (sequence mode keeps the expert's recurrent state: one PredNet step per frame).
"""
    print(body)
    if not args.no_write:
        write_section("Policy step", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
