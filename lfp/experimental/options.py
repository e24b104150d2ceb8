"""What only an ablation uses, in one place: the choices the product's commands do not offer.

``python -m lfp_baxter.lfp.app.cli.experimental COMMAND ...`` is ``lfp COMMAND ...`` with these
(the ablation scripts, bench/ablation.py and bench/compare_*.py, and the commands of the
ablation pages under docs/results/ run it):

* ``evaluate`` and ``robustness``: every metric, recovery and normalisation the library
  implements (:data:`POLICY_CHOICES`: ``mse-minus-local-change``, ``runner-up``,
  ``reset-expert``, ``gain-offset``), and ``evaluate --action-predictor conditional``
  (:class:`ConditionalActionNetwork`);
* ``train``: ``--top-dilation``, ``--human-arm keep|remove|both`` (the product trains its experts on
  :data:`PRODUCT_HUMAN_ARM`), ``--normalise gain-offset`` and ``--predictors actions`` (the
  action-conditional network).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.lfp.observation.room_light import NORMALISATIONS
from lfp_baxter.lfp.policy.config import IMPLEMENTED
from lfp_baxter.lfp.training.sequences import HUMAN_ARM_OPTIONS, PRODUCT_HUMAN_ARM

__all__ = ["ACTION_PREDICTOR_KINDS", "ConditionalActionNetwork", "ExperimentalOptions", "POLICY_CHOICES",
           "PRODUCT_HUMAN_ARM", "TRAIN_CHOICES"]

#: PolicyConfig's fields with every value the library implements (the product offers fewer).
POLICY_CHOICES: dict[str, tuple] = {name: IMPLEMENTED[name] for name in ("metric", "recovery", "normalise")}
#: ``train``'s: every normalisation of the training room, every human-arm option.
TRAIN_CHOICES: dict[str, tuple] = {"normalise": NORMALISATIONS, "human_arm": HUMAN_ARM_OPTIONS}
#: ``evaluate --action-predictor``: the four networks (the paper's, the product's) or the conditional one.
ACTION_PREDICTOR_KINDS: tuple[str, ...] = ("four", "conditional")


@dataclass(frozen=True)
class ConditionalActionNetwork:
    """The action predictors as one action-conditional network, ``actions.safetensors``
    (:mod:`lfp_baxter.lfp.experimental.action_conditional`): a
    :class:`lfp_baxter.lfp.policy.checkpoint_policy.ActionNetworks`."""

    def files(self) -> tuple[str, ...]:
        from lfp_baxter.lfp.experimental.action_conditional import checkpoint_name

        return (checkpoint_name(),)

    def load(self, models: Path, device: str):
        from lfp_baxter.lfp.experimental.action_conditional import load_conditional

        return load_conditional(Path(models), device)


@dataclass(frozen=True)
class ExperimentalOptions:
    """The experimental entry's options beyond the product's (their defaults: the product's)."""

    action_predictor: str = "four"
    top_dilation: int = 1
    human_arm: str = PRODUCT_HUMAN_ARM

    def action_networks(self):
        """The :class:`lfp_baxter.lfp.policy.checkpoint_policy.ActionNetworks` ``action_predictor`` names."""
        from lfp_baxter.lfp.policy.checkpoint_policy import FourActionNetworks

        if self.action_predictor not in ACTION_PREDICTOR_KINDS:
            raise ValueError(f"unknown action predictor {self.action_predictor!r}; expected one of "
                             f"{', '.join(ACTION_PREDICTOR_KINDS)}")
        return ConditionalActionNetwork() if self.action_predictor == "conditional" else FourActionNetworks()
