"""The policy's options, written once: :class:`PolicyConfig`.

Each field carries its command-line option in its metadata (:func:`option`): the flag, the choices
the product offers, the help. From the fields come ``lfp evaluate``'s and ``lfp robustness``'s
flags (:func:`add_policy_options`), the config of their arguments (:meth:`PolicyConfig.from_args`)
and the arguments back (:meth:`PolicyConfig.arguments`, what ``lfp reproduce`` hands its
evaluation workers), :class:`lfp_baxter.lfp.policy.checkpoint_policy.CheckpointPolicy`'s options and
the resumable log's spec (:meth:`PolicyConfig.spec`: every field, so a field added here is in it).

A field's metadata ``choices`` are what the product's commands offer; the values the library
implements beyond them (another metric, recovery or normalisation) are an experiment's
(:mod:`lfp_baxter.lfp.experimental.options`), and :meth:`PolicyConfig.__post_init__` accepts them.
Importing this module loads no torch.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

from lfp_baxter.lfp.observation.room_light import NORMALISATIONS
from lfp_baxter.lfp.policy.loop_breaking import RECOVERIES
from lfp_baxter.lfp.policy.metrics import DEFAULT_METRIC, METRICS, PAPER_METRIC

__all__ = ["HORIZONS", "IMPLEMENTED", "NO_RECOVERY", "PolicyConfig", "add_policy_options", "option"]

#: ``--recovery none``: Algorithm 1 as the paper has it.
NO_RECOVERY = "none"
#: 1: Algorithm 1; 2: a two-action look-ahead.
HORIZONS: tuple[int, ...] = (1, 2)
#: Every value the library implements, by field; the product's commands offer the fields'
#: metadata ``choices``, the experimental entry all of these (lfp/experimental/options.py).
IMPLEMENTED: dict[str, tuple] = {"metric": tuple(METRICS), "horizon": HORIZONS,
                                 "recovery": (NO_RECOVERY, *RECOVERIES), "normalise": NORMALISATIONS}


def option(help: str, choices: tuple | None = None, type=None) -> dict:
    """A :class:`PolicyConfig` field's metadata: its flag (``--`` and the name with dashes),
    the product's ``choices``, the value's ``type`` (a converter; default: the choices' type)."""
    return {"help": help, "choices": choices, "type": type}


@dataclass(frozen=True)
class PolicyConfig:
    """How the policy decides (Algorithm 1 and what it adds); see the module docstring."""

    metric: str = field(default=DEFAULT_METRIC, metadata=option(
        f"how each Q(a) is compared with P (lfp/policy/metrics.py): {PAPER_METRIC} (the paper's) or "
        f"{DEFAULT_METRIC} (default: less how little Q(a) changes the state)", (PAPER_METRIC, DEFAULT_METRIC)))
    horizon: int = field(default=1, metadata=option(
        "1: Algorithm 1 (default); 2: also compare P with every pair of actions and perform the best plan whole "
        "(for a human who moves diagonally or two cells at once)", HORIZONS, int))
    recovery: str = field(default="untried", metadata=option(
        "when the puck is seen again in a cell it was in (a blocked move, a loop), do something else once: untried, "
        "the best action not yet tried from that cell (default); none: Algorithm 1 as the paper has it "
        "(lfp/policy/loop_breaking.py)", ("untried", NO_RECOVERY)))
    normalise: str | None = field(default=None, metadata=option(
        "map the robot's views into the light of the room the models learnt in, by the background its calibration "
        "measured (lfp/observation/room_light.py): flat-field or none; default: as the models' room.npz says "
        "(none without one)", ("flat-field", "none")))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value, values = getattr(self, f.name), IMPLEMENTED.get(f.name)
            # (a field whose default is None may stay None: normalise, "as the models' room.npz says")
            if values is not None and value not in values and not (value is None and f.default is None):
                raise ValueError(f"unknown {f.name} {value!r}; expected one of {', '.join(map(str, values))}")

    @property
    def recovery_strategy(self) -> str | None:
        """The recovery as :class:`lfp_baxter.lfp.policy.action_selection.LfPPolicy` takes it (None: none)."""
        return None if self.recovery == NO_RECOVERY else self.recovery

    def spec(self) -> dict:
        """Every field by name: what of a resumable log's spec (lfp/evaluation/resume.py) comes from
        the policy's options."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_args(cls, args: argparse.Namespace, **fixed) -> PolicyConfig:
        """The config of parsed options (:func:`add_policy_options`); ``fixed``: fields set otherwise."""
        return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
                      if hasattr(args, f.name) and f.name not in fixed}, **fixed)

    def arguments(self, skip: tuple[str, ...] = ()) -> list[str]:
        """This config as command-line options (every field but ``skip`` and those that are None)."""
        return [part for f in dataclasses.fields(self) if f.name not in skip and getattr(self, f.name) is not None
                for part in (_flag(f), str(getattr(self, f.name)))]


def _flag(f: dataclasses.Field) -> str:
    return "--" + f.name.replace("_", "-")


def add_policy_options(parser: argparse.ArgumentParser, config: type[PolicyConfig] = PolicyConfig,
                       choices: Mapping[str, tuple] | None = None, only: tuple[str, ...] | None = None,
                       unset: str | None = None) -> None:
    """A flag per field of ``config`` (``only``: those), its default the field's; ``choices``: other
    choices than the fields' metadata gives, by field (an experiment's wider ones); ``unset``: no
    default (None), this said instead (``lfp reproduce``: the recipe's)."""
    for f in dataclasses.fields(config):
        if (only is not None and f.name not in only) or "help" not in f.metadata:
            continue
        offered = (choices or {}).get(f.name, f.metadata["choices"])
        convert = f.metadata["type"] or (type(offered[0]) if offered else str)
        help_text = f.metadata["help"]
        if offered != f.metadata["choices"]:
            help_text += f" (here also: {', '.join(str(c) for c in offered if c not in f.metadata['choices'])})"
        if unset is not None:
            help_text += f"; unset: {unset}"
        parser.add_argument(_flag(f), type=convert, choices=offered, default=None if unset else f.default,
                            help=help_text)
