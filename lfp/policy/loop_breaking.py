"""Recovering from an incorrect prediction: what the closed loop does when a trajectory stops
making progress.

The robot's side knows only what its camera saw: the cell the puck was seen in after each action
(``ActionOutcome.cell``). A trajectory has stopped making progress when the puck is seen in a cell
it was already seen in during this trajectory: a blocked move (the puck stays put) or a loop. The
policy's prediction then led it astray once, and following it again would repeat it, so the next
step does something else, once:

* ``"runner-up"``: perform the action that scored second best at the next step;
* ``"untried"``: perform the best-scoring action not yet performed from this cell in this
  trajectory (the best one again once all four were): a runner-up that itself leads back is not
  taken twice, which ``"runner-up"`` does when the two best both fail;
* ``"reset-expert"``: forget the states seen so far and read the expert again from the current
  image alone (sequence mode: the expert's recurrent state restarts; in single-image mode every
  step already reads it so, and this changes nothing).

``"untried"`` is the default of every command (:class:`lfp_baxter.lfp.policy.config.PolicyConfig`);
``none`` (``--recovery none``) runs Algorithm 1 as the paper has it; ``runner-up`` and
``reset-expert`` are the ablation's (:mod:`lfp_baxter.lfp.experimental.options`). The goal is never used (the policy and this rule do
not know it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from lfp_baxter.core.grid import ACTIONS, Action, Cell

RECOVERIES: tuple[str, ...] = ("runner-up", "untried", "reset-expert")


def check_recovery(recovery: str | None) -> str | None:
    """``recovery`` if it names a strategy (or is None), else a ValueError listing them."""
    if recovery is not None and recovery not in RECOVERIES:
        raise ValueError(f"unknown recovery {recovery!r}; expected one of: {', '.join(RECOVERIES)} (or none)")
    return recovery


def best_untried(scores: dict[str, float], tried: set[Action]) -> Action:
    """The lowest-scoring action not in ``tried`` (ties: ACTIONS order); the best if all were."""
    ranked = sorted(ACTIONS, key=lambda a: (scores[a.value], ACTIONS.index(a)))
    return next((a for a in ranked if a not in tried), ranked[0])


def stopped_progressing(seen: Sequence[Cell]) -> bool:
    """Whether the last cell the puck was seen in was seen before in this trajectory."""
    return len(seen) > 1 and seen[-1] in seen[:-1]


class RecoveringDecisions:
    """The policy's decisions over one trajectory, with its recovery applied: where the puck was
    seen again in a cell it had been in, the step does something else once (the module's rules).
    The closed loop (:func:`lfp_baxter.lfp.evaluation.trajectory.run_trajectory`) and the Gymnasium agent
    (:func:`lfp_baxter.lfp.app.envs.run_policy`) both decide through this, so they decide alike."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.recovery = check_recovery(getattr(policy, "recovery", None))
        self.recoveries = 0  # the steps the recovery changed
        self.tried: dict[Cell, set[Action]] = {}  # the actions performed from each cell the puck was seen in

    def decide(self, image, visited: Sequence[Cell]):
        """The decision for the step from ``visited[-1]`` (the cells seen so far, the start first)
        on ``image``; its ``plan`` is what to perform."""
        stuck = self.recovery is not None and stopped_progressing(visited)
        if stuck and self.recovery == "reset-expert":
            self.policy.reset()  # the expert reads the current image afresh
        decision = self.policy.decide(image, visited[-1])
        plan = decision.plan
        if stuck:
            self.recoveries += 1
            if self.recovery == "runner-up":
                plan = (decision.runner_up,)
            elif self.recovery == "untried":
                plan = (best_untried(decision.scores, self.tried.get(visited[-1], set())),)
            # What was performed is what a recording shows.
            decision = dataclasses.replace(decision, action=plan[0], plan=plan)
        self.tried.setdefault(visited[-1], set()).add(Action.parse(plan[0]))
        return decision
