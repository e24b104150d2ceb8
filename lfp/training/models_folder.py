"""Training the networks of a models folder from a data folder: what ``lfp train`` does, and what
every training worker of ``lfp reproduce`` runs.

A :class:`TrainRequest` says which predictors to train (the tasks' experts and the four action
predictors; the action-conditional network is the experiment's,
:func:`lfp_baxter.lfp.experimental.action_conditional.train_with_conditional`), how they are
built and trained, and on which frames. :func:`train_models` checks that every episode they need
is recorded, maps every view into the data folder's room (``room.npz``, kept with the models),
then trains each predictor, keeping a checkpoint that already fits what is asked (architecture,
schedule, seed, training data) unless ``force``; ``training.json`` gains each predictor's
figures. :func:`train_worker` runs one request in a worker process (:mod:`lfp_baxter.lfp.runtime.job_graph`).
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from lfp_baxter.core.atomic_files import write_json_atomic
from lfp_baxter.lfp.datasets.episodes import EpisodeStore
from lfp_baxter.lfp.observation.room_light import DEFAULT_NORMALISATION
from lfp_baxter.lfp.prednet import PredNetConfig, read_sidecar
from lfp_baxter.lfp.tasks.catalogue import PAPER_TASKS, get_task
from lfp_baxter.lfp.training.predictor import TrainConfig, checkpoint_mismatch, train_predictor
from lfp_baxter.lfp.training.sequences import (PRODUCT_HUMAN_ARM, build_sequences, is_expert, load_views,
                                               predictor_episodes, predictors_for, training_room)

__all__ = ["TrainRequest", "merge_training_summary", "train_models", "train_worker", "worker_payload"]


@dataclass(frozen=True)
class TrainRequest:
    """One ``lfp train``: from the episodes in ``data`` into the folder ``out``."""

    data: Path
    out: Path
    model: PredNetConfig
    schedule: TrainConfig
    predictors: tuple[str, ...] | None = None  # None: each task's expert, then the four action predictors
    tasks: tuple[str, ...] = PAPER_TASKS  # names or task files' paths (lfp_baxter.lfp.tasks.catalogue.get_task)
    window: int = 5  # frames per training window (nt)
    human_arm: str = PRODUCT_HUMAN_ARM  # the experts' training frames (lfp_baxter.lfp.training.sequences.HUMAN_ARM_OPTIONS)
    normalise: str = DEFAULT_NORMALISATION  # lfp_baxter.lfp.observation.room_light.NORMALISATIONS
    force: bool = False  # train even where a fitting checkpoint exists

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", Path(self.data))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        if self.predictors is not None:
            object.__setattr__(self, "predictors", tuple(self.predictors))

    def to_dict(self) -> dict:
        """JSON-ready (the worker's payload); inverse of :meth:`from_dict`."""
        return {"data": str(self.data), "out": str(self.out), "model": self.model.to_dict(),
                "schedule": json.loads(json.dumps(asdict(self.schedule))),
                "predictors": None if self.predictors is None else list(self.predictors), "tasks": list(self.tasks),
                "window": self.window, "human_arm": self.human_arm, "normalise": self.normalise, "force": self.force}

    @classmethod
    def from_dict(cls, data: dict) -> TrainRequest:
        return cls(**{**data, "model": PredNetConfig.from_dict(data["model"]),
                      "schedule": TrainConfig(**data["schedule"])})


def train_models(request: TrainRequest, progress: bool = True) -> dict:
    """Train (or keep) every predictor ``request`` names; returns their summaries (what this run
    added to ``training.json``). ValueError for an unknown predictor or missing episodes, before
    any training."""
    tasks = [get_task(t) for t in request.tasks]  # an expert named after a task file is then known
    predictors = predictors_for(tasks) if request.predictors is None else request.predictors
    for name in predictors:
        predictor_episodes(name, "train")  # unknown names fail here, before any work
    model, schedule, out = request.model, request.schedule, request.out
    store = EpisodeStore(request.data)
    needed = {s.name for p in predictors for split in ("train", "val") for s in predictor_episodes(p, split)}
    missing = sorted(n for n in needed if not store.complete(n))
    if missing:
        raise ValueError(f"{len(missing)} episodes missing from {request.data}: {', '.join(missing)} "
                         f"(record them with: lfp collect --out {request.data})")
    # Every view is mapped into one room's light (lfp/observation/room_light.py), which the models keep beside them.
    room = training_room(store, model.height, model.width, request.normalise)
    views = load_views(store, sorted(needed), model.height, model.width, room)
    out.mkdir(parents=True, exist_ok=True)
    if room is not None:
        room.save(out)
    summary = {}
    for name in predictors:
        human_arm = request.human_arm if is_expert(name) else "keep"
        train = build_sequences(views, name, "train", request.window, human_arm)
        # The policy sees arm-less images: an expert that trained on them is chosen on them too.
        val = build_sequences(views, name, "val", request.window, "keep" if human_arm == "keep" else "remove")
        checkpoint = out / f"{name}.safetensors"
        if checkpoint.exists() and not request.force:
            why = checkpoint_mismatch(checkpoint, model, schedule, train.sequences, val.sequences, human_arm)
            if why is None:
                summary[name] = read_sidecar(checkpoint)["metadata"]["metrics"]
                print(f"train {name}: kept the existing checkpoint (use --force to retrain)", flush=True)
                continue
            print(f"train {name}: training again: {why}", flush=True)
        _, result = train_predictor(name, train.sequences, val.sequences, model, schedule, checkpoint,
                                    progress=progress, human_arm=human_arm)
        summary[name] = result.summary()
        print(f"train {name}: val MSE {result.val_mse:.5f}, copy-last {result.copy_last_mse:.5f}, "
              f"ratio {result.ratio:.3f} (best epoch {result.best_epoch} of {result.epochs_run}, "
              f"{result.seconds:.0f} s)", flush=True)
    merge_training_summary(out / "training.json", summary)
    return summary


def merge_training_summary(path: Path, summary: dict) -> None:
    """Add this run's predictors to training.json (several ``lfp train`` may share one folder, at
    the same time: the read and the write are one step under a lock on the folder, so one
    worker's entry is never lost to another's)."""
    folder = os.open(Path(path).parent, os.O_RDONLY)
    try:
        fcntl.flock(folder, fcntl.LOCK_EX)
        try:
            merged = json.loads(path.read_text())
        except (OSError, ValueError):
            merged = {}
        merged.update(summary)
        write_json_atomic(path, merged)
    finally:
        os.close(folder)  # and the lock with it


def worker_payload(request: TrainRequest, threads: int, progress: bool = True) -> str:
    """The argument of :func:`train_worker` that runs ``request`` on ``threads`` torch threads."""
    return json.dumps({"request": request.to_dict(), "threads": threads, "progress": progress})


def train_worker(payload: str) -> int:
    """A worker process's training (``lfp_baxter.lfp.runtime.job_graph.call_command``): :func:`train_models` of the
    request in ``payload`` (:func:`worker_payload`); the exit status, 2 with the error on
    stderr as ``lfp train`` gives it."""
    given = json.loads(payload)
    torch.set_num_threads(given["threads"])
    try:
        train_models(TrainRequest.from_dict(given["request"]), progress=given["progress"])
    except (ValueError, KeyError) as error:
        print(f"lfp train: error: {error}", file=sys.stderr)
        return 2
    return 0
