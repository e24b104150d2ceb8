"""The prediction strips of a reproduction: a few sequence-mode trajectories per task rerun,
each step drawn as what the policy saw, what the expert and the chosen action predicted, and
what came (:func:`lfp_baxter.lfp.evaluation.report.prediction_strip`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lfp_baxter.core.grid import ACTIONS, Action
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, Decision, LfPPolicy
from lfp_baxter.lfp.prednet import load_checkpoint
from lfp_baxter.lfp.evaluation.report import StripStep, prediction_strip, write_png
from lfp_baxter.lfp.app.reproduce.config import ReproduceConfig
from lfp_baxter.lfp.evaluation.trajectory import run_trajectory
from lfp_baxter.lfp.observation.grid_view import GridView

__all__ = ["strips_stage"]


class _RecordingPolicy:
    """Passes decisions through from an :class:`LfPPolicy` and keeps them, for the strips."""

    def __init__(self, policy: LfPPolicy):
        self.policy, self.mode, self.metric = policy, policy.mode, policy.metric
        self.decisions: list[Decision] = []

    def reset(self) -> None:
        self.decisions.clear()
        self.policy.reset()

    def decide(self, image: np.ndarray, puck_cell=None) -> Decision:
        decision = self.policy.decide(image, puck_cell)
        self.decisions.append(decision)
        return decision


def strips_stage(models: Path, out: Path, config: ReproduceConfig) -> tuple[list[str], dict]:
    """Rerun a few sequence-mode trajectories per task, recording what the policy saw and predicted.
    Returns the strips written and the driver's ``describe()``."""
    from lfp_baxter.lfp.app.backends import open_driver
    from lfp_baxter.lfp.policy.checkpoint_policy import room_normaliser

    torch.set_num_threads(config.threads_per_job)
    actions = ActionPredictors([_load(models, a.value, config) for a in ACTIONS])
    written = []
    with open_driver(config.driver) as driver:
        description = driver.describe()
        view = GridView.from_camera(description["camera"], *config.view_size)
        for task in config.task_list:
            name = task.name
            expert = _load(models, name, config)
            policy = _RecordingPolicy(LfPPolicy(expert, actions, view, mode="sequence", metric=config.metric,
                                                room=room_normaliser(models, driver, view)))
            count = max(1, config.strip_starts)
            for start in task.starts[len(task.starts) // (2 * count)::max(1, len(task.starts) // count)][:count]:
                result = run_trajectory(driver, policy, task, start, max_steps=config.max_steps)
                states = [d.state_view for d in policy.decisions] + [view(driver.observe().image)]
                steps = [StripStep(d.state_view, d.expert_prediction,
                                   d.action_predictions[ACTIONS.index(Action.parse(d.action))], states[k + 1],
                                   Action.parse(d.action)) for k, d in enumerate(policy.decisions)]
                if not steps:
                    continue
                title = (f"{name} from {start}, sequence mode: {'success' if result.success else 'failure'} "
                         f"in {result.steps} steps (ground truth {result.ground_truth_length})")
                path = f"strip-{name}-x{start.x}y{start.y}.png"
                write_png(out / path, prediction_strip(title, steps))
                written.append(path)
    return written, description


def _load(models: Path, name: str, config: ReproduceConfig):
    return load_checkpoint(models / f"{name}.safetensors", expect=config.recipes[name].model)[0]


