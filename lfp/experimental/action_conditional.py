"""One action-conditional PredNet in place of the four action networks.

Tow et al. (2017) name action-conditional networks as the alternative to one PredNet per
action: a single network that is told which action it is predicting. Here the action enters as
``len(ACTIONS)`` constant one-hot planes appended to every ConvLSTM input, after the coordinate
maps if any (:attr:`lfp_baxter.lfp.prednet.PredNetConfig.action_channels`). Every layer rather than the
bottom one only: a one-cell move is 4 pixels at 36 x 60, and only the upper layers see that far
(the bottom layer's 3 x 3 gates and read-out span +-2 pixels), so a condition given only below
would reach the layers that decide the move through the errors of the blank step-0 prediction
alone. The extra input channels cost 4 of about 30-50 per gate convolution.

* :class:`ConditionalActionPredictor` - the policy's :class:`lfp_baxter.lfp.policy.action_selection.ActionPredictor`: the four
  actions' single-image predictions from one read-out pass (the network under each action as one
  group of a :class:`lfp_baxter.lfp.prednet.SingleImageReadout`, the conditions folded into its constants).
* :func:`build_conditional_sequences` - every primitive run's windows, each with its run's action.
* :func:`train_conditional` - one network on all of them, ``actions.safetensors`` with the
  validation MSE and copy-last ratio of each action; :func:`train_with_conditional`: a
  :class:`lfp_baxter.lfp.training.models_folder.TrainRequest` whose predictors may name it (the
  experimental ``train --predictors actions``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lfp_baxter.core.atomic_files import write_json_atomic
from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.policy.action_selection import predict_every_action
from lfp_baxter.lfp.prednet import CheckpointError, PredNet, PredNetConfig, SingleImageReadout, load_checkpoint, save_checkpoint
from lfp_baxter.lfp.training.predictor import (
    TrainConfig,
    checkpoint_mismatch,
    copy_last_mse,
    train_predictor,
    training_metadata,
    validation_mse,
    write_loss_curve,
)

#: The conditional network's predictor name: the experimental ``train --predictors actions``
#: writes ``actions.safetensors``, ``evaluate --action-predictor conditional`` reads it
#: (lfp_baxter.lfp.experimental.options).
CONDITIONAL = "actions"


def checkpoint_name() -> str:
    return f"{CONDITIONAL}.safetensors"


def one_hot(index: int) -> np.ndarray:
    """The condition of ``ACTIONS[index]``: ``(len(ACTIONS),)`` float32, 1 at ``index``."""
    if not 0 <= index < len(ACTIONS):
        raise ValueError(f"action index {index} outside 0..{len(ACTIONS) - 1}")
    row = np.zeros(len(ACTIONS), np.float32)
    row[index] = 1.0
    return row


def conditional_config(base: PredNetConfig) -> PredNetConfig:
    """``base`` made action-conditional on the four actions."""
    return dataclasses.replace(base, action_channels=len(ACTIONS))


# --------------------------------------------------------------------------------------------
# The policy's side


class ConditionalActionPredictor:
    """An :class:`lfp_baxter.lfp.policy.action_selection.ActionPredictor` from one action-conditional PredNet.

    ``predict`` gives the four actions' single-image predictions (``ACTIONS`` order) in one pass:
    the network's weights copied into a :class:`SingleImageReadout` four times, group k under
    action k's condition (later changes to the model do not reach it).
    """

    def __init__(self, model: PredNet):
        if model.config.action_channels != len(ACTIONS):
            raise ValueError(f"an action-conditional PredNet needs action_channels = {len(ACTIONS)} (one per "
                             f"action), this one has {model.config.action_channels}")
        self.model = model.eval()
        self.readout = SingleImageReadout([model] * len(ACTIONS),
                                          [torch.from_numpy(one_hot(k))[None] for k in range(len(ACTIONS))])

    @property
    def config(self) -> PredNetConfig:
        return self.model.config

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return (self.config.channels, self.config.height, self.config.width)

    def predict(self, view: Tensor) -> Tensor:
        """Single-image prediction of every action: ``[3, H, W] -> [4, 3, H, W]`` (``[N, ...]`` -> ``[N, 4, ...]``)."""
        return predict_every_action(self.readout, self.model, view)


def load_conditional(models: Path, device: str = "cpu") -> ConditionalActionPredictor:
    """The conditional network of the folder ``models``; a clear :class:`CheckpointError` if it is
    not there or not action-conditional."""
    path = Path(models) / checkpoint_name()
    if not path.is_file():
        raise CheckpointError(f"{path} is missing: the conditional action predictor is trained with "
                              f"lfp train --data DATA --out {models} --predictors {CONDITIONAL}")
    model = load_checkpoint(path, map_location=device)[0]
    if model.config.action_channels != len(ACTIONS):
        raise CheckpointError(f"checkpoint {path}: not an action-conditional network over the {len(ACTIONS)} "
                              f"actions (action_channels = {model.config.action_channels})")
    return ConditionalActionPredictor(model)


# --------------------------------------------------------------------------------------------
# Training material and training


@dataclass(frozen=True)
class ConditionalSequences:
    """Every action's windows of one split, ``ACTIONS`` order, each with its action's one-hot row."""

    split: str
    sequences: np.ndarray  # (N, nt, C, H, W)
    conditions: np.ndarray  # (N, len(ACTIONS))
    by_action: dict[str, slice]  # action value -> its rows

    def __len__(self) -> int:
        return len(self.sequences)


def conditional_episode_names(split: str) -> tuple[str, ...]:
    """The primitive runs of every action in ``split``: the conditional network's material."""
    from lfp_baxter.lfp.training.sequences import predictor_episodes

    return tuple(spec.name for a in ACTIONS for spec in predictor_episodes(a.value, split))


