"""Algorithm 1 of Tow et al. (2017): act by comparing predictions, hardware-independent.

At each step the policy views the (arm-removed) overhead image, predicts the expert's next state
P (from the trajectory so far, or from the current image alone), predicts each action's next
state Q(a) from the current image alone, and performs the action whose prediction scores lowest
against P (``docs/protocol.md``).

Pieces:

* :class:`ActionPredictors` - the four action PredNets fused into one grouped network, so all
  four single-image predictions come from one forward pass.
* :data:`METRICS` - how Q(a) is compared with P (:mod:`lfp_baxter.lfp.policy.metrics`).
* :class:`LfPPolicy` - the policy: an image in, an action out (``horizon=2``: a plan of up to two
  actions, for a human whose one move the robot makes in two; ``recovery``: what the closed loop
  does when the trajectory stops making progress, :mod:`lfp_baxter.lfp.policy.loop_breaking`). With two or more torch
  threads the expert and the action predictors run side by side
  (:func:`lfp_baxter.lfp.prednet.run_concurrently`).

The policy only decides: it never sees the goal, a driver or a recorder. The closed loop that
runs it on a robot and scores the trajectory is :mod:`lfp_baxter.lfp.evaluation.trajectory`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import torch
from torch import Tensor

from lfp_baxter.core.grid import ACTIONS, Action, Cell
from lfp_baxter.lfp.policy.config import HORIZONS
from lfp_baxter.lfp.policy.metrics import DEFAULT_METRIC, METRICS, score_every_metric
from lfp_baxter.lfp.prednet import PredNet, SingleImageReadout, StatefulPredictor, share_one_readout
from lfp_baxter.lfp.prednet.parallel import one_thread, run_concurrently
from lfp_baxter.lfp.observation.room_light import RoomNormaliser
from lfp_baxter.lfp.observation.grid_view import GridView

Mode = Literal["sequence", "single"]
MODES: tuple[str, ...] = ("sequence", "single")

# --------------------------------------------------------------------------------------------
# The four action predictors as one grouped network


def predict_every_action(readout: SingleImageReadout, model: PredNet, view: Tensor) -> Tensor:
    """One pass of ``readout`` (one group per action) on ``view`` given to every group:
    ``[3, H, W] -> [4, 3, H, W]`` (``[N, ...]`` -> ``[N, 4, ...]``); ``model`` checks the frames."""
    frames = torch.as_tensor(view)
    model.check_frames(frames)
    single = frames.ndim == 3
    if single:
        frames = frames.unsqueeze(0)
    frames = frames.to(readout.device, readout.dtype)
    with torch.inference_mode():
        predictions = readout(frames.unsqueeze(1).expand(-1, readout.n, -1, -1, -1))
    return predictions[0] if single else predictions


class ActionPredictors:
    """The four action PredNets (in ``ACTIONS`` order) evaluated as ONE batched, grouped pass.

    ``models``: a mapping action -> PredNet, or a sequence of four in ``ACTIONS`` order, all of
    one architecture. Their weights are copied into a :class:`SingleImageReadout` (later changes
    to the models do not reach it); the current image is replicated four ways and one pass gives
    all four single-image predictions.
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
        self.readout = SingleImageReadout(ordered)

    @property
    def config(self):
        return self.readout.config

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return (self.config.channels, self.config.height, self.config.width)

    def predict(self, view: Tensor) -> Tensor:
        """Single-image prediction of every action: ``[3, H, W] -> [4, 3, H, W]`` (``[N, ...]`` -> ``[N, 4, ...]``)."""
        return predict_every_action(self.readout, self.models[0], view)


def choose_index(scores: Sequence[float]) -> int:
    """The index of the lowest score; ties go to the earlier one."""
    return min(range(len(scores)), key=lambda k: (float(scores[k]), k))


def choose_action(scores: Sequence[float]) -> Action:
    """The action with the lowest score; ties go to the earlier action in ``ACTIONS``."""
    if len(scores) != len(ACTIONS):
        raise ValueError(f"need {len(ACTIONS)} scores, got {len(scores)}")
    return ACTIONS[choose_index(scores)]


#: The plans a two-step look-ahead compares with P: every action, then every pair in ACTIONS
#: order (a pair that undoes itself, up then down, predicts the puck staying put).
PLANS_1: tuple[tuple[Action, ...], ...] = tuple((a,) for a in ACTIONS)
PLANS_2: tuple[tuple[Action, ...], ...] = PLANS_1 + tuple((a, b) for a in ACTIONS for b in ACTIONS)


