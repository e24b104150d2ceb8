"""``lfp reproduce``: the paper's whole experiment from a fresh checkout, in one command.

Stages, each timed: collect the demonstrations and primitive runs (episodes already complete are
kept), train the six predictors, evaluate both tasks in both modes through the driver (real arm
motion in the default sim), then draw and write the results (:mod:`lfp_baxter.lfp.evaluation.report`). What is built,
trained and evaluated how is a recipe file (``lfp/data/recipes/full.toml``, ``lfp/data/recipes/quick.toml``:
:data:`FULL`, :data:`QUICK`; :mod:`lfp_baxter.lfp.app.reproduce.recipes`).

Training and evaluation run as ``jobs`` worker processes side by side (:mod:`lfp_baxter.lfp.app.reproduce.jobs`;
or as Ray tasks over a cluster's nodes, ``executor="ray"``: :mod:`lfp_baxter.lfp.runtime.executors.ray_jobs`),
each a training (:func:`lfp_baxter.lfp.training.models_folder.train_models`, what ``lfp train`` runs) or an
``lfp evaluate`` with one torch thread: on a 2-core CPU, two single-threaded PredNets train faster
together than one on two threads (the convolutions are too small to split well). A task's
evaluations start as soon as its expert and the action predictors are trained. Workers write
their own files (a checkpoint per predictor, a log per task and mode), so a stopped run is resumed
by running it again: checkpoints that match what is asked (architecture, schedule, seed, training
data) are kept, anything else is trained again; evaluations rerun whole. Every worker's progress
is shown on the terminal as it goes. With several evaluation drivers (``evaluation_drivers``:
``lfp reproduce --driver A --driver B``), each evaluation spreads its starts over those robots
(:mod:`lfp_baxter.lfp.runtime.fleet`), one evaluation at a time; the collection, the strips and the prediction check
stay on ``driver`` (the collection needs the sim's human).

With ``record``, the collection and every evaluation worker write a Rerun recording each
(``OUT/recordings/``), merged at the end into one file with one recording per run.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from lfp_baxter.core.atomic_files import atomic_path
from lfp_baxter.lfp.evaluation.evaluate import cell_mismatches, summarise
from lfp_baxter.lfp.evaluation.report import driver_modes, metrics_document, report_markdown, success_heatmap, write_atomically, write_png
from lfp_baxter.lfp.app.reproduce.config import DEFAULT_METRIC, PAPER_METRIC, Recipe, ReproduceConfig
from lfp_baxter.lfp.app.reproduce.jobs import (
    evaluate_jobs,
    evaluation_dir,
    evaluation_runs,
    fleet_note,
    fleet_report,
    train_and_evaluate_stage,
    train_jobs,
)
from lfp_baxter.lfp.app.reproduce.prediction_check import cell_images, prediction_check, prediction_check_stage
from lfp_baxter.lfp.app.reproduce.recipes import load_recipe
from lfp_baxter.lfp.app.reproduce.strips import strips_stage
from lfp_baxter.lfp.observation.room_light import room_method
from lfp_baxter.lfp.tasks.catalogue import PAPER_TASKS, all_episodes
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

if TYPE_CHECKING:
    from lfp_baxter.lfp.datasets.collect import Rooms

__all__ = ["DEFAULT_METRIC", "FULL", "PAPER_METRIC", "QUICK", "Recipe", "ReproduceConfig", "Stopwatch",
           "cell_images", "collect_stage", "evaluate_jobs", "evaluation_dir", "evaluation_runs", "fleet_report",
           "merge_recordings", "prediction_check", "prediction_check_stage", "reproduce", "seen_against_true",
           "strips_stage", "train_and_evaluate_stage", "train_jobs"]

#: The default (``lfp/data/recipes/full.toml``) and the smoke run of ``lfp reproduce --quick``
#: (``lfp/data/recipes/quick.toml``).
FULL = load_recipe("full")
QUICK = load_recipe("quick")

# The names bench/ablation.py imports.
_evaluate_jobs, _evaluation_dir, _evaluation_runs = evaluate_jobs, evaluation_dir, evaluation_runs


@dataclass
class Stopwatch:
    """Each stage's wall time, in seconds (metrics.json's ``timing_s``)."""

    timing_s: dict[str, float] = field(default_factory=dict)

    def run(self, stage: str, work, *args):
        started = time.perf_counter()
        result = work(*args)
        self.timing_s[stage] = round(time.perf_counter() - started, 1)
        return result


def _say(message: str) -> None:
    print(f"reproduce: {message}", file=sys.stderr, flush=True)


def collect_stage(data: Path, driver_name: str, record: Path | None = None, tasks: Sequence[str] = PAPER_TASKS,
                  rooms: Rooms | None = None) -> None:
    """Record every episode of ``tasks`` (and the primitive runs) not yet complete in ``data``."""
    from lfp_baxter.lfp.app.backends import open_driver  # the driver is chosen here, at start-up
    from lfp_baxter.lfp.datasets.collect import collect
    from lfp_baxter.lfp.datasets.episodes import EpisodeStore
    from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder

    _say(f"collect: recording the demonstrations and robot primitives into {data} (the robot model, camera "
         "calibration and retract points are prepared first; on a new machine that takes a minute or two)")
    with LoopRecorder.optional(record, f"lfp reproduce: collect into {data}") as recorder, \
            open_driver(driver_name) as driver:
        if recorder is not None:
            recorder.attach(driver)
        report = collect(driver, EpisodeStore(data), list(all_episodes(tasks)), progress=True, recorder=recorder,
                         rooms=rooms)
    in_rooms = f", each in a room of its own ({len(report.room_connect_s)} rooms)" if rooms is not None else ""
    _say(f"collect: {len(report.recorded)} episodes recorded{in_rooms}, {len(report.skipped)} already complete")


def merge_recordings(parts: Sequence[Path], target: Path) -> None:
    """Merge ``.rrd`` files into ``target`` (one recording each; Rerun's own ``rrd merge``),
    written beside it and moved into place."""
    with atomic_path(target) as partial:
        result = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", *map(str, parts), "-o", str(partial)],
                                capture_output=True, text=True, check=False)
        if result.returncode != 0:
            raise RuntimeError(f"merging the recordings into {target} failed: {result.stderr.strip()[-500:]}")
    # The empty probe ``check_recording_path`` wrote at the start (nothing else writes it here).
    target.with_name(target.name + ".partial").unlink(missing_ok=True)


def seen_against_true(results: Mapping[str, Sequence[TrajectoryResult]]) -> dict:
    """Every evaluation's cells the camera saw against the sim's true cells
    (:func:`lfp_baxter.lfp.evaluation.evaluate.cell_mismatches`), by metric and in all; expected: none differ."""
    by_metric = {metric: cell_mismatches(rs) for metric, rs in results.items()}
    compared = sum(m["compared"] for m in by_metric.values())
    return {"mismatches": sum(m["mismatches"] or 0 for m in by_metric.values()) if compared else None,
            "compared": compared, "by_metric": by_metric}


def reproduce(out: Path, config: ReproduceConfig, data: Path | None = None, command: str = "lfp reproduce",
              record: Path | None = None, rooms: Rooms | None = None, executor: str = "local") -> dict:
    """Run the whole experiment into ``out``; return the metrics document also written to metrics.json.

    ``executor``: where the trainings and evaluations run (:data:`lfp_baxter.lfp.runtime.job_graph.EXECUTORS`): worker
    processes here, or tasks of a Ray cluster.
    ``record``: also write a Rerun recording of the collection and of every evaluation run there.
    ``rooms``: the random rooms of ``config.room_seed`` (:class:`lfp_baxter.lfp.datasets.collect.Rooms`, which the
    composition root builds), each episode recorded in its own.
    """
    if (rooms is None) != (config.room_seed is None):
        raise ValueError("a reproduction in random rooms needs both config.room_seed and the rooms it draws")
    out = Path(out)
    data = Path(data) if data is not None else out / "data"
    models = out / "models"
    parts = None
    if record is not None and len(config.evaluation_robots) > 1:
        raise ValueError("a recording follows one robot; record with one evaluation driver")
    if record is not None:
        from lfp_baxter.core.recording import check_recording_path

        record = check_recording_path(record)  # before any work: a bad path fails now
        parts = out / "recordings"
        shutil.rmtree(parts, ignore_errors=True)  # parts of an earlier run would be merged too
        parts.mkdir(parents=True)
    out.mkdir(parents=True, exist_ok=True)
    clock = Stopwatch()
    started = time.perf_counter()
    clock.run("collect", collect_stage, data, config.driver, None if parts is None else parts / "collect.rrd",
              config.tasks, rooms)
    predictors, results, stage_times = train_and_evaluate_stage(data, models, out, config, parts, executor)
    clock.timing_s.update(stage_times)
    if parts is not None:
        clock.run("merge_recordings", merge_recordings, sorted(parts.glob("*.rrd")), record)
    _say("drawing prediction strips")
    strips, description = clock.run("strips", strips_stage, models, out, config)
    _say("checking each prediction against the simulator's true images")
    check = clock.run("prediction_check", prediction_check_stage, models, config)
    clock.timing_s["total"] = round(time.perf_counter() - started, 1)

    summaries = {metric: summarise(rs) for metric, rs in results.items()}
    metrics = metrics_document(summaries[config.metric], predictors, clock.timing_s,
                               {**config.to_dict(), "torch_threads_per_job": config.threads_per_job,
                                "cpu_count": os.cpu_count(), "torch": torch.__version__})
    comparison = {m: metrics_document(summaries[m], predictors, {}, {})["tasks"] for m in config.compare_metrics}
    metrics["metric_comparison"] = comparison
    metrics["prediction_check"] = check
    # How the evaluations ran: the recovery, and the robot's motion and images as its driver
    # describes them (the strips' driver; a fleet's robots are not opened here, so not told).
    one_robot = config.evaluation_robots == (config.driver,)
    metrics["run"] = {"recovery": config.recovery,
                      **(driver_modes(description) if one_robot else {"motion": None, "robot_images": None}),
                      "normalisation": room_method(models)}
    metrics["cells_seen_vs_true"] = seen_against_true(results)
    # A trajectory the robot could not finish failed; what went wrong is kept, by trajectory.
    metrics["errors"] = [{"metric": metric, "task": r.task, "mode": r.mode, "start": r.start.as_list(),
                          "steps": r.steps, "error": r.error}
                         for metric, rs in results.items() for r in rs if r.error is not None]
    robots = fleet_report(out, config)
    if robots is not None:  # the robots of a fleet, the starts each ran, and any that left it
        metrics["robots"] = robots
    heatmaps = []
    for task in (t.name for t in config.task_list):
        for mode in ("sequence", "single"):
            path = f"heatmap-{task}-{mode}.png"
            write_png(out / path, success_heatmap(task, [r for r in results[config.metric] if r.mode == mode]))
            heatmaps.append(path)
    write_atomically(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    images = {"Success by start cell (label: extra steps; x: failed)": heatmaps,
              "Predicted vs actual images along a trajectory": strips,
              "Loss curves": [os.path.relpath(models / f"{n}.loss.png", out) for n in config.predictors]}
    notes = [f"The `{m}` evaluation ran on {config.compare_starts_per_task or 'all'} "
             f"{'evenly spread ' if config.compare_starts_per_task else ''}starts per task, with the same networks "
             "and driver." for m in config.compare_metrics]
    if robots is not None:
        notes.append(fleet_note(robots))
    write_atomically(out / "report.md", report_markdown(metrics, images, command, comparison, notes, check))
    return metrics
