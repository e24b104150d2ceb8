"""Why a difference metric picks another first move than the expert: the score taken apart.

    python bench/first_moves.py --models MODELS [--task movetopos] [--metric mse-minus-change]

``mse-minus-change`` scores action a by MSE(P, Q(a)) - MSE(Q(a), s), which is a constant minus
2/N <P - s, Q(a) - s>: it picks the action whose predicted change agrees most with the expert's
predicted change. That agreement has two parts: where the puck is now (every action's Q(a) takes
it away from there, so this part says nothing about the direction, only how firmly each action
predictor erases the puck) and everywhere else (where the puck goes). For every start of the
task, from the sim's image of the puck in its cell, this prints how often the metric's first
move differs from the expert's, how often the "everywhere else" part alone would have chosen the
expert's move, and each action predictor's mean agreement at the puck's own cell.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lfp_baxter.core.grid import ACTIONS, GRID  # noqa: E402
from lfp_baxter.lfp.policy.action_selection import METRICS, ActionPredictors, choose_action  # noqa: E402
from lfp_baxter.lfp.prednet import StatefulPredictor, load_checkpoint  # noqa: E402
from lfp_baxter.lfp.app.reproduce import cell_images  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import TASKS  # noqa: E402


def cell_mask(cell, height: int, width: int, margin: int = 1) -> torch.Tensor:
    """1 over ``cell`` in a view of ``height`` x ``width`` (row 0 at the bottom), grown by ``margin`` px."""
    ch, cw = height // GRID.rows, width // GRID.columns
    top, left = (GRID.rows - 1 - cell.y) * ch, cell.x * cw
    mask = torch.zeros(height, width)
    mask[max(0, top - margin): top + ch + margin, max(0, left - margin): left + cw + margin] = 1
    return mask


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, required=True, help="a folder with the six checkpoints")
    parser.add_argument("--task", choices=sorted(TASKS), default="movetopos")
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = TASKS[args.task]
    expert = StatefulPredictor(load_checkpoint(args.models / f"{task.name}.safetensors")[0])
    actions = ActionPredictors([load_checkpoint(args.models / f"{a.value}.safetensors")[0] for a in ACTIONS])
    height, width = expert.frame_shape[1:]
    images = cell_images("sim", height, width)
    wrong, explained, chosen, here_by_action = 0, 0, {a.value: 0 for a in ACTIONS}, np.zeros(len(ACTIONS))
    with torch.inference_mode():
        for start in task.starts:
            state = images[start]
            prediction, predictions = expert.predict_single(state), actions.predict(state)
            mask = cell_mask(start, height, width)
            change_p, change_q = prediction - state, predictions - state
            here = (change_p * change_q * mask).sum(dim=(1, 2, 3))
            elsewhere = (change_p * change_q * (1 - mask)).sum(dim=(1, 2, 3))
            here_by_action += here.numpy()
            score = METRICS["mse-minus-change"](prediction, predictions, state)
            pick = choose_action(score.tolist())
            chosen[pick.value] += 1
            if pick != task.expert_move(start):
                wrong += 1
                explained += choose_action((-elsewhere).tolist()) == task.expert_move(start)
    n = len(task.starts)
    print(json.dumps({
        "task": task.name, "models": str(args.models), "starts": n,
        "first_move_not_the_experts": wrong,
        "of_which_the_elsewhere_part_alone_picks_the_experts": explained,
        "first_moves": chosen,
        "mean_agreement_at_the_pucks_cell": {a.value: round(float(v / n), 5) for a, v in zip(ACTIONS, here_by_action)},
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
