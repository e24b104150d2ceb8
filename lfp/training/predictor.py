"""Training one predictor: the paper's recipe (Lotter et al.'s KITTI schedule as kept by Tow et al.)
plus early stopping on the validation sequences.

Defaults: batch 4, 64 samples per epoch, up to 500 epochs, Adam at 1e-3 dropping to 1e-4 halfway
(KITTI: 75 of 150 epochs), L_0 loss with zero weight at t = 0; the weights that score best on
validation (pixel MSE on t >= 1) are kept. Every figure is reported next to the copy-last-frame
MSE on the same validation frames, and their ratio.

The losses it minimises are :mod:`lfp_baxter.lfp.training.losses`.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from lfp_baxter.core.atomic_files import write_bytes_atomic, write_json_atomic
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, save_checkpoint
from lfp_baxter.lfp.training.losses import change_weighted_loss, default_time_loss_weights, prednet_loss

# --- training ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainConfig:
    batch_size: int = 4
    samples_per_epoch: int = 64
    max_epochs: int = 500
    learning_rate: float = 1e-3
    learning_rate_after_drop: float = 1e-4
    drop_at_fraction: float = 0.5
    patience_epochs: int = 60  # stop when validation has not improved for this long
    seed: int = 0
    device: str = "cpu"
    # Lengths of the training sequences, taken in turn batch by batch, each cut at a random offset
    # from the nt-frame windows; () means the whole windows only (the paper). Short ones train
    # the first real prediction (t = 1, what a single image gives) as often as the later ones.
    window_lengths: tuple[int, ...] = ()
    # Weight of the first real prediction (t = 1, made from one frame: what the single-image
    # read-out gives) relative to each later one; 1 is the Keras recipe's uniform 1/(nt - 1).
    first_step_weight: float = 1.0
    # Extra loss weight of the pixels that changed since the previous frame (0: the uniform L_0
    # loss of the reference; see change_weighted_loss).
    change_weight: float = 0.0
    # A run that ends on a plateau (its validation / copy-last ratio above this) is trained again
    # from another initialisation (seed + 1000 k), up to ``retrains`` times; the best run is kept.
    # 0: never. The first run is the one a schedule without this gives, so it changes nothing where
    # the first run ends below the ratio.
    retrain_above_ratio: float = 0.0
    retrains: int = 0

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.samples_per_epoch < self.batch_size or self.max_epochs < 1:
            raise ValueError("batch_size, samples_per_epoch and max_epochs must be positive "
                             "(and samples_per_epoch >= batch_size)")
        if not 0.0 <= self.drop_at_fraction <= 1.0:
            raise ValueError(f"drop_at_fraction must lie in [0, 1], got {self.drop_at_fraction}")
        object.__setattr__(self, "window_lengths", tuple(int(k) for k in self.window_lengths))
        if any(k < 2 for k in self.window_lengths):
            raise ValueError(f"training sequences need at least 2 frames, got window_lengths {self.window_lengths}")
        if not (math.isfinite(self.first_step_weight) and self.first_step_weight > 0):
            raise ValueError(f"first_step_weight must be a positive number, got {self.first_step_weight}")
        if not (math.isfinite(self.change_weight) and self.change_weight >= 0):
            raise ValueError(f"change_weight must be a number >= 0, got {self.change_weight}")
        if not (math.isfinite(self.retrain_above_ratio) and self.retrain_above_ratio >= 0) or self.retrains < 0:
            raise ValueError("retrain_above_ratio must be a number >= 0 and retrains >= 0, got "
                             f"{self.retrain_above_ratio} and {self.retrains}")

    def attempt_seeds(self) -> list[int]:
        """The seed of each training run the schedule allows: its own, then one per retrain."""
        return [self.seed + 1000 * k for k in range(1 + (self.retrains if self.retrain_above_ratio > 0 else 0))]

    def time_loss_weights(self, steps: int) -> torch.Tensor:
        """Per-step loss weights for a sequence of ``steps`` frames: 0 at t = 0 (no prediction),
        ``first_step_weight`` at t = 1 and 1 after, normalised to sum to 1."""
        weights = default_time_loss_weights(steps)
        weights[1] *= self.first_step_weight
        return weights / weights.sum()


@dataclass
class TrainResult:
    predictor: str
    val_mse: float
    copy_last_mse: float
    best_epoch: int
    epochs_run: int
    seconds: float
    train_loss: list[float] = field(default_factory=list)
    val_history: list[float] = field(default_factory=list)
    attempt_ratios: list[float] = field(default_factory=list)  # every run's ratio, the kept one's included
    seed: int | None = None  # the kept run's initialisation

    @property
    def ratio(self) -> float:
        return self.val_mse / self.copy_last_mse if self.copy_last_mse > 0 else math.inf

    def summary(self) -> dict:
        summary = {"val_mse": self.val_mse, "copy_last_mse": self.copy_last_mse, "ratio": self.ratio,
                   "best_epoch": self.best_epoch, "epochs_run": self.epochs_run, "seconds": self.seconds}
        # Only a retrained run records its attempts; a single run's summary has no such keys.
        if len(self.attempt_ratios) > 1:
            summary["attempt_ratios"], summary["kept_seed"] = self.attempt_ratios, self.seed
        return summary


def copy_last_mse(sequences: np.ndarray) -> float:
    """MSE of predicting each frame t >= 1 by frame t - 1 (the baseline every predictor must beat)."""
    return float(np.mean((sequences[:, 1:] - sequences[:, :-1]) ** 2))


@torch.no_grad()
def validation_mse(model: PredNet, sequences: np.ndarray, device: str = "cpu", batch: int = 16,
                   conditions: np.ndarray | None = None) -> float:
    """Pixel MSE of the model's predictions of frames t >= 1 (an action-conditional model: each
    sequence under its row of ``conditions``)."""
    model.eval()
    total, count = 0.0, 0
    for i in range(0, len(sequences), batch):
        frames = torch.from_numpy(sequences[i : i + batch]).to(device)
        actions = None if conditions is None else torch.from_numpy(conditions[i : i + batch]).to(device)
        predictions, _ = model(frames, actions=actions)
        total += float(((predictions[:, 1:] - frames[:, 1:]) ** 2).sum())
        count += frames[:, 1:].numel()
    return total / count


def data_fingerprint(sequences: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(sequences).tobytes()).hexdigest()[:16]


def _draw_batch(train: np.ndarray, config: TrainConfig, iteration: int, rng: np.random.Generator,
                conditions: np.ndarray | None = None):
    """``batch_size`` random windows, cut to this iteration's length at random offsets; with
    ``conditions`` (one row per window of ``train``), the windows and their rows."""
    picks = rng.integers(0, len(train), config.batch_size)
    if not config.window_lengths:
        windows = train[picks]
    else:
        length = config.window_lengths[iteration % len(config.window_lengths)]
        offsets = rng.integers(0, train.shape[1] - length + 1, config.batch_size)
        windows = np.stack([train[p, o : o + length] for p, o in zip(picks, offsets)])
    return windows if conditions is None else (windows, conditions[picks])


def training_metadata(predictor: str, config: TrainConfig, train: np.ndarray, val: np.ndarray,
                      human_arm: str) -> dict:
    """What a checkpoint's sidecar records about how it was trained, and on what."""
    return {
        "predictor": predictor, "train": json.loads(json.dumps(asdict(config))),
        "training_data": {"train_fingerprint": data_fingerprint(train), "val_fingerprint": data_fingerprint(val),
                          "train_windows": int(len(train)), "val_windows": int(len(val)),
                          "window_length": int(train.shape[1]), "human_arm": human_arm},
    }


