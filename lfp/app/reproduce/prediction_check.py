"""How good each prediction is on its own: every start of a task against the simulator's true
image of the puck in every cell, telling a failure of the expert, of the action predictors and of
their comparison apart."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import torch

from lfp_baxter.core.grid import ACTIONS, GRID
from lfp_baxter.lfp.policy.action_selection import METRICS, ActionPredictors, choose_action
from lfp_baxter.lfp.prednet import StatefulPredictor, load_checkpoint
from lfp_baxter.lfp.app.reproduce.config import ReproduceConfig
from lfp_baxter.lfp.tasks.catalogue import PAPER_TASKS, Task, get_task
from lfp_baxter.lfp.observation.grid_view import GridView

__all__ = ["cell_images", "prediction_check", "prediction_check_stage"]


def _nearest(truths: torch.Tensor, prediction: torch.Tensor) -> int:
    return int(((truths - prediction) ** 2).mean(dim=(1, 2, 3)).argmin())


def cell_images(driver_name: str, height: int, width: int) -> dict:
    """The robot's view (as the networks see it) of the puck in every cell: the simulator's true images."""
    from lfp_baxter.lfp.app.backends import open_driver

    with open_driver(driver_name) as driver:
        view = GridView.from_camera(driver.describe()["camera"], height, width)
        images = {}
        for cell in GRID.cells():
            driver.reset_puck(cell)
            images[cell] = torch.from_numpy(view(driver.observe().image))
    return images


def prediction_check(checkpoints: Mapping[str, Path], images: Mapping, tasks: Sequence[str | Task] = PAPER_TASKS) -> dict:
    """How good each prediction is on its own, from every start, against the simulator's true images.

    ``checkpoints``: predictor name -> checkpoint; ``images``: :func:`cell_images`. Per task: the
    share of starts whose single-image expert prediction P lies nearest (MSE) the true image after
    the expert's action, among the four actions' true outcomes (overall and by row); the share of
    action predictions Q(a) nearest their own action's true outcome; and, per metric, the share
    of starts where comparing P with the Q(a) picks the expert's action. It tells a failure of
    the expert, of the action predictors and of the comparison apart.
    """
    actions = ActionPredictors([load_checkpoint(checkpoints[a.value])[0] for a in ACTIONS])
    check = {}
    for task in map(get_task, tasks):
        name = task.name
        expert = StatefulPredictor(load_checkpoint(checkpoints[name])[0])
        expert_hits, action_hits, by_row = 0, 0, {}
        chosen_right = dict.fromkeys(METRICS, 0)
        with torch.inference_mode():
            for start in task.starts:
                state = images[start]
                expert_prediction, action_predictions = expert.predict_single(state), actions.predict(state)
                # The four actions' outcomes, and the expert's where its move is none of them
                # (a diagonal step, two cells): P must lie nearest the expert's.
                expert_move = task.expert_move(start)
                moves = [*ACTIONS, *([] if expert_move in ACTIONS else [expert_move])]
                truths = torch.stack([images[GRID.step(start, m)[0]] for m in moves])
                hit = moves[_nearest(truths, expert_prediction)] == expert_move
                expert_hits += hit
                by_row.setdefault(start.y, []).append(hit)
                action_hits += sum(_nearest(truths[:len(ACTIONS)], action_predictions[k]) == k for k in range(len(ACTIONS)))
                for metric, score in METRICS.items():
                    chosen = choose_action(score(expert_prediction, action_predictions, state).tolist())
                    chosen_right[metric] += chosen in task.expert_first_actions(start)
        n = len(task.starts)
        check[name] = {"expert_nearest_true_outcome": expert_hits / n,
                       "expert_nearest_true_outcome_by_row": {str(y): sum(h) / len(h) for y, h in sorted(by_row.items())},
                       "actions_nearest_own_outcome": action_hits / (len(ACTIONS) * n),
                       "first_action_correct": {m: hits / n for m, hits in chosen_right.items()}}
    return check


def prediction_check_stage(models: Path, config: ReproduceConfig) -> dict:
    """:func:`prediction_check` of this run's six predictors."""
    torch.set_num_threads(config.threads_per_job)
    images = cell_images(config.driver, *config.view_size)
    return prediction_check({name: models / f"{name}.safetensors" for name in config.predictors}, images, config.tasks)

