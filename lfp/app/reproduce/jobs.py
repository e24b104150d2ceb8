"""The worker processes of a reproduction (:mod:`lfp_baxter.lfp.runtime.job_graph`): a training per predictor
(:func:`lfp_baxter.lfp.training.models_folder.train_worker`) and an ``lfp evaluate`` per task, mode and metric, each
evaluation as soon as the networks it needs are trained; and what their files add up to."""

from __future__ import annotations

import json
import time
from pathlib import Path

from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.prednet import read_sidecar
from lfp_baxter.lfp.app.reproduce.config import Recipe, ReproduceConfig
from lfp_baxter.lfp.tasks.catalogue import get_task
from lfp_baxter.lfp.training.models_folder import TrainRequest, worker_payload
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult
from lfp_baxter.lfp.runtime.job_graph import Job, call_command, lfp_command, run_jobs

__all__ = ["evaluate_jobs", "evaluation_dir", "evaluation_runs", "fleet_note", "fleet_report",
           "train_and_evaluate_stage", "train_jobs", "training_cost", "training_request"]


def training_request(data: Path, models: Path, config: ReproduceConfig, predictor: str) -> TrainRequest:
    """What ``predictor``'s training worker trains: its recipe, with this run's seed and device."""
    recipe = config.recipes[predictor]
    references = {get_task(t).name: t for t in config.tasks}
    task = {"tasks": (references[predictor],)} if predictor in references else {}  # an expert's own task
    return TrainRequest(data=data, out=models, model=recipe.model, schedule=config.schedule(predictor),
                        predictors=(predictor,), window=recipe.window, human_arm=config.human_arm, **task)


def train_jobs(data: Path, models: Path, config: ReproduceConfig) -> list[Job]:
    """One worker per predictor, each :func:`lfp_baxter.lfp.training.models_folder.train_worker` of its request."""
    return [Job(f"train {name}", call_command("lfp_baxter.lfp.training.models_folder:train_worker",
                                              worker_payload(training_request(data, models, config, name),
                                                             config.threads_per_job)),
                models / f"{name}.log")
            for name in config.predictors]


def training_cost(recipe: Recipe) -> float:
    """Roughly proportional to a recipe's training time: frames through the network, times its width."""
    s = recipe.schedule
    return s.max_epochs * s.samples_per_epoch * recipe.window * sum(recipe.model.r_stack_sizes)


def evaluation_dir(out: Path, metric: str) -> Path:
    return out / "evaluation" / metric


def _recording_part(parts: Path | None, name: str) -> list[str]:
    return [] if parts is None else ["--record", str(parts / f"{name}.rrd")]


def evaluation_runs(config: ReproduceConfig) -> list[tuple[str, int]]:
    """(metric, starts per task) of every evaluation: the default metric first."""
    return [(config.metric, config.starts_per_task)] + [(m, config.compare_starts_per_task)
                                                        for m in config.compare_metrics]


def evaluate_jobs(models: Path, out: Path, config: ReproduceConfig, parts: Path | None) -> list[Job]:
    jobs = []
    robots = config.evaluation_robots
    drivers = [part for spec in robots for part in ("--driver", spec)]
    for metric, starts in evaluation_runs(config):
        for reference in config.tasks:
            task = get_task(reference).name
            for mode in ("sequence", "single"):
                folder = evaluation_dir(out, metric) / f"{task}-{mode}"
                # A fleet's robots serve one evaluation at a time (a robot runs one start at a
                # time): each evaluation waits for the one before it, and spreads over them all.
                previous = (jobs[-1].label,) if len(robots) > 1 and jobs else ()
                jobs.append(Job(f"evaluate {task} {mode} ({metric})",
                                lfp_command("evaluate", "--models", str(models), "--out", str(folder), "--task", reference,
                                            "--mode", mode, *config.policy(metric).arguments(), *drivers,
                                            "--sample", str(starts), "--max-steps", str(config.max_steps),
                                            "--threads", str(config.threads_per_job), "--device", config.device,
                                            *_recording_part(parts, f"evaluate-{metric}-{task}-{mode}")),
                                folder / "evaluate.log",
                                needs=(f"train {task}", *(f"train {a.value}" for a in ACTIONS), *previous)))
    return jobs


