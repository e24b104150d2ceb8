"""Cost of one policy step (Algorithm 1: grid view + expert prediction + four action predictions
+ argmin) on the CPU, at step 1 and step 40 of a trajectory, in both modes.

    python bench/bench_policy_step.py [--threads 2]
    python bench/bench_policy_step.py --conditional [--threads 1]

The networks are built as ``lfp reproduce``'s default recipes build them (``lfp_baxter.lfp.app.reproduce.FULL``:
the expert and the action predictors may differ). Writes the "Policy step" section of
docs/benchmarks.md: the step's time, its parts, and its multiply-accumulates (the convolutions
as the inference passes run them, counted call by call, and as ``PredNet.forward`` would compute
the same predictions). The networks are untrained: the cost does not depend on the weights.
``--conditional``: the step with the four action networks against the step with one
action-conditional network of the same recipe (lfp/experimental/action_conditional.py), measured in turn in
one run; writes the "Policy step: four action networks vs one action-conditional" section.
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
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, LfPPolicy  # noqa: E402
from lfp_baxter.lfp.prednet import PredNet  # noqa: E402
from lfp_baxter.lfp.app.reproduce import FULL  # noqa: E402
from lfp_baxter.lfp.observation.grid_view import GridView  # noqa: E402

GOAL_MS = 6.0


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


def bench_inputs() -> tuple[GridView, list[np.ndarray]]:
    """The default view of a 480 x 640 frame and 40 random frames (the cost does not depend on them)."""
    height, width = FULL.view_size
    view = GridView(((96.7, 373.2), (542.3, 373.2), (542.3, 105.8), (96.7, 105.8)), height, width)
    rng = np.random.default_rng(0)
    return view, [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(40)]


def time_in_turn(make_policies, images: list[np.ndarray], repeats: int) -> dict[tuple[str, object], tuple[float, float]]:
    """(mode, name) -> median ms at step 1 and step 40 of each policy ``make_policies(mode)``
    gives (name -> policy), timed in turn trajectory by trajectory so that a busy machine slows
    them alike."""
    rows = {}
    for mode in ("sequence", "single"):
        policies = make_policies(mode)
        for policy in policies.values():
            time_steps(policy, images[:3], 1)  # warm-up
        runs = {name: [] for name in policies}
        for _ in range(repeats):
            for name, policy in policies.items():
                runs[name].append(time_steps(policy, images, 1))
        for name in policies:
            rows[mode, name] = tuple(float(np.median([r[t] for r in runs[name]])) for t in (0, len(images) - 1))
    return rows


CONDITIONAL_SECTION = "Policy step: four action networks vs one action-conditional"


def compare_conditional(args: argparse.Namespace) -> str:
    """The step and the action predictions with the four networks and with the conditional one,
    taken in turn (trajectory by trajectory) so that a busy machine slows both alike."""
    from lfp_baxter.lfp.experimental.action_conditional import ConditionalActionPredictor, conditional_config

    expert_config, action_config = FULL.recipes["pushpull"].model, FULL.recipes["up"].model
    predictors = {"four": ActionPredictors([PredNet(action_config).eval() for _ in range(4)]),
                  "conditional": ConditionalActionPredictor(PredNet(conditional_config(action_config)).eval())}
    view, images = bench_inputs()
    expert = PredNet(expert_config).eval()
    rows = time_in_turn(lambda mode: {name: LfPPolicy(expert, actions, view, mode=mode)
                                      for name, actions in predictors.items()}, images, args.repeats)
    with torch.inference_mode():
        state = torch.from_numpy(view(images[0]))
        predict_ms = {name: [] for name in predictors}
        for _ in range(5):
            for name, actions in predictors.items():
                predict_ms[name].append(time_call(lambda: actions.predict(state)))
        predict_ms = {name: float(np.median(v)) for name, v in predict_ms.items()}
    networks = {"four": predictors["four"].models, "conditional": [predictors["conditional"].model]}
    parameters = {name: sum(p.numel() for m in models for p in m.parameters()) for name, models in networks.items()}
    table = "\n".join(f"| {mode} | {rows[mode, 'four'][0]:.1f} / {rows[mode, 'four'][1]:.1f} | "
                      f"{rows[mode, 'conditional'][0]:.1f} / {rows[mode, 'conditional'][1]:.1f} |"
                      for mode in ("sequence", "single"))
    return f"""
