"""How fast an expert learns where the puck goes: its learning curve, measured on the robot's images.

    python bench/expert_curve.py --data DATA --task pushpull [--seed 0] [--every 10] [recipe options]

Trains one expert as ``lfp train`` would (``lfp_baxter.lfp.training.predictor.train_predictor``, the default recipe of
``lfp reproduce`` unless options change it) and, every ``--every`` epochs, reports the validation
ratio and the share of the task's starts whose single-image prediction P lies nearest the
expert's true outcome (the per-prediction check of ``lfp reproduce``, on the sim's images of the
puck in each cell, as the robot sees them), overall and by row. One JSON line per report.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lfp_baxter.lfp.datasets.episodes import EpisodeStore  # noqa: E402
from lfp_baxter.core.grid import ACTIONS, GRID  # noqa: E402
from lfp_baxter.lfp.prednet import StatefulPredictor  # noqa: E402
from lfp_baxter.lfp.app.reproduce import FULL, cell_images  # noqa: E402
from lfp_baxter.lfp.training.sequences import build_sequences, load_views, predictor_episodes  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import TASKS  # noqa: E402
from lfp_baxter.lfp.training.predictor import copy_last_mse, train_predictor, validation_mse  # noqa: E402


def expert_nearest(model, task, images) -> tuple[float, dict[int, float]]:
    """Share of ``task``'s starts whose single-image P is nearest the expert's true outcome; by row too."""
    expert, by_row = StatefulPredictor(model), {}
    with torch.no_grad():
        for start in task.starts:
            prediction = expert.predict_single(images[start])
            truths = torch.stack([images[GRID.step(start, a)[0]] for a in ACTIONS])
            nearest = ACTIONS[int(((truths - prediction) ** 2).mean(dim=(1, 2, 3)).argmin())]
            by_row.setdefault(start.y, []).append(nearest == task.expert_move(start))
    hits = [h for row in by_row.values() for h in row]
    return float(np.mean(hits)), {y: float(np.mean(h)) for y, h in sorted(by_row.items())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--task", choices=sorted(TASKS), default="pushpull")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=10)
    recipe = FULL.recipes["pushpull"]
    parser.add_argument("--epochs", type=int, default=recipe.schedule.max_epochs)
    parser.add_argument("--learning-rate", type=float, default=recipe.schedule.learning_rate)
    parser.add_argument("--first-step-weight", type=float, default=recipe.schedule.first_step_weight)
    parser.add_argument("--change-weight", type=float, default=recipe.schedule.change_weight)
    parser.add_argument("--human-arm", default=FULL.human_arm)
    parser.add_argument("--no-coordinates", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = replace(recipe.model, coordinate_channels=not args.no_coordinates)
    schedule = replace(recipe.schedule, max_epochs=args.epochs, patience_epochs=args.epochs, seed=args.seed,
                       learning_rate=args.learning_rate, learning_rate_after_drop=args.learning_rate / 10,
                       first_step_weight=args.first_step_weight, change_weight=args.change_weight)
    names = [s.name for split in ("train", "val") for s in predictor_episodes(args.task, split)]
    views = load_views(EpisodeStore(args.data), names, model.height, model.width)
    train = build_sequences(views, args.task, "train", recipe.window, args.human_arm).sequences
    val = build_sequences(views, args.task, "val", recipe.window, "keep" if args.human_arm == "keep" else "remove")
    images = cell_images("sim", model.height, model.width)
    task, started = TASKS[args.task], time.perf_counter()

    def report(epoch, network):
        if (epoch + 1) % args.every:
            return
        share, by_row = expert_nearest(network, task, images)
        ratio = validation_mse(network, val.sequences) / copy_last_mse(val.sequences)
        network.train()
        print(json.dumps({"epoch": epoch + 1, "seconds": round(time.perf_counter() - started), "ratio": round(ratio, 3),
                          "expert_nearest": round(share, 3), "by_row": {y: round(v, 2) for y, v in by_row.items()}}),
              flush=True)

    print(json.dumps({"task": args.task, "seed": args.seed, "human_arm": args.human_arm, "model": model.to_dict(),
                      "schedule": {k: v for k, v in vars(schedule).items()}}), flush=True)
    train_predictor(args.task, train, val.sequences, model, schedule, progress=False, human_arm=args.human_arm,
                    after_epoch=report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
