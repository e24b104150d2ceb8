"""``lfp train``: train the experts and action predictors on collected episodes
(:func:`lfp_baxter.lfp.training.models_folder.train_models`, which ``lfp reproduce``'s workers run too)."""

from __future__ import annotations

import argparse
from pathlib import Path

from lfp_baxter.core.output_folder import OutputLayout, check_output_folder, json_has_keys, mark_output_folder
from lfp_baxter.lfp.app.cli.common import TASK_HELP, add_threads_option, check_device, positive_int, tasks
from lfp_baxter.lfp.experimental.options import TRAIN_CHOICES, ExperimentalOptions
from lfp_baxter.lfp.observation.room_light import DEFAULT_NORMALISATION, ROOM_FILE
from lfp_baxter.lfp.training.sequences import PRODUCT_HUMAN_ARM

__all__ = ["add_parser", "model_config", "run", "train_request"]


#: ``--normalise``'s choices in the product (gain-offset: lfp_baxter.lfp.experimental.options).
NORMALISE_CHOICES = (DEFAULT_NORMALISATION, "none")


def add_parser(sub, experimental: bool = False) -> None:
    """``experimental``: the options only an ablation uses too (lfp_baxter.lfp.experimental.options)."""
    t = sub.add_parser("train", help="train the expert and action predictors on collected episodes")
    t.add_argument("--data", type=Path, required=True, help="folder written by lfp collect")
    t.add_argument("--out", type=Path, required=True, help="folder for checkpoints and loss curves")
    t.add_argument("--predictors", nargs="+", default=["all"],
                   help="experts (by task name) and actions: movetopos pushpull up down left right (default: the "
                        "expert of each --task and the four actions)"
                        + ("; or actions: one action-conditional network on every primitive run" if experimental
                           else ""))
    t.add_argument("--task", action="append", metavar="TASK", help="train this task's expert: " + TASK_HELP)
    t.add_argument("--height", type=positive_int, default=36, help="model image height (the grid's 9 rows)")
    t.add_argument("--width", type=positive_int, default=60, help="model image width (the grid's 15 columns)")
    t.add_argument("--stack", default="3,16,32", help="PredNet stack sizes, comma separated")
    t.add_argument("--window", type=positive_int, default=5, help="frames per training window (nt)")
    t.add_argument("--window-lengths", default="none",
                   help="train on sequences of these lengths in turn, cut from the windows (e.g. 2,3,5); "
                        "none: the whole windows (the paper)")
    t.add_argument("--epochs", type=positive_int, default=500)
    t.add_argument("--samples-per-epoch", type=positive_int, default=64)
    t.add_argument("--patience", type=positive_int, default=60, help="early stopping: epochs without improvement")
    t.add_argument("--learning-rate", type=float, default=1e-3,
                   help="Adam's learning rate (default 1e-3, the reference's); a tenth of it after the drop")
    t.add_argument("--drop-at", type=float, default=0.5,
                   help="fraction of the epochs after which the learning rate drops 1e-3 -> 1e-4 (KITTI: 0.5)")
    t.add_argument("--coordinates", action="store_true",
                   help="add x, y coordinate maps to every ConvLSTM input (CoordConv): position becomes learnable")
    if experimental:
        t.add_argument("--top-dilation", type=int, default=ExperimentalOptions.top_dilation,
                       help="dilation of the top layer's gate convolutions")
        t.add_argument("--human-arm", choices=TRAIN_CHOICES["human_arm"], default=ExperimentalOptions.human_arm,
                       help="the experts' training frames: keep (the paper's, arm in view), remove (the frames with "
                            f"the hand withdrawn, as the robot's images look), both (default: {PRODUCT_HUMAN_ARM}, "
                            "the product's)")
    t.add_argument("--first-step-weight", type=float, default=1.0,
                   help="loss weight of the first prediction (t = 1, the single-image read-out) against each "
                        "later one (default 1: uniform, the paper's)")
    t.add_argument("--change-weight", type=float, default=0.0,
                   help="extra loss weight of the pixels that changed since the previous frame (default 0: the "
                        "uniform L_0 loss of the reference PredNet)")
    t.add_argument("--retrain-above-ratio", type=float, default=0.0,
                   help="a predictor whose validation / copy-last ratio ends above this is trained again from "
                        "another initialisation (seed + 1000 k), up to --retrains times, the best kept (default 0: "
                        "never)")
    t.add_argument("--retrains", type=int, default=0, help="at most this many extra runs (--retrain-above-ratio)")
    t.add_argument("--normalise", choices=TRAIN_CHOICES["normalise"] if experimental else NORMALISE_CHOICES,
                   default=DEFAULT_NORMALISATION,
                   help="map every view into one room's light by the background of the room it was recorded in "
                        "(lfp/observation/room_light.py; the room is stored as OUT/room.npz): flat-field (default) "
                        "or none" + (" (here also: gain-offset)" if experimental else ""))
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N")
    add_threads_option(t)
    t.add_argument("--force", action="store_true", help="retrain even where a fitting checkpoint exists")
    t.add_argument("--no-progress", action="store_true", help="no progress bar (as -q)")
    t.set_defaults(func=run, experimental=experimental)