def build_conditional_sequences(views: dict, split: str, length: int) -> ConditionalSequences:
    """The four action predictors' windows of ``split`` (:func:`lfp_baxter.lfp.training.sequences.build_sequences`),
    stacked in ``ACTIONS`` order, each labelled with its run's action."""
    from lfp_baxter.lfp.training.sequences import build_sequences

    parts, conditions, by_action, start = [], [], {}, 0
    for k, action in enumerate(ACTIONS):
        windows = build_sequences(views, action.value, split, length).sequences
        parts.append(windows)
        conditions.append(np.repeat(one_hot(k)[None], len(windows), axis=0))
        by_action[action.value] = slice(start, start + len(windows))
        start += len(windows)
    return ConditionalSequences(split, np.concatenate(parts), np.concatenate(conditions), by_action)


def per_action_metrics(model: PredNet, val: ConditionalSequences, device: str = "cpu") -> dict[str, dict]:
    """Each action's validation MSE, copy-last MSE and their ratio (as the four networks report theirs)."""
    out = {}
    for action, rows in val.by_action.items():
        mse = validation_mse(model, val.sequences[rows], device, conditions=val.conditions[rows])
        copy = copy_last_mse(val.sequences[rows])
        out[action] = {"val_mse": mse, "copy_last_mse": copy, "ratio": mse / copy if copy > 0 else float("inf"),
                       "val_windows": rows.stop - rows.start}
    return out