#: Settings that do not change what a training run computes, so a checkpoint trained with other
#: values of them is still the one asked for.
_RUNTIME_ONLY = ("device",)
_RETRAIN_KEYS = ("retrain_above_ratio", "retrains")


def checkpoint_mismatch(checkpoint: Path, model_config: PredNetConfig, config: TrainConfig, train: np.ndarray,
                        val: np.ndarray, human_arm: str) -> str | None:
    """Why the checkpoint at ``checkpoint`` is not what training ``model_config`` with ``config`` on
    ``train`` / ``val`` would give (None: it is): a checkpoint that fails to load, another
    architecture, another schedule or other training data."""
    from lfp_baxter.lfp.prednet import CheckpointError, load_checkpoint

    try:
        _, sidecar = load_checkpoint(checkpoint, expect=model_config)
    except CheckpointError as error:
        return str(error)
    found = sidecar.get("metadata", {})
    if "metrics" not in found:
        return "its sidecar records no validation metrics"
    if found.get("predictor") != predictor_of(checkpoint):
        return f"it was trained as {found.get('predictor')!r}"
    wanted = training_metadata(predictor_of(checkpoint), config, train, val, human_arm)
    old_schedule = {k: v for k, v in found.get("train", {}).items() if k not in _RUNTIME_ONLY}
    new_schedule = {k: v for k, v in wanted["train"].items() if k not in _RUNTIME_ONLY}
    if not any(old_schedule.get(k) for k in _RETRAIN_KEYS) and (
            config.retrain_above_ratio == 0 or found["metrics"].get("ratio", math.inf) <= config.retrain_above_ratio):
        # Trained without retraining and ended where the asked-for retraining keeps the first run:
        # the same computation, whichever way its sidecar spells the (unused) settings.
        for k in _RETRAIN_KEYS:
            old_schedule.pop(k, None)
            new_schedule.pop(k, None)
    if old_schedule != new_schedule:
        changed = sorted(k for k in old_schedule.keys() | new_schedule.keys()
                         if old_schedule.get(k) != new_schedule.get(k))
        return "its schedule differs: " + ", ".join(
            f"{k} {old_schedule.get(k)!r} -> {new_schedule.get(k)!r}" for k in changed)
    old_data, new_data = found.get("training_data", {}), wanted["training_data"]
    if old_data != new_data:
        changed = sorted(k for k in old_data.keys() | new_data.keys() if old_data.get(k) != new_data.get(k))
        return "its training data differ: " + ", ".join(
            f"{k} {old_data.get(k)!r} -> {new_data.get(k)!r}" for k in changed)
    return None


