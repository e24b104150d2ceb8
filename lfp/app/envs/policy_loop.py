"""The LfP policy as a Gymnasium agent: :func:`run_policy` runs one episode of a
:class:`lfp_baxter.lfp.policy.action_selection.Policy` through a :class:`lfp_baxter.lfp.app.envs.GridPuckEnv` and scores it as
:func:`lfp_baxter.lfp.evaluation.trajectory.run_trajectory` does.

The policy needs more than the observation: ``Policy.decide(image, puck_cell)`` takes the
arm-removed image (the ``"image"`` observation) and the cell the camera last saw the puck in
(``info["cell"]``); a policy built by ``lfp_baxter.lfp.policy.checkpoint_policy.CheckpointPolicy`` also needs the
robot it looks through (``policy_for(env.unwrapped.driver, env.unwrapped.task)``). A plan of two
actions (``horizon=2``) is stepped whole, and a recovery (``lfp_baxter.lfp.policy.loop_breaking``) changes a step after
the puck was seen again where it had been, as in the closed loop; the result is a
:class:`lfp_baxter.lfp.evaluation.trajectory.TrajectoryResult`, the JSON line ``lfp evaluate`` writes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from lfp_baxter.core.grid import ACTIONS, Action, Cell

if TYPE_CHECKING:
    import gymnasium as gym

    from lfp_baxter.lfp.policy.action_selection import Policy
    from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

__all__ = ["run_policy"]


def run_policy(env: gym.Env, policy: Policy, start: Cell | tuple[int, int] | None = None,
               seed: int | None = None) -> TrajectoryResult:
    """One episode of ``policy`` in ``env`` (an ``lfp/...`` environment with the ``"image"``
    observation, wrapped or not) from ``start`` (None: the environment draws one, from ``seed``)."""
    from lfp_baxter.lfp.policy.loop_breaking import RecoveringDecisions
    from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

    inner = env.unwrapped
    if getattr(inner, "observation", None) != "image":
        raise ValueError("run_policy needs an lfp environment with observation='image' (the policy "
                         "rectifies the image itself)")
    task = inner.task
    options = None if start is None else {"start": tuple(start) if not isinstance(start, Cell) else start}
    image, info = env.reset(seed=seed, options=options)
    begin = Cell.from_sequence(info["start"])
    visited, actions, scores, checks = [begin], [], [], []
    true_cells = [None if info["true_cell"] is None else Cell.from_sequence(info["true_cell"])]
    decisions, plans = RecoveringDecisions(policy), []
    success, over = False, False
    policy.reset()
    while not over:
        if info.get("check") is not None:  # the drift record, as run_trajectory keeps it
            checks.append(info["check"])
        decision = decisions.decide(image, visited)
        plan = decision.plan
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
    truth = getattr(inner.driver, "true_room_change", None)
    return TrajectoryResult.scored(task, policy, begin, visited, actions, scores, success, info["error"],
                                   decisions.recoveries, plans, true_cells, bool(info["robot_fault"]), checks,
                                   None if truth is None else truth())
