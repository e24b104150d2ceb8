"""Validation of the four action networks against one action-conditional network, per action, on
the same validation windows with the same code (docs/results/action_conditional.md).

    python bench/compare_action_predictors.py --data DATA --four docs/results/models \\
        --conditional MODELS_A [MODELS_B ...] [--threads 1]

For each action: the validation MSE of the next frame from one frame (nt = 2 windows of the
action's validation runs, as the action predictors train) over the copy-last-frame MSE, for the
four networks (``up.safetensors`` ...) and for each folder's ``actions.safetensors``; and each
checkpoint's training time as its sidecar records it. Prints a markdown table.

``--time-iterations N``: also the cost of one training iteration (batch 4 of the nt = 2 windows,
forward, backward, Adam) of an action network and of the conditional network of the same stacks,
timed in turn in blocks of 10 so that a busy machine slows both alike (median over blocks).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lfp_baxter.lfp.experimental.action_conditional import CONDITIONAL, build_conditional_sequences, conditional_episode_names  # noqa: E402
from lfp_baxter.lfp.experimental.action_conditional import per_action_metrics  # noqa: E402
from lfp_baxter.lfp.datasets.episodes import EpisodeStore  # noqa: E402
from lfp_baxter.core.grid import ACTIONS  # noqa: E402
from lfp_baxter.lfp.prednet import PredNet, load_checkpoint  # noqa: E402
from lfp_baxter.lfp.training.sequences import load_views  # noqa: E402
from lfp_baxter.lfp.training.losses import prednet_loss  # noqa: E402
from lfp_baxter.lfp.training.predictor import copy_last_mse, validation_mse  # noqa: E402


def iteration_ms(models: dict[str, PredNet], windows: np.ndarray, conditions: np.ndarray, iterations: int) -> dict:
    """Median ms of one training iteration of each model (a conditional one under ``conditions``)."""
    rng = np.random.default_rng(0)
    optimisers = {name: torch.optim.Adam(m.parameters(), lr=3e-3) for name, m in models.items()}
    blocks = {name: [] for name in models}
    for _ in range(max(1, iterations // 10)):
        for name, model in models.items():
            started = time.perf_counter()
            for _ in range(10):
                picks = rng.integers(0, len(windows), 4)
                actions = torch.from_numpy(conditions[picks]) if model.config.action_channels else None
                _, errors = model(torch.from_numpy(windows[picks]), actions=actions)
                loss = prednet_loss(errors, model.config.layer_loss_weights)
                optimisers[name].zero_grad()
                loss.backward()
                optimisers[name].step()
            blocks[name].append((time.perf_counter() - started) * 100)  # ms per iteration
    return {name: float(np.median(b)) for name, b in blocks.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--four", type=Path, required=True, help="folder with up/down/left/right.safetensors")
    parser.add_argument("--conditional", type=Path, nargs="+", required=True, help="folders with actions.safetensors")
    parser.add_argument("--window", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--time-iterations", type=int, default=0, help="also time this many training iterations")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    four = {a.value: load_checkpoint(args.four / f"{a.value}.safetensors") for a in ACTIONS}
    height, width = four[ACTIONS[0].value][0].config.height, four[ACTIONS[0].value][0].config.width
    views = load_views(EpisodeStore(args.data), conditional_episode_names("val"), height, width)
    val = build_conditional_sequences(views, "val", args.window)
    columns = {"four networks": {}}
    seconds = {"four networks": sum(s["metadata"]["metrics"]["seconds"] for _, s in four.values())}
    for action, rows in val.by_action.items():
        model = four[action][0]
        columns["four networks"][action] = validation_mse(model, val.sequences[rows]) / copy_last_mse(val.sequences[rows])
    for folder in args.conditional:
        model, sidecar = load_checkpoint(folder / f"{CONDITIONAL}.safetensors")
        name = f"conditional ({folder.name})"
        columns[name] = {a: m["ratio"] for a, m in per_action_metrics(model, val).items()}
        seconds[name] = sidecar["metadata"]["metrics"]["seconds"]
    print("| validation MSE / copy-last | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for action in val.by_action:
        print(f"| {action} ({val.by_action[action].stop - val.by_action[action].start} windows) | "
              + " | ".join(f"{c[action]:.3f}" for c in columns.values()) + " |")
    print("| training time (s, sidecars) | " + " | ".join(f"{seconds[n]:.0f}" for n in columns) + " |")
    if args.time_iterations:
        from lfp_baxter.lfp.experimental.action_conditional import conditional_config

        base = four[ACTIONS[0].value][0].config
        models = {"action network": PredNet(base), "conditional network": PredNet(conditional_config(base))}
        ms = iteration_ms(models, val.sequences, val.conditions, args.time_iterations)
        print("one training iteration (ms): " + ", ".join(f"{n} {v:.1f}" for n, v in ms.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