def predictor_of(checkpoint: Path) -> str:
    return Path(checkpoint).name.removesuffix(".safetensors")


def train_predictor(predictor: str, train: np.ndarray, val: np.ndarray, model_config: PredNetConfig,
                    config: TrainConfig = TrainConfig(), checkpoint: Path | None = None,
                    progress: bool = True, human_arm: str = "keep",
                    after_epoch: Callable[[int, PredNet], None] | None = None,
                    conditions: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[PredNet, TrainResult]:
    """Train one PredNet on windows ``train`` (N, nt, C, H, W), select it on ``val``.

    ``conditions`` (an action-conditional model, lfp_baxter.lfp.experimental.action_conditional): the condition of each
    window of ``train`` and of ``val``, ``(N, action_channels)`` arrays.

    ``human_arm`` only labels the data in the checkpoint's sidecar (which frames ``train`` holds).
    ``after_epoch(epoch, model)`` is called after each epoch (learning curves; it must leave the
    model as it found it).
    """
    if train.ndim != 5 or val.ndim != 5 or train.shape[2:] != val.shape[2:]:
        raise ValueError(f"train and val must be (N, nt, C, H, W) of one image size, got {train.shape} {val.shape}")
    if max(config.window_lengths, default=2) > train.shape[1]:
        raise ValueError(f"window_lengths {config.window_lengths} ask for more than the {train.shape[1]} "
                         "frames of the training windows")
    if train.shape[2:] != (model_config.channels, model_config.height, model_config.width):
        raise ValueError(f"windows of {train.shape[2:]} do not fit a model of "
                         f"{(model_config.channels, model_config.height, model_config.width)}")
    if config.change_weight > 0 and any(model_config.layer_loss_weights[1:]):
        raise ValueError("change_weight weights layer 0's errors only; it needs layer_loss_weights (1, 0, ...), "
                         f"got {model_config.layer_loss_weights}")
    if (conditions is not None) != (model_config.action_channels > 0) or conditions is not None and (
            len(conditions[0]) != len(train) or len(conditions[1]) != len(val)):
        raise ValueError("an action-conditional model needs one condition per training and validation window, "
                         "any other model none")
    started = time.perf_counter()
    best: tuple[PredNet, TrainResult] | None = None
    ratios = []
    seeds = config.attempt_seeds()
    for attempt, seed in enumerate(seeds):
        name = predictor if attempt == 0 else f"{predictor} (again, seed {seed})"
        model, result = _train_run(name, train, val, model_config, config, seed, progress, after_epoch, conditions)
        ratios.append(result.ratio)
        if best is None or result.val_mse < best[1].val_mse:
            best = model, result
        if result.ratio <= config.retrain_above_ratio or attempt == len(seeds) - 1:
            break
        if progress:
            print(f"train {predictor}: ratio {result.ratio:.3f} is above {config.retrain_above_ratio:g}: "
                  f"training again from another initialisation (seed {seed + 1000})", file=sys.stderr, flush=True)
    model, result = best
    result.predictor, result.attempt_ratios = predictor, ratios
    result.seconds = time.perf_counter() - started
    if checkpoint is not None:
        save_checkpoint(checkpoint, model, {**training_metadata(predictor, config, train, val, human_arm),
                                            "metrics": result.summary()})
        write_loss_curve(result, Path(checkpoint).with_suffix(".loss.png"))
        write_json_atomic(Path(checkpoint).with_suffix(".history.json"),
                          {"train_loss": result.train_loss, "val_history": result.val_history, **result.summary()},
                          indent=None)
    return model, result


def _train_run(predictor: str, train: np.ndarray, val: np.ndarray, model_config: PredNetConfig,
               config: TrainConfig, seed: int, progress: bool, after_epoch, conditions) -> tuple[PredNet, TrainResult]:
    """One training run of ``config``'s schedule from the initialisation ``seed`` gives."""
    started = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    device = config.device
    model = PredNet(model_config).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    drop_epoch = int(config.max_epochs * config.drop_at_fraction)
    iterations = config.samples_per_epoch // config.batch_size
    time_weights = {n: config.time_loss_weights(n).to(device) for n in {train.shape[1], *config.window_lengths}}
    result = TrainResult(predictor, math.inf, copy_last_mse(val), 0, 0, 0.0, seed=seed)
    best_state = None
    bar = tqdm(range(config.max_epochs), desc=f"train {predictor}", disable=not progress, unit="epoch")
    for epoch in bar:
        if epoch == drop_epoch:
            for group in optimiser.param_groups:
                group["lr"] = config.learning_rate_after_drop
        model.train()
        losses = []
        for iteration in range(iterations):
            if conditions is None:
                batch, actions = torch.from_numpy(_draw_batch(train, config, iteration, rng)).to(device), None
            else:
                batch, actions = (torch.from_numpy(x).to(device)
                                  for x in _draw_batch(train, config, iteration, rng, conditions[0]))
            predictions, errors = model(batch, actions=actions)
            if config.change_weight > 0:
                loss = change_weighted_loss(batch, predictions, time_weights[batch.shape[1]], config.change_weight)
            else:
                loss = prednet_loss(errors, model_config.layer_loss_weights, time_weights[batch.shape[1]])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(loss.item())
        result.train_loss.append(float(np.mean(losses)))
        val_mse = validation_mse(model, val, device, conditions=None if conditions is None else conditions[1])
        result.val_history.append(val_mse)
        result.epochs_run = epoch + 1
        if val_mse < result.val_mse:
            result.val_mse, result.best_epoch = val_mse, epoch
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        bar.set_postfix(loss=f"{result.train_loss[-1]:.4f}", val=f"{val_mse:.5f}",
                        ratio=f"{result.val_mse / max(result.copy_last_mse, 1e-12):.2f}")
        if after_epoch is not None:
            after_epoch(epoch, model)
        if epoch - result.best_epoch >= config.patience_epochs:
            break
    bar.close()
    model.load_state_dict(best_state)
    model.eval()
    result.seconds = time.perf_counter() - started
    return model, result


def write_loss_curve(result: TrainResult, path: Path, size=(360, 640)) -> None:
    """A small PNG of training loss and validation MSE per epoch (log scale), drawn with OpenCV."""
    h, w = size
    image = np.full((h, w, 3), 255, np.uint8)
    margin = 40
    series = [(np.array(result.train_loss), (200, 80, 30), "train loss"),
              (np.array(result.val_history), (30, 30, 200), "val MSE"),
              (np.full(len(result.val_history), result.copy_last_mse), (120, 120, 120), "copy-last MSE")]
    values = np.concatenate([s[0] for s in series])
    values = values[np.isfinite(values) & (values > 0)]
    if len(values) == 0:
        return
    low, high = np.log10(values.min()), np.log10(values.max()) + 1e-9
    n = max(len(result.train_loss), 2)
    for data, colour, label in series:
        points = [(int(margin + (w - 2 * margin) * i / (n - 1)),
                   int(h - margin - (h - 2 * margin) * (np.log10(v) - low) / (high - low)))
                  for i, v in enumerate(data) if v > 0]
        if len(points) > 1:
            cv2.polylines(image, [np.array(points, np.int32)], False, colour, 1, cv2.LINE_AA)
    cv2.rectangle(image, (margin, margin), (w - margin, h - margin), (0, 0, 0), 1)
    for k, (_, colour, label) in enumerate(series):
        cv2.putText(image, label, (margin + 8 + 150 * k, margin - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1)
    cv2.putText(image, f"{result.predictor}: best val {result.val_mse:.5f} = {result.ratio:.2f} x copy-last "
                f"(epoch {result.best_epoch})", (margin, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"could not encode {path} as PNG")
    write_bytes_atomic(path, encoded.tobytes())
