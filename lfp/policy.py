"""Algorithm 1 of Tow et al. (2017): act by comparing predictions, hardware-independent.

At each step the policy views the (arm-removed) overhead image, predicts the expert's next state
P (from the trajectory so far, or from the current image alone), predicts each action's next
state Q(a) from the current image alone, and performs the action whose prediction scores lowest
against P (see ``shared/notes/protocol.md``).

Pieces:

* :class:`ActionPredictors` - the four action PredNets fused into one grouped network, so all
  four single-image predictions come from one forward pass.
* :data:`METRICS` - how Q(a) is compared with P: the paper's ``"mse"``, and
  ``"mse-minus-change"``, which subtracts how little Q(a) changes the current state (plain MSE
  between two imperfect predictions favours the most copy-like one; ``shared/notes/prednet.md``).
* :class:`LfPPolicy` - the policy; :func:`run_trajectory` - one scored trajectory on a driver.

The policy never sees the goal; only :func:`run_trajectory`'s scoring does. This module imports
no simulator or transport: a driver is anything with ``reset_puck``, ``observe`` and ``perform``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lfp.grid import ACTIONS, Action, Cell
from lfp.prednet import GATES, PredNet, StatefulPredictor, hard_sigmoid
from lfp.tasks import Task
from lfp.view import GridView

if TYPE_CHECKING:  # only for type hints: the policy needs no particular backend
    from drivers.base import RobotDriver

Mode = Literal["sequence", "single"]
MODES: tuple[str, ...] = ("sequence", "single")

# --------------------------------------------------------------------------------------------
# The four action predictors as one grouped network


class _FusedState(NamedTuple):
    """Recurrent state of the fused networks, per layer, each ``[B, n_nets, channels, h, w]``."""

    r: list[Tensor]
    c: list[Tensor]
    e: list[Tensor]


class FusedPredNets(nn.Module):
    """``n`` PredNets of one architecture run as one network with ``groups=n`` convolutions.

    Every tensor is kept as ``[B, n, C, h, w]``; flattening ``(n, C)`` gives the channel layout
    of the grouped convolutions, in which network k's channels form group k and meet only its own
    weights. The arithmetic is PredNet's (``lfp.prednet``), step for step.
    """

    def __init__(self, models: Sequence[PredNet]):
        super().__init__()
        if not models:
            raise ValueError("need at least one PredNet to fuse")
        config = models[0].config
        for model in models[1:]:
            if model.config != config:
                raise ValueError(f"fused PredNets must share one architecture: {model.config} != {config}")
        self.config = config
        self.n = len(models)
        layers = config.num_layers
        # Buffers, not parameters: the fused copy is for inference only.
        for l in range(layers):
            # Per network the four gates stacked (i, f, o, c), as PredNet._top_down does; then networks.
            self.register_buffer(f"gate_w{l}", torch.cat(
                [torch.cat([m.gates[g][l].weight for g in GATES]) for m in models]).detach().clone())
            self.register_buffer(f"gate_b{l}", torch.cat(
                [torch.cat([m.gates[g][l].bias for g in GATES]) for m in models]).detach().clone())
            self.register_buffer(f"ahat_w{l}", torch.cat([m.ahat[l].weight for m in models]).detach().clone())
            self.register_buffer(f"ahat_b{l}", torch.cat([m.ahat[l].bias for m in models]).detach().clone())
            if l < layers - 1:
                self.register_buffer(f"a_w{l}", torch.cat([m.a[l].weight for m in models]).detach().clone())
                self.register_buffer(f"a_b{l}", torch.cat([m.a[l].bias for m in models]).detach().clone())

    def _grouped_conv(self, x: Tensor, name: str, l: int) -> Tensor:
        """Grouped 'same' convolution of ``x [B, n, C, h, w]`` with the stacked weights ``name``."""
        weight, bias = getattr(self, f"{name}_w{l}"), getattr(self, f"{name}_b{l}")
        y = F.conv2d(x.flatten(1, 2), weight, bias, padding=weight.shape[-1] // 2, groups=self.n)
        return y.unflatten(1, (self.n, -1))

    def initial_state(self, batch: int) -> _FusedState:
        cfg, weight = self.config, self.ahat_w0
        r, c, e = [], [], []
        for l in range(cfg.num_layers):
            h, w = cfg.height // 2**l, cfg.width // 2**l
            zeros = {"device": weight.device, "dtype": weight.dtype}
            r.append(torch.zeros(batch, self.n, cfg.r_stack_sizes[l], h, w, **zeros))
            c.append(torch.zeros(batch, self.n, cfg.r_stack_sizes[l], h, w, **zeros))
            e.append(torch.zeros(batch, self.n, 2 * cfg.stack_sizes[l], h, w, **zeros))
        return _FusedState(r, c, e)

    def top_down(self, state: _FusedState) -> tuple[list[Tensor], list[Tensor], Tensor]:
        """New R and C of every layer and the frame predictions ``[B, n, C, H, W]``."""
        layers = self.config.num_layers
        r_new: list[Tensor] = [None] * layers  # type: ignore[list-item]
        c_new: list[Tensor] = [None] * layers  # type: ignore[list-item]
        for l in reversed(range(layers)):
            parts = [state.r[l], state.e[l]]
            if l < layers - 1:
                upsampled = F.interpolate(r_new[l + 1].flatten(1, 2), scale_factor=2, mode="nearest")
                parts.append(upsampled.unflatten(1, (self.n, -1)))
            pre_i, pre_f, pre_o, pre_c = self._grouped_conv(torch.cat(parts, dim=2), "gate", l).chunk(4, dim=2)
            i, f, o = hard_sigmoid(pre_i), hard_sigmoid(pre_f), hard_sigmoid(pre_o)
            c_new[l] = f * state.c[l] + i * torch.tanh(pre_c)
            r_new[l] = o * torch.tanh(c_new[l])
        prediction = torch.clamp(F.relu(self._grouped_conv(r_new[0], "ahat", 0)), max=self.config.pixel_max)
        return r_new, c_new, prediction

    def bottom_up(self, frames: Tensor, r: list[Tensor], prediction: Tensor) -> list[Tensor]:
        """Error units of every layer from ``frames [B, n, C, H, W]`` (A_0) and the new R units."""
        layers = self.config.num_layers
        errors, target = [], frames
        for l in range(layers):
            ahat = prediction if l == 0 else F.relu(self._grouped_conv(r[l], "ahat", l))
            errors.append(torch.cat([F.relu(ahat - target), F.relu(target - ahat)], dim=2))
            if l < layers - 1:
                pooled = F.max_pool2d(F.relu(self._grouped_conv(errors[l], "a", l)).flatten(1, 2), 2)
                target = pooled.unflatten(1, (self.n, -1))
        return errors

    def predict_single(self, frames: Tensor) -> Tensor:
        """Each network's two-step single-image prediction: ``[B, n, C, H, W] -> [B, n, C, H, W]``.

        Step 0 is fed the image; the prediction made at step 1 is the next-frame prediction.
        """
        r, c, prediction = self.top_down(self.initial_state(frames.shape[0]))
        errors = self.bottom_up(frames, r, prediction)
        return self.top_down(_FusedState(r, c, errors))[2]


class ActionPredictors:
    """The four action PredNets (in ``ACTIONS`` order) evaluated as ONE batched, grouped pass.

    ``models``: a mapping action -> PredNet, or a sequence of four in ``ACTIONS`` order, all of
    one architecture. The weights are copied into a :class:`FusedPredNets`; the current image is
    replicated four ways along the channels and one forward gives all four predictions.
    """

    def __init__(self, models: Mapping[Action | str, PredNet] | Sequence[PredNet]):
        if isinstance(models, Mapping):
            by_action = {Action.parse(a): m for a, m in models.items()}
            missing = [a.value for a in ACTIONS if a not in by_action]
            if missing or len(by_action) != len(ACTIONS):
                raise ValueError(f"need one PredNet per action {[a.value for a in ACTIONS]}; missing {missing}")
            ordered = [by_action[a] for a in ACTIONS]
        else:
            ordered = list(models)
            if len(ordered) != len(ACTIONS):
                raise ValueError(f"need {len(ACTIONS)} PredNets in ACTIONS order, got {len(ordered)}")
        self.models: tuple[PredNet, ...] = tuple(ordered)
        self.fused = FusedPredNets(ordered).eval()

    @property
    def config(self):
        return self.fused.config

    def predict(self, view: Tensor) -> Tensor:
        """Single-image prediction of every action: ``[3, H, W] -> [4, 3, H, W]`` (``[N, ...]`` -> ``[N, 4, ...]``)."""
        frames = torch.as_tensor(view)
        self.models[0].check_frames(frames)
        single = frames.ndim == 3
        if single:
            frames = frames.unsqueeze(0)
        weight = self.fused.ahat_w0
        frames = frames.to(weight.device, weight.dtype)
        with torch.inference_mode():
            replicated = frames.unsqueeze(1).expand(-1, self.fused.n, -1, -1, -1)
            predictions = self.fused.predict_single(replicated)
        return predictions[0] if single else predictions


# --------------------------------------------------------------------------------------------
# Difference metrics: score(a) from P [C, H, W], Q [4, C, H, W] and s_t [C, H, W]; lower wins

Metric = Callable[[Tensor, Tensor, Tensor], Tensor]


def _mse_to(reference: Tensor, predictions: Tensor) -> Tensor:
    return ((predictions - reference.unsqueeze(0)) ** 2).mean(dim=(1, 2, 3))


def mse_score(expert: Tensor, actions: Tensor, state: Tensor) -> Tensor:
    """The paper: MSE(P, Q(a))."""
    return _mse_to(expert, actions)


def mse_minus_change_score(expert: Tensor, actions: Tensor, state: Tensor) -> Tensor:
    """MSE(P, Q(a)) - MSE(Q(a), s_t): a prediction that barely changes the state gains nothing."""
    return _mse_to(expert, actions) - _mse_to(state, actions)


METRICS: dict[str, Metric] = {"mse": mse_score, "mse-minus-change": mse_minus_change_score}


def choose_action(scores: Sequence[float]) -> Action:
    """The action with the lowest score; ties go to the earlier action in ``ACTIONS``."""
    if len(scores) != len(ACTIONS):
        raise ValueError(f"need {len(ACTIONS)} scores, got {len(scores)}")
    best = min(range(len(ACTIONS)), key=lambda k: (float(scores[k]), k))
    return ACTIONS[best]


# --------------------------------------------------------------------------------------------
# The policy


@dataclass(frozen=True)
class Decision:
    """One step of Algorithm 1: the chosen action and what it was chosen from."""

    action: Action
    scores_by_metric: dict[str, dict[str, float]]  # metric -> action value -> score
    metric: str
    expert_prediction: np.ndarray  # P, 3 x H x W
    action_predictions: np.ndarray  # Q(a), 4 x 3 x H x W in ACTIONS order
    state_view: np.ndarray  # s_t, 3 x H x W

    @property
    def scores(self) -> dict[str, float]:
        """The scores under the metric that chose the action."""
        return self.scores_by_metric[self.metric]


class Policy(Protocol):
    """What :func:`run_trajectory` needs of a policy (test doubles implement this too)."""

    mode: str
    metric: str

    def reset(self) -> None: ...

    def decide(self, image: np.ndarray) -> Decision: ...


class LfPPolicy:
    """Algorithm 1 with a trained expert PredNet and the four action predictors.

    ``mode="sequence"``: P comes from every state seen since :meth:`reset`; the expert's recurrent
    state is kept, so each step costs one PredNet step whatever the trajectory's length.
    ``mode="single"``: P is the expert's single-image prediction from the current view.
    Q(a) always comes from the current view alone. ``metric`` names the entry of
    :data:`METRICS` that chooses; every metric's scores are reported in the decision.
    """

    def __init__(self, expert: PredNet, actions: ActionPredictors, view: GridView,
                 mode: Mode = "sequence", metric: str = "mse-minus-change"):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; expected one of {sorted(METRICS)}")
        expected = (expert.config.channels, expert.config.height, expert.config.width)
        cfg = actions.config
        if (cfg.channels, cfg.height, cfg.width) != expected:
            raise ValueError(f"the action predictors work at {cfg.channels}x{cfg.height}x{cfg.width}, "
                             f"the expert at {expected}")
        if (view.height, view.width) != expected[1:]:
            raise ValueError(f"the view is {view.height}x{view.width} but the networks take {expected[1]}x{expected[2]}")
        self.expert = StatefulPredictor(expert)
        self.actions = actions
        self.view = view
        self.mode = mode
        self.metric = metric

    def reset(self) -> None:
        """Start a new trajectory: forget the states seen so far."""
        with torch.inference_mode():
            self.expert.reset()

    def decide(self, image: np.ndarray) -> Decision:
        """Choose the action for the overhead image ``image`` (H x W x 3 uint8)."""
        state_view = self.view(image)
        with torch.inference_mode():
            state = torch.from_numpy(state_view)
            if self.mode == "sequence":
                expert_prediction = self.expert.observe(state)
            else:
                expert_prediction = self.expert.predict_single(state)
            action_predictions = self.actions.predict(state)
            expert_prediction = expert_prediction.to(action_predictions)
            state = state.to(action_predictions)
            scores_by_metric = {
                name: dict(zip((a.value for a in ACTIONS),
                               metric(expert_prediction, action_predictions, state).tolist()))
                for name, metric in METRICS.items()
            }
        chosen = choose_action([scores_by_metric[self.metric][a.value] for a in ACTIONS])
        return Decision(
            action=chosen,
            scores_by_metric=scores_by_metric,
            metric=self.metric,
            expert_prediction=expert_prediction.cpu().numpy(),
            action_predictions=action_predictions.cpu().numpy(),
            state_view=state_view,
        )


# --------------------------------------------------------------------------------------------
# One scored trajectory


@dataclass
class TrajectoryResult:
    """One trajectory and how the scorer judged it (``shared/notes/protocol.md``)."""

    task: str
    mode: str
    metric: str
    start: Cell
    visited: list[Cell]  # start first, then the cell after every step (blocked steps repeat it)
    actions: list[Action]
    scores: list[dict[str, dict[str, float]]]  # per step: metric -> action value -> score
    success: bool
    steps: int
    ground_truth_length: int
    deviated: bool
    extra_steps: int | None  # steps - ground truth, only for successful deviated trajectories
    first_action_correct: bool

    def to_dict(self) -> dict:
        return {
            "task": self.task, "mode": self.mode, "metric": self.metric,
            "start": self.start.as_list(),
            "visited": [c.as_list() for c in self.visited],
            "actions": [a.value for a in self.actions],
            "scores": self.scores,
            "success": self.success, "steps": self.steps,
            "ground_truth_length": self.ground_truth_length,
            "deviated": self.deviated, "extra_steps": self.extra_steps,
            "first_action_correct": self.first_action_correct,
        }

    def to_json(self) -> str:
        """One JSON line (no newline)."""
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: dict) -> TrajectoryResult:
        return cls(
            task=data["task"], mode=data["mode"], metric=data["metric"],
            start=Cell.from_sequence(data["start"]),
            visited=[Cell.from_sequence(c) for c in data["visited"]],
            actions=[Action.parse(a) for a in data["actions"]],
            scores=data["scores"], success=data["success"], steps=data["steps"],
            ground_truth_length=data["ground_truth_length"], deviated=data["deviated"],
            extra_steps=data["extra_steps"], first_action_correct=data["first_action_correct"],
        )


def run_trajectory(driver: RobotDriver, policy: Policy, task: Task, start: Cell,
                   max_steps: int = 50) -> TrajectoryResult:
    """Run ``policy`` from ``start`` until the puck reaches the start's own goal or ``max_steps``.

    The goal is ``task.expert_path(start)[-1]``; only this scoring uses it, never the policy.
    Blocked moves count as steps. The visited cells are the driver's outcomes' cells.
    """
    expert_path = task.expert_path(start)
    goal = expert_path[-1]
    driver.reset_puck(start)
    policy.reset()
    visited, actions, scores = [start], [], []
    success = start == goal
    while not success and len(actions) < max_steps:
        decision = policy.decide(driver.observe().image)
        outcome = driver.perform(decision.action)
        visited.append(outcome.cell)
        actions.append(Action.parse(decision.action))
        scores.append(decision.scores_by_metric)
        success = outcome.cell == goal
    steps = len(actions)
    deviated = tuple(visited) != expert_path
    return TrajectoryResult(
        task=task.name, mode=policy.mode, metric=policy.metric, start=start,
        visited=visited, actions=actions, scores=scores, success=success, steps=steps,
        ground_truth_length=len(expert_path) - 1, deviated=deviated,
        extra_steps=steps - (len(expert_path) - 1) if success and deviated else None,
        first_action_correct=bool(actions) and actions[0] == task.expert_action(start),
    )