def train_conditional(views: dict, out: Path, base: PredNetConfig, schedule: TrainConfig, window: int,
                      force: bool = False, progress: bool = True) -> dict:
    """Train (or keep, if it fits what is asked) ``out/actions.safetensors`` on every primitive run.

    Returns its summary (training.json's entry): the usual figures over all validation windows
    and ``per_action``. Prints one line per action.
    """
    config = conditional_config(base)
    train = build_conditional_sequences(views, "train", window)
    val = build_conditional_sequences(views, "val", window)
    checkpoint = Path(out) / checkpoint_name()
    if checkpoint.exists() and not force:
        why = checkpoint_mismatch(checkpoint, config, schedule, train.sequences, val.sequences, "keep")
        if why is None:
            from lfp_baxter.lfp.prednet import read_sidecar

            summary = read_sidecar(checkpoint)["metadata"]["metrics"]
            print(f"train {CONDITIONAL}: kept the existing checkpoint (use --force to retrain)", flush=True)
            return summary
        print(f"train {CONDITIONAL}: training again: {why}", flush=True)
    model, result = train_predictor(CONDITIONAL, train.sequences, val.sequences, config, schedule, None,
                                    progress=progress, conditions=(train.conditions, val.conditions))
    summary = {**result.summary(), "per_action": per_action_metrics(model, val, schedule.device)}
    # What checkpoint_mismatch compares (training_metadata) stays as for any predictor; the
    # conditions' order and the windows per action are recorded beside it.
    windows_per_action = {a: {"train": s.stop - s.start, "val": val.by_action[a].stop - val.by_action[a].start}
                          for a, s in train.by_action.items()}
    save_checkpoint(checkpoint, model, {**training_metadata(CONDITIONAL, schedule, train.sequences, val.sequences,
                                                            "keep"),
                                        "actions": [a.value for a in ACTIONS],
                                        "windows_per_action": windows_per_action, "metrics": summary})
    write_loss_curve(result, checkpoint.with_suffix(".loss.png"))
    write_json_atomic(checkpoint.with_suffix(".history.json"),
                      {"train_loss": result.train_loss, "val_history": result.val_history, **summary}, indent=None)
    print(f"train {CONDITIONAL}: val MSE {result.val_mse:.5f}, copy-last {result.copy_last_mse:.5f}, "
          f"ratio {result.ratio:.3f} (best epoch {result.best_epoch} of {result.epochs_run}, "
          f"{result.seconds:.0f} s)", flush=True)
    for action, figures in summary["per_action"].items():
        print(f"train {CONDITIONAL} ({action}): val MSE {figures['val_mse']:.5f}, copy-last "
              f"{figures['copy_last_mse']:.5f}, ratio {figures['ratio']:.3f}", flush=True)
    return summary


def train_with_conditional(request, progress: bool = True) -> dict:
    """:func:`lfp_baxter.lfp.training.models_folder.train_models` of ``request``, where its predictors may
    also name :data:`CONDITIONAL`: that one trained by :func:`train_conditional` on the same
    room's views."""
    from lfp_baxter.lfp.datasets.episodes import EpisodeStore
    from lfp_baxter.lfp.training.models_folder import merge_training_summary, train_models
    from lfp_baxter.lfp.training.sequences import load_views, training_room

    predictors = request.predictors or ()
    if CONDITIONAL not in predictors:
        return train_models(request, progress)
    others = tuple(p for p in predictors if p != CONDITIONAL)
    summary = train_models(dataclasses.replace(request, predictors=others), progress) if others else {}
    store = EpisodeStore(request.data)
    needed = sorted({n for split in ("train", "val") for n in conditional_episode_names(split)})
    missing = [n for n in needed if not store.complete(n)]
    if missing:
        raise ValueError(f"{len(missing)} episodes missing from {request.data}: {', '.join(missing)} "
                         f"(record them with: lfp collect --out {request.data})")
    model = request.model
    room = training_room(store, model.height, model.width, request.normalise)
    views = load_views(store, needed, model.height, model.width, room)
    Path(request.out).mkdir(parents=True, exist_ok=True)
    if room is not None:
        room.save(request.out)
    summary[CONDITIONAL] = train_conditional(views, request.out, model, request.schedule, request.window,
                                             request.force, progress=progress)
    merge_training_summary(Path(request.out) / "training.json", {CONDITIONAL: summary[CONDITIONAL]})
    return summary