def fleet_report(out: Path, config: ReproduceConfig) -> list[dict] | None:
    """A fleet's robots over every evaluation (their ``summary.json``): the starts each ran, and
    in which evaluation and why any left the fleet. None for one robot."""
    if len(config.evaluation_robots) == 1:
        return None
    robots: dict[str, dict] = {}
    for metric, _ in evaluation_runs(config):
        for path in sorted(evaluation_dir(out, metric).glob("*/summary.json")):
            for robot in json.loads(path.read_text()).get("robots", []):
                entry = robots.setdefault(robot["name"], {"name": robot["name"], "starts": 0, "dropped": []})
                entry["starts"] += robot["starts"]
                if robot["dropped"]:
                    entry["dropped"].append(f"evaluate {path.parent.name} ({metric}): {robot['dropped']}")
    return list(robots.values())


def fleet_note(robots: list[dict]) -> str:
    ran = ", ".join(f"`{r['name']}` {r['starts']}" for r in robots)
    note = f"The evaluations spread over {len(robots)} robots (starts run: {ran})."
    for robot in robots:
        for why in robot["dropped"]:
            note += f" `{robot['name']}` left the fleet in {why}; its unfinished starts ran on the others."
    return note


def train_and_evaluate_stage(data: Path, models: Path, out: Path, config: ReproduceConfig,
                             parts: Path | None = None, executor: str = "local"
                             ) -> tuple[dict[str, dict], dict[str, list[TrajectoryResult]], dict[str, float]]:
    """Train the six predictors and evaluate both tasks in both modes under every metric, as
    worker processes (or Ray tasks: ``executor``, :func:`lfp_baxter.lfp.runtime.job_graph.run_jobs`): a task's
    evaluations start as soon as its expert and the four action predictors are trained, while the
    other expert may still train. Returns the predictors' training summaries, the trajectories by
    metric, and the stages' wall times (they overlap)."""
    started = time.perf_counter()
    finished: dict[str, float] = {}
    begun: dict[str, float] = {}
    # An evaluation's log from an earlier run is resumed only where its spec (the models' and the
    # task's fingerprints, the options) is this run's (lfp/evaluation/resume.py); any other starts afresh.
    train, evaluate = train_jobs(data, models, config), evaluate_jobs(models, out, config, parts)

    def on_start(job: Job) -> None:
        begun[job.label] = time.perf_counter() - started

    def on_done(job: Job) -> None:
        finished[job.label] = time.perf_counter() - started

    # The longest first: the experts (the pushpull expert trains longest), then the action
    # predictors; evaluations as their networks become ready.
    order = sorted(train, key=lambda j: -training_cost(config.recipes[j.label.split()[-1]]))
    run_jobs([*order, *evaluate], config.jobs, config.threads_per_job, on_start=on_start, on_done=on_done,
             executor=executor)
    predictors = {name: read_sidecar(models / f"{name}.safetensors")["metadata"]["metrics"] for name in config.predictors}
    results = {}
    for metric, _ in evaluation_runs(config):
        lines = []
        for path in sorted(evaluation_dir(out, metric).glob("*/trajectories-*.jsonl")):
            lines += [TrajectoryResult.from_dict(json.loads(line)) for line in path.read_text().splitlines()]
        results[metric] = lines
    train_end = max(finished[j.label] for j in train)
    evaluate_start = min(begun[j.label] for j in evaluate)
    timing = {"train": round(train_end, 1), "evaluate": round(time.perf_counter() - started - evaluate_start, 1),
              "train_and_evaluate": round(time.perf_counter() - started, 1)}
    return predictors, results, timing