Command: `python bench/bench_policy_step.py --conditional --threads {args.threads}`
({machine()}, CPU, {args.threads} torch threads). One `LfPPolicy.decide` on a 480 x 640 image as in
"Policy step" (the default expert {expert_config.stack_sizes} with coordinate channels), once with the four
action networks {action_config.stack_sizes} (`ActionPredictors`: one grouped pass) and once with one
action-conditional network of the same stacks (`ConditionalActionPredictor`: the network under each
action's one-hot planes as four groups of one read-out pass). The two are timed in turn, trajectory by
trajectory; median of {args.repeats} trajectories of 40 steps each.

| mode | four networks: step 1 / step 40 (ms) | one conditional network: step 1 / step 40 (ms) |
|---|---|---|
{table}

The four action predictions alone: {predict_ms['four']:.2f} ms with the four networks,
{predict_ms['conditional']:.2f} ms with the conditional one. Parameters: {parameters['four']} (four networks),
{parameters['conditional']} (the conditional one; its gates take 4 more input channels). In single mode
the four networks' policy does not fuse the expert into their pass here either: the default expert's
stacks differ from theirs.
"""


HORIZON_SECTION = "Policy step: Algorithm 1 vs the two-action look-ahead"


def compare_horizons(args: argparse.Namespace) -> str:
    """The step with horizon 1 (Algorithm 1) and horizon 2 (every pair of actions predicted from
    the four Q(a), 20 plans scored), taken in turn so that a busy machine slows both alike."""
    expert_config, action_config = FULL.recipes["pushpull"].model, FULL.recipes["up"].model
    actions = ActionPredictors([PredNet(action_config).eval() for _ in range(4)])
    view, images = bench_inputs()
    expert = PredNet(expert_config).eval()
    rows = time_in_turn(lambda mode: {h: LfPPolicy(expert, actions, view, mode=mode, horizon=h) for h in (1, 2)},
                        images, args.repeats)
    table = "\n".join(f"| {mode} | {rows[mode, 1][0]:.1f} / {rows[mode, 1][1]:.1f} | "
                      f"{rows[mode, 2][0]:.1f} / {rows[mode, 2][1]:.1f} |" for mode in ("sequence", "single"))
    return f"""
Command: `python bench/bench_policy_step.py --horizon --threads {args.threads}`
({machine()}, CPU, {args.threads} torch threads). One `LfPPolicy.decide` as in "Policy step", with
`horizon=1` (Algorithm 1: P and the four Q(a)) and `horizon=2` (also the sixteen Q(a, b), the
action predictors run again on the four Q(a) in one grouped pass, and 20 plans scored), timed in
turn, trajectory by trajectory; median of {args.repeats} trajectories of 40 steps each.

| mode | horizon 1: step 1 / step 40 (ms) | horizon 2: step 1 / step 40 (ms) |
|---|---|---|
{table}
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-write", action="store_true")
    parser.add_argument("--conditional", action="store_true",
                        help="compare the four action networks with one action-conditional network")
    parser.add_argument("--horizon", action="store_true",
                        help="compare Algorithm 1 with the two-action look-ahead (LfPPolicy horizon=2)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.horizon:
        body = compare_horizons(args)
        print(body)
        if not args.no_write:
            write_section(HORIZON_SECTION, body)
        return 0
    if args.conditional:
        body = compare_conditional(args)
        print(body)
        if not args.no_write:
            write_section(CONDITIONAL_SECTION, body)
        return 0
    body = policy_step(args)
    print(body)
    if not args.no_write:
        write_section("Policy step", body)
    return 0


def on_threads(threads: int, fn):
    """``fn`` with ``threads`` intra-op threads, then the caller's again."""
    def run():
        before = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            return fn()
        finally:
            torch.set_num_threads(before)
    return run


def conv_macs(policy: LfPPolicy, image: np.ndarray) -> int:
    """Multiply-accumulates of the convolutions one ``decide`` runs, counted call by call from
    their output sizes (on one thread, so that the count is not shared between two)."""
    from lfp_baxter.lfp.prednet import kernels

    counted, plain_call = [0], kernels._FixedConv.__call__

    def counting(conv, x):
        y = plain_call(conv, x)
        counted[0] += y.numel() * conv.macs_per_output
        return y

    kernels._FixedConv.__call__ = counting
    try:
        on_threads(1, lambda: policy.decide(image))()
    finally:
        kernels._FixedConv.__call__ = plain_call
    return counted[0]


def reference_macs(expert: PredNet, actions: list[PredNet], mode: str) -> int:
    """Multiply-accumulates of what ``PredNet.forward`` computes for the same predictions: one
    expert step (sequence mode) or two (single mode), two steps of each action network."""
    from torch.utils.flop_counter import FlopCounterMode

    config = expert.config
    frames = lambda steps: torch.rand(1, steps, config.channels, config.height, config.width)  # noqa: E731
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        expert(frames(1 if mode == "sequence" else 2))
        for model in actions:
            model(frames(2))
    return counter.get_total_flops() // 2  # a multiply-accumulate is two FLOPs


def policy_step(args: argparse.Namespace) -> str:
    """The "Policy step" section: the step's time in both modes, its parts and its arithmetic."""
    expert_config, action_config = FULL.recipes["pushpull"].model, FULL.recipes["up"].model
    models = [PredNet(action_config).eval() for _ in range(4)]
    actions = ActionPredictors(models)
    height, width = FULL.view_size
    view, images = bench_inputs()
    rows, policies, macs = {}, {}, {}
    for mode in ("sequence", "single"):
        policy = policies[mode] = LfPPolicy(PredNet(expert_config).eval(), actions, view, mode=mode)
        time_steps(policy, images[:3], 1)  # warm-up
        per_step = time_steps(policy, images, args.repeats)
        rows[mode] = (per_step[0], per_step[39])
        policy.reset()
        macs[mode] = (conv_macs(policy, images[0]), reference_macs(policy.expert.model, models, mode))
    view_ms = time_call(lambda: view(images[0]))
    # Each part as the step runs it: on its share of the threads (lfp_baxter.lfp.prednet.run_concurrently).
    part = max(1, args.threads // 2)
    with torch.inference_mode():
        state = torch.from_numpy(view(images[0]))
        policies["sequence"].reset()
        expert_ms = time_call(on_threads(args.threads - part, lambda: policies["sequence"].expert.observe(state)))
        actions_ms = time_call(on_threads(part, lambda: actions.predict(state)))
        single_ms = time_call(on_threads(args.threads - part, lambda: policies["single"].expert.predict_single(state)))
        predict_ms = {mode: time_call(lambda: policies[mode].predict(state)) for mode in ("sequence", "single")}

    worst = max(max(v) for v in rows.values())
    side = "side by side on one thread each" if args.threads >= 2 else "one after the other on one thread"
    mmac = lambda n: f"{n / 1e6:.1f}"  # noqa: E731
    return f"""
Command: `python bench/bench_policy_step.py --threads {args.threads}`
({machine()}, CPU, {args.threads} torch threads). The default networks: the expert
{expert_config.stack_sizes} with coordinate channels, the action predictors {action_config.stack_sizes}, at
{height} x {width}. One `LfPPolicy.decide` on a 480 x 640 image: the grid view, the expert's prediction
and the four action predictions ({side}: `lfp_baxter.lfp.prednet.run_concurrently`; the four in one
grouped-convolution pass), every metric and the argmin. Median of {args.repeats} trajectories of 40 steps.

| mode | step 1 (ms) | step 40 (ms) | goal | convolutions as run (M multiply-accumulates) | the plain networks' (M MAC) |
|---|---|---|---|---|---|
| sequence | {rows['sequence'][0]:.1f} | {rows['sequence'][1]:.1f} | <= {GOAL_MS:.0f} ms, flat | {mmac(macs['sequence'][0])} | {mmac(macs['sequence'][1])} |
| single | {rows['single'][0]:.1f} | {rows['single'][1]:.1f} | <= {GOAL_MS:.0f} ms, flat | {mmac(macs['single'][0])} | {mmac(macs['single'][1])} |

Of which: grid view {view_ms:.1f} ms; the predictions {predict_ms['sequence']:.1f} ms (sequence mode) and
{predict_ms['single']:.1f} ms (single mode), of which each part alone on its threads: the expert's step
{expert_ms:.1f} ms, its single-image prediction {single_ms:.1f} ms, the four action predictions {actions_ms:.1f} ms.
The multiply-accumulates are the step's convolutions (the rest is elementwise): as the inference passes
run them (`lfp_baxter.lfp.prednet.kernels`: constant inputs' shares folded, upsampled inputs convolved in sub-pixel
form), and as `PredNet.forward` would for the same predictions (one expert step, or two, and two steps of
each action network; `torch.utils.flop_counter`).
Goal {'met' if worst <= GOAL_MS else f'MISSED by {worst - GOAL_MS:.1f} ms (worst {worst:.1f} ms)'}; the step does not grow with
the trajectory's length (sequence mode keeps the expert's recurrent state: one PredNet step per frame).
"""


if __name__ == "__main__":
    sys.exit(main())