def plan_name(plan: Sequence[Action]) -> str:
    """``"up"``, or ``"up,right"`` for up then right."""
    return ",".join(a.value for a in plan)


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
    # The actions to perform before the next decision (horizon 2: one or two; ``action`` first),
    # and every plan's score under ``metric`` (horizon 2 only).
    plan: tuple[Action, ...] = ()
    plan_scores: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if not self.plan:
            object.__setattr__(self, "plan", (Action.parse(self.action),))

    @property
    def scores(self) -> dict[str, float]:
        """The scores under the metric that chose the action."""
        return self.scores_by_metric[self.metric]

    @property
    def runner_up(self) -> Action:
        """The best-scoring action other than ``action``: what a recovery takes instead."""
        chosen = Action.parse(self.action)
        return min((a for a in ACTIONS if a != chosen), key=lambda a: (self.scores[a.value], ACTIONS.index(a)))


class Policy(Protocol):
    """What the closed loop (:func:`lfp_baxter.lfp.evaluation.trajectory.run_trajectory`) needs of a policy (test
    doubles implement this too)."""

    mode: str
    metric: str
    # Optional: a :data:`lfp_baxter.lfp.policy.loop_breaking.RECOVERIES` strategy the closed loop applies (absent: none).
    # recovery: str | None

    def reset(self) -> None: ...

    def decide(self, image: np.ndarray, puck_cell: Cell | None = None) -> Decision: ...


class ExpertPredictor(Protocol):
    """What the policy needs of the expert: a trained PredNet (wrapped in a StatefulPredictor)
    or, in tests, an oracle. Predictions are of the next state, ``[C, H, W]``."""

    frame_shape: tuple[int, int, int]

    def reset(self) -> None: ...

    def observe(self, state: Tensor) -> Tensor: ...  # after the trajectory so far, ending in state

    def predict_single(self, state: Tensor) -> Tensor: ...  # from state alone


class ActionPredictor(Protocol):
    """What the policy needs of the action predictors: Q(a) for every action, ``[4, C, H, W]``
    (a two-step look-ahead also asks it of its own predictions, one at a time)."""

    frame_shape: tuple[int, int, int]

    def predict(self, state: Tensor) -> Tensor: ...


