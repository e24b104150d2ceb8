"""The LfP policy as a Gymnasium agent: :func:`run_policy` runs one episode of a
:class:`lfp.policy.Policy` through a :class:`lfp.envs.GridPuckEnv` and scores it as
:func:`lfp.trajectory.run_trajectory` does.

The policy needs more than the observation: ``Policy.decide(image, puck_cell)`` takes the
arm-removed image (the ``"image"`` observation) and the cell the camera last saw the puck in
(``info["cell"]``); a policy built by ``lfp.checkpoint_policy.CheckpointPolicy`` also needs the
robot it looks through (``policy_for(env.unwrapped.driver, env.unwrapped.task)``). A plan of two
actions (``horizon=2``) is stepped whole, and a recovery (``lfp.recovery``) changes a step after
the puck was seen again where it had been, as in the closed loop; the result is a
:class:`lfp.trajectory.TrajectoryResult`, the JSON line ``lfp evaluate`` writes.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from core.grid import ACTIONS, Action, Cell

if TYPE_CHECKING:
    import gymnasium as gym

    from lfp.policy import Policy
    from lfp.trajectory import TrajectoryResult

__all__ = ["run_policy"]


def run_policy(env: gym.Env, policy: Policy, start: Cell | tuple[int, int] | None = None,
               seed: int | None = None) -> TrajectoryResult:
    """One episode of ``policy`` in ``env`` (an ``lfp/...`` environment with the ``"image"``
    observation, wrapped or not) from ``start`` (None: the environment draws one, from ``seed``)."""
    from lfp.recovery import best_untried, check_recovery, stopped_progressing
    from lfp.trajectory import TrajectoryResult

    inner = env.unwrapped
    if getattr(inner, "observation", None) != "image":
        raise ValueError("run_policy needs an lfp environment with observation='image' (the policy "
                         "rectifies the image itself)")
    task = inner.task
    options = None if start is None else {"start": tuple(start) if not isinstance(start, Cell) else start}
    image, info = env.reset(seed=seed, options=options)
    begin = Cell.from_sequence(info["start"])
    visited, actions, scores, plans = [begin], [], [], []
    true_cells = [None if info["true_cell"] is None else Cell.from_sequence(info["true_cell"])]
    recovery = check_recovery(getattr(policy, "recovery", None))
    tried: dict[Cell, set[Action]] = {}
    recoveries, success, over = 0, False, False
    policy.reset()
    while not over:
        stuck = recovery is not None and stopped_progressing(visited)
        if stuck and recovery == "reset-expert":
            policy.reset()
        decision = policy.decide(image, visited[-1])
        plan = decision.plan
        if stuck:
            recoveries += 1
            if recovery == "runner-up":
                plan = (decision.runner_up,)
            elif recovery == "untried":
                plan = (best_untried(decision.scores, tried.get(visited[-1], set())),)
            decision = dataclasses.replace(decision, action=plan[0], plan=plan)
        tried.setdefault(visited[-1], set()).add(Action.parse(plan[0]))
        performed = []
        plans.append(performed)
        for action in plan:  # a plan of two is performed whole, as the closed loop does
            image, _, terminated, truncated, info = env.step(ACTIONS.index(Action.parse(action)))
            over, success = terminated or truncated, terminated
            if info["error"] is not None:
                break  # nothing was performed: the episode ends on the driver's error
            performed.append(Action.parse(action).value)
            visited.append(Cell.from_sequence(info["cell"]))
            true_cells.append(None if info["true_cell"] is None else Cell.from_sequence(info["true_cell"]))
            actions.append(Action.parse(action))
            scores.append(decision.scores_by_metric)
            if over:
                break
    steps = len(actions)
    ground_truth = task.ground_truth_length(begin)
    deviated = not task.follows_expert(begin, visited)
    return TrajectoryResult(
        task=task.name, mode=policy.mode, metric=policy.metric, start=begin, visited=visited, actions=actions,
        scores=scores, success=success, steps=steps, ground_truth_length=ground_truth, deviated=deviated,
        extra_steps=steps - ground_truth if success and deviated else None,
        first_action_correct=bool(actions) and actions[0] in task.expert_first_actions(begin),
        error=info["error"], recoveries=recoveries,
        plans=plans if getattr(policy, "horizon", 1) > 1 else None,
        true_cells=true_cells if any(c is not None for c in true_cells) else None,
        robot_fault=bool(info["robot_fault"]))