def _models_file(path: Path) -> bool:
    """Whether ``path`` is what lfp train writes, by its content: a checkpoint with its sidecar
    (``NAME.safetensors``, ``NAME.json``), what it writes beside one (``NAME.history.json``,
    ``NAME.loss.png``), the summary (``training.json``), the room (``room.npz``)."""
    if path.name == "training.json":
        return json_has_keys(path)
    if path.name == ROOM_FILE:
        return path.is_file() and path.read_bytes()[:2] == b"PK"  # an .npz is a zip
    stem = path.name.split(".", 1)[0]
    return json_has_keys(path.with_name(f"{stem}.json"), "metadata") and path.with_name(f"{stem}.safetensors").is_file()


TRAIN_OUTPUT = OutputLayout("lfp train", ("*.safetensors", "*.json", "*.png", ROOM_FILE), _models_file)


def run(args: argparse.Namespace) -> int:
    check_output_folder(args.out, TRAIN_OUTPUT)
    import torch

    from lfp_baxter.lfp.experimental.action_conditional import train_with_conditional
    from lfp_baxter.lfp.training.models_folder import train_models

    check_device(args.device)
    torch.set_num_threads(args.threads)
    request = train_request(args)
    # the action-conditional network only where the experimental entry offered it (its --predictors)
    train = train_with_conditional if args.experimental else train_models
    mark_output_folder(args.out, TRAIN_OUTPUT)
    train(request, progress=not args.no_progress)
    return 0


def train_request(args: argparse.Namespace):
    """The :class:`lfp_baxter.lfp.training.models_folder.TrainRequest` of ``lfp train``'s options; ValueError naming
    the option that is wrong."""
    from lfp_baxter.lfp.tasks.catalogue import task_reference
    from lfp_baxter.lfp.training.predictor import TrainConfig
    from lfp_baxter.lfp.training.models_folder import TrainRequest

    chosen = tasks(args.task)  # task files are read first: an expert named after one is then known
    model = model_config(args)
    schedule = TrainConfig(max_epochs=args.epochs, samples_per_epoch=args.samples_per_epoch,
                           patience_epochs=args.patience, seed=args.seed, device=args.device,
                           drop_at_fraction=args.drop_at, window_lengths=_window_lengths(args.window_lengths),
                           first_step_weight=args.first_step_weight, change_weight=args.change_weight,
                           learning_rate=args.learning_rate, learning_rate_after_drop=args.learning_rate / 10,
                           retrain_above_ratio=args.retrain_above_ratio, retrains=args.retrains)
    return TrainRequest(data=args.data, out=args.out, model=model, schedule=schedule,
                        predictors=None if args.predictors == ["all"] else tuple(args.predictors),
                        tasks=tuple(task_reference(t) for t in chosen), window=args.window,
                        human_arm=getattr(args, "human_arm", PRODUCT_HUMAN_ARM), normalise=args.normalise,
                        force=args.force)


def model_config(args: argparse.Namespace):
    """The PredNet ``--height``, ``--width``, ``--stack``, ``--coordinates`` and ``--top-dilation`` ask for."""
    from lfp_baxter.lfp.prednet import PredNetConfig

    try:
        stack = tuple(int(v) for v in args.stack.split(","))
    except ValueError:
        raise ValueError(f"--stack must be comma-separated integers, got {args.stack!r}") from None
    return PredNetConfig(channels=3, height=args.height, width=args.width, stack_sizes=stack, r_stack_sizes=stack,
                         coordinate_channels=args.coordinates,
                         top_dilation=getattr(args, "top_dilation", ExperimentalOptions.top_dilation))


def _window_lengths(text: str) -> tuple[int, ...]:
    if text in ("", "none"):
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--window-lengths must be comma-separated integers or 'none', got {text!r}") from None