class LfPPolicy:
    """Algorithm 1 with a trained expert PredNet and the four action predictors.

    ``mode="sequence"``: P comes from every state seen since :meth:`reset`; the expert's recurrent
    state is kept, so each step costs one PredNet step whatever the trajectory's length.
    ``mode="single"``: P is the expert's single-image prediction from the current view.
    Q(a) always comes from the current view alone. ``metric`` names the entry of
    :data:`METRICS` that chooses; every metric's scores are reported in the decision.
    ``expert`` and ``actions`` may also be any :class:`ExpertPredictor` / :class:`ActionPredictor`
    (the oracle tests pass the simulator's true images this way).
    Single mode reads the networks' weights when the policy is built (as ActionPredictors does).

    ``horizon=2`` also predicts every pair of actions (Q(b) of Q(a)) and compares all 20 plans
    with P: a human who moves diagonally, or two cells at once, makes in one move what the robot
    makes in two, and no single Q(a) looks like it. The plan that scores lowest is performed
    whole before the next image (the expert, in sequence mode, then sees states like the
    human's). ``recovery`` names what the closed loop does when the trajectory stops making
    progress (:data:`lfp_baxter.lfp.policy.loop_breaking.RECOVERIES`; None: nothing, Algorithm 1 as the paper has it).
    ``room`` maps each view into the light of the room the networks learnt in (:mod:`lfp_baxter.lfp.observation.room_light`)
    before they see it, and a puck of another colour into the training puck's
    (:mod:`lfp_baxter.lfp.observation.puck_colour`, where the models' room holds it and ``decide`` is told the cell the
    camera saw the puck in); None: the view as the camera gives it.
    """

    def __init__(self, expert: PredNet | ExpertPredictor, actions: ActionPredictors | ActionPredictor,
                 view: GridView, mode: Mode = "sequence", metric: str = DEFAULT_METRIC,
                 horizon: int = 1, recovery: str | None = None, room: RoomNormaliser | None = None):
        from lfp_baxter.lfp.policy.loop_breaking import check_recovery

        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        if metric not in METRICS:
            raise ValueError(f"unknown metric {metric!r}; expected one of {sorted(METRICS)}")
        if horizon not in HORIZONS:
            raise ValueError(f"horizon must be 1 (Algorithm 1) or 2 (a two-action look-ahead), got {horizon!r}")
        self.horizon = horizon
        self.recovery = check_recovery(recovery)
        self.expert: ExpertPredictor = StatefulPredictor(expert) if isinstance(expert, PredNet) else expert
        expected = tuple(self.expert.frame_shape)
        found = tuple(actions.frame_shape)
        if found != expected:
            raise ValueError(f"the action predictors work at {'x'.join(map(str, found))}, "
                             f"the expert at {'x'.join(map(str, expected))}")
        if (view.height, view.width) != expected[1:]:
            raise ValueError(f"the view is {view.height}x{view.width} but the networks take {expected[1]}x{expected[2]}")
        self.actions = actions
        # In single mode P and every Q(a) come from the current view alone: one grouped read-out
        # of all five networks gives them together, about 15% faster than two passes, where they
        # share one architecture.
        self._single = None
        if mode == "single" and isinstance(self.expert, StatefulPredictor) and isinstance(actions, ActionPredictors) \
                and share_one_readout([self.expert.model, *actions.models]):
            self._single = SingleImageReadout([self.expert.model, *actions.models])
        # The expert and the action predictors run side by side where both are this module's
        # networks on the CPU (an oracle may not be safe to call from another thread).
        readout = getattr(actions, "readout", None)
        self._concurrent = (isinstance(self.expert, StatefulPredictor) and isinstance(readout, SingleImageReadout)
                            and self.expert.device.type == "cpu" and readout.device.type == "cpu")
        self.view = view
        if room is not None and room.gain.shape != expected:
            raise ValueError(f"the room normaliser maps {'x'.join(map(str, room.gain.shape))} views, "
                             f"the networks take {'x'.join(map(str, expected))}")
        self.room = room
        self.puck = room.puck_recolour() if room is not None else None
        self.mode = mode
        self.metric = metric

    def reset(self) -> None:
        """Start a new trajectory: forget the states seen so far (and the puck's colour)."""
        # On one thread, as decide's arithmetic: a second one woken here would still be spinning
        # (OpenMP waits busily for a while) when the first step wants that core.
        with torch.inference_mode(), one_thread():
            self.expert.reset()
        if self.puck is not None:
            self.puck.reset()

    def decide(self, image: np.ndarray, puck_cell: Cell | None = None) -> Decision:
        """Choose the action for the overhead image ``image`` (H x W x 3 uint8); ``puck_cell``:
        where the camera saw the puck (only to find its colour; None: leave it as it is)."""
        # The camera's image (arm removed) -> the grid's view -> the training room's light
        # -> the training puck's colour.
        state_view = self.view(image)
        if self.room is not None:
            state_view = self.room(state_view)
        if self.puck is not None and puck_cell is not None:
            state_view = self.puck(state_view, puck_cell)
        # The arithmetic on one thread; the caller's threads go to the two predictions side by side.
        with torch.inference_mode(), one_thread() as threads:
            state = torch.from_numpy(state_view)
            expert_prediction, action_predictions = self.predict(state, threads)
            expert_prediction = expert_prediction.to(action_predictions)
            state = state.to(action_predictions)
            scores = score_every_metric(expert_prediction, action_predictions, state)
            table = torch.stack(list(scores.values())).tolist()  # one read-out of every score
            scores_by_metric = {name: dict(zip((a.value for a in ACTIONS), row)) for name, row in zip(scores, table)}
            plan, plan_scores = None, None
            if self.horizon == 2:
                plan, plan_scores = self._look_ahead(expert_prediction, action_predictions, state, threads)
        chosen = choose_action([scores_by_metric[self.metric][a.value] for a in ACTIONS])
        return Decision(
            action=chosen if plan is None else plan[0],
            scores_by_metric=scores_by_metric,
            metric=self.metric,
            expert_prediction=expert_prediction.cpu().numpy(),
            action_predictions=action_predictions.cpu().numpy(),
            state_view=state_view,
            plan=plan or (),
            plan_scores=plan_scores,
        )

    def _look_ahead(self, expert_prediction: Tensor, action_predictions: Tensor, state: Tensor, threads: int
                    ) -> tuple[tuple[Action, ...], dict[str, float]]:
        """The plan of one or two actions whose predicted outcome scores lowest against P."""
        if isinstance(self.actions, ActionPredictors):  # all 16 pairs in two grouped passes side by side
            second = torch.cat(run_concurrently(lambda: self.actions.predict(action_predictions[:2]),
                                                lambda: self.actions.predict(action_predictions[2:]), threads))
        else:
            second = torch.stack([self.actions.predict(q) for q in action_predictions])
        candidates = torch.cat([action_predictions, second.to(action_predictions).flatten(0, 1)])
        scores = METRICS[self.metric](expert_prediction, candidates, state).tolist()
        return PLANS_2[choose_index(scores)], {plan_name(p): s for p, s in zip(PLANS_2, scores)}

    def predict(self, state: Tensor, threads: int | None = None) -> tuple[Tensor, Tensor]:
        """P ``[3, H, W]`` and the four Q(a) ``[4, 3, H, W]`` for the view ``state``, on ``threads``
        intra-op threads (default: the caller's count).

        In sequence mode this feeds ``state`` to the expert as the trajectory's next state.
        """
        with torch.inference_mode(), one_thread() as caller:
            threads = caller if threads is None else threads
            if self._single is not None:
                torch.set_num_threads(threads)
                frames = state.to(self._single.device, self._single.dtype)
                predictions = self._single(frames.expand(1, self._single.n, *frames.shape))[0]
                return predictions[0], predictions[1:]
            expert = self.expert.observe if self.mode == "sequence" else self.expert.predict_single
            if self._concurrent:
                return run_concurrently(lambda: expert(state), lambda: self.actions.predict(state), threads)
            torch.set_num_threads(threads)  # one_thread restores the caller's count after
            return expert(state), self.actions.predict(state)
