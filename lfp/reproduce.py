"""``lfp reproduce``: the paper's whole experiment from a fresh checkout, in one command.

Stages, each timed: collect the demonstrations and primitive runs (episodes already complete are
kept), train the six predictors, evaluate both tasks in both modes through the driver (real arm
motion in the default sim), then draw and write the results (:mod:`lfp.report`).

Training and evaluation run as ``jobs`` worker processes side by side, each ``lfp train`` or
``lfp evaluate`` with one torch thread: on a 2-core CPU, two single-threaded PredNets train
faster together than one on two threads (the convolutions are too small to split well). Workers
write their own files (a checkpoint per predictor, a log per task and mode), so a stopped run
is resumed by running it again: finished checkpoints are kept, evaluations rerun whole.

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
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from lfp.evaluate import summarise
from lfp.grid import ACTIONS, GRID, Action
from lfp.policy import (
    METRICS,
    ActionPredictors,
    Decision,
    LfPPolicy,
    TrajectoryResult,
    choose_action,
    run_trajectory,
)
from lfp.prednet import PredNetConfig, StatefulPredictor, load_checkpoint
from lfp.report import (
    StripStep,
    metrics_document,
    prediction_strip,
    report_markdown,
    success_heatmap,
    write_atomically,
    write_png,
)
from lfp.sequences import PREDICTORS
from lfp.tasks import TASKS, all_episodes
from lfp.train import TrainConfig
from lfp.view import GridView

DEFAULT_METRIC = "mse-minus-change"
PAPER_METRIC = "mse"


@dataclass(frozen=True)
class ReproduceConfig:
    """Everything that decides a reproduction's figures (written into metrics.json)."""

    model: PredNetConfig
    schedule: TrainConfig
    window: int = 5  # nt of the training windows the paper cuts
    starts_per_task: int = 0  # 0: every start of the task
    max_steps: int = 50
    metric: str = DEFAULT_METRIC
    compare_metrics: tuple[str, ...] = (PAPER_METRIC,)  # also evaluated, reported beside
    compare_starts_per_task: int = 28  # the comparison runs on a spread sample (0: every start)
    driver: str = "sim"
    jobs: int = 2
    threads_per_job: int = 1
    device: str = "cpu"  # where the networks train and run (every published figure: the CPU)
    strip_starts: int = 2  # trajectories per task drawn as prediction strips

    def __post_init__(self) -> None:
        for name in (self.metric, *self.compare_metrics):
            if name not in METRICS:
                raise ValueError(f"unknown metric {name!r}; expected one of {sorted(METRICS)}")
        if self.jobs < 1 or self.threads_per_job < 1:
            raise ValueError("jobs and threads_per_job must be at least 1")

    def to_dict(self) -> dict:
        out = asdict(self)
        out["model"] = self.model.to_dict()
        return out


def _model(stack: tuple[int, ...], height: int = 36, width: int = 60) -> PredNetConfig:
    return PredNetConfig(channels=3, height=height, width=width, stack_sizes=stack, r_stack_sizes=stack)


#: The CPU default, chosen by measurement (docs/results/report.md): the paper's nt = 5 windows,
#: batch 4 and 64 samples per epoch, but 80 epochs instead of up to 500, so that six predictors
#: train in about 18 minutes on two cores. With so few epochs the KITTI drop halfway costs more
#: than it gives (the "right" predictor's ratio: 0.42 dropping at epoch 40, 0.23 at epoch 72).
FULL = ReproduceConfig(
    model=_model((3, 16, 32)),
    schedule=TrainConfig(max_epochs=80, patience_epochs=40, drop_at_fraction=0.9),
)

#: A smoke run of a few minutes (what CI runs): tiny networks, few epochs, a few starts.
QUICK = replace(
    FULL,
    model=_model((3, 4, 8)),
    schedule=TrainConfig(max_epochs=3, samples_per_epoch=16, patience_epochs=3),
    starts_per_task=4,
    compare_starts_per_task=3,
    max_steps=20,
    strip_starts=1,
)


@dataclass
class Stopwatch:
    timing_s: dict[str, float] = field(default_factory=dict)

    def run(self, stage: str, work, *args):
        started = time.perf_counter()
        result = work(*args)
        self.timing_s[stage] = round(time.perf_counter() - started, 1)
        return result


def _say(message: str) -> None:
    print(f"reproduce: {message}", file=sys.stderr, flush=True)


def _run_workers(commands: Sequence[tuple[str, list[str], Path]], jobs: int, threads: int) -> None:
    """Run ``(label, lfp arguments, log file)`` commands, ``jobs`` at a time; raise if any fails."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}

    def one(command):
        label, arguments, log = command
        log.parent.mkdir(parents=True, exist_ok=True)
        started = time.perf_counter()
        with open(log, "w") as f:
            code = subprocess.run([sys.executable, "-m", "lfp.cli", *arguments], stdout=f, stderr=subprocess.STDOUT,
                                  env=env, check=False).returncode
        lines = log.read_text().strip().splitlines()
        _say(f"{label}: {'done' if code == 0 else f'FAILED (exit {code})'} in {time.perf_counter() - started:.0f} s"
             f"{': ' + lines[-1] if lines else ''}")
        return label, code, log

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        failed = [(label, log) for label, code, log in pool.map(one, commands) if code != 0]
    if failed:
        raise RuntimeError("; ".join(f"{label} failed, see {log}" for label, log in failed))


def collect_stage(data: Path, driver_name: str, record: Path | None = None) -> None:
    from drivers.registry import open_driver  # the driver is chosen here, at start-up
    from lfp.collect import collect
    from lfp.episodes import EpisodeStore
    from lfp.recording import LoopRecorder

    with LoopRecorder.optional(record, f"lfp reproduce: collect into {data}") as recorder, \
            open_driver(driver_name) as driver:
        if recorder is not None:
            recorder.attach(driver)
        report = collect(driver, EpisodeStore(data), list(all_episodes()), progress=False, recorder=recorder)
    _say(f"collect: {len(report.recorded)} episodes recorded, {len(report.skipped)} already complete")


def train_stage(data: Path, models: Path, config: ReproduceConfig) -> dict[str, dict]:
    m, s = config.model, config.schedule
    common = ["--data", str(data), "--out", str(models), "--height", str(m.height), "--width", str(m.width),
              "--stack", ",".join(map(str, m.stack_sizes)), "--window", str(config.window),
              "--window-lengths", ",".join(map(str, s.window_lengths)) or "none",
              "--epochs", str(s.max_epochs), "--samples-per-epoch", str(s.samples_per_epoch),
              "--patience", str(s.patience_epochs), "--drop-at", str(s.drop_at_fraction), "--seed", str(s.seed),
              "--threads", str(config.threads_per_job),
              "--device", config.device, "--no-progress"]
    _run_workers([(f"train {name}", ["train", "--predictors", name, *common], models / f"{name}.log")
                  for name in PREDICTORS], config.jobs, config.threads_per_job)
    return {name: load_checkpoint(models / f"{name}.safetensors", expect=m)[1]["metadata"]["metrics"]
            for name in PREDICTORS}


def _evaluation_dir(out: Path, metric: str) -> Path:
    return out / "evaluation" / metric


def _recording_part(parts: Path | None, name: str) -> list[str]:
    return [] if parts is None else ["--record", str(parts / f"{name}.rrd")]


def merge_recordings(parts: Sequence[Path], target: Path) -> None:
    """Merge ``.rrd`` files into ``target`` (one recording each; Rerun's own ``rrd merge``),
    written beside it and moved into place."""
    partial = target.with_name(target.name + ".partial")
    result = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", *map(str, parts), "-o", str(partial)],
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"merging the recordings into {target} failed: {result.stderr.strip()[-500:]}")
    os.replace(partial, target)


def evaluate_stage(models: Path, out: Path, config: ReproduceConfig,
                   parts: Path | None = None) -> dict[str, list[TrajectoryResult]]:
    commands = []
    runs = [(config.metric, config.starts_per_task)] + [(m, config.compare_starts_per_task)
                                                        for m in config.compare_metrics]
    for metric, starts in runs:
        for task in sorted(TASKS, key=lambda t: len(TASKS[t].starts)):  # pushpull first: it fails longest
            for mode in ("sequence", "single"):
                folder = _evaluation_dir(out, metric) / f"{task}-{mode}"
                commands.append((f"evaluate {task} {mode} ({metric})",
                                 ["evaluate", "--models", str(models), "--out", str(folder), "--task", task,
                                  "--mode", mode, "--metric", metric, "--driver", config.driver,
                                  "--sample", str(starts), "--max-steps", str(config.max_steps),
                                  "--threads", str(config.threads_per_job), "--device", config.device,
                                  "--no-progress", *_recording_part(parts, f"evaluate-{metric}-{task}-{mode}")],
                                 folder / "evaluate.log"))
    _run_workers(commands, config.jobs, config.threads_per_job)
    results = {}
    for metric, _ in runs:
        lines = []
        for path in sorted(_evaluation_dir(out, metric).glob("*/trajectories-*.jsonl")):
            lines += [TrajectoryResult.from_dict(json.loads(line)) for line in path.read_text().splitlines()]
        results[metric] = lines
    return results


class _RecordingPolicy:
    """Passes decisions through from an :class:`LfPPolicy` and keeps them, for the strips."""

    def __init__(self, policy: LfPPolicy):
        self.policy, self.mode, self.metric = policy, policy.mode, policy.metric
        self.decisions: list[Decision] = []

    def reset(self) -> None:
        self.decisions.clear()
        self.policy.reset()

    def decide(self, image: np.ndarray) -> Decision:
        decision = self.policy.decide(image)
        self.decisions.append(decision)
        return decision


def strips_stage(models: Path, out: Path, config: ReproduceConfig) -> list[str]:
    """Rerun a few sequence-mode trajectories per task, recording what the policy saw and predicted."""
    from drivers.registry import open_driver

    torch.set_num_threads(config.threads_per_job)
    actions = ActionPredictors([load_checkpoint(models / f"{a.value}.safetensors", expect=config.model)[0]
                                for a in ACTIONS])
    written = []
    with open_driver(config.driver) as driver:
        view = GridView.from_camera(driver.describe()["camera"], config.model.height, config.model.width)
        for name, task in TASKS.items():
            expert = load_checkpoint(models / f"{name}.safetensors", expect=config.model)[0]
            policy = _RecordingPolicy(LfPPolicy(expert, actions, view, mode="sequence", metric=config.metric))
            count = max(1, config.strip_starts)
            for start in task.starts[len(task.starts) // (2 * count)::max(1, len(task.starts) // count)][:count]:
                result = run_trajectory(driver, policy, task, start, max_steps=config.max_steps)
                states = [d.state_view for d in policy.decisions] + [view(driver.observe().image)]
                steps = [StripStep(d.state_view, d.expert_prediction,
                                   d.action_predictions[ACTIONS.index(Action.parse(d.action))], states[k + 1],
                                   Action.parse(d.action)) for k, d in enumerate(policy.decisions)]
                if not steps:
                    continue
                title = (f"{name} from {start}, sequence mode: {'success' if result.success else 'failure'} "
                         f"in {result.steps} steps (ground truth {result.ground_truth_length})")
                path = f"strip-{name}-x{start.x}y{start.y}.png"
                write_png(out / path, prediction_strip(title, steps))
                written.append(path)
    return written


def _nearest(truths: torch.Tensor, prediction: torch.Tensor) -> int:
    return int(((truths - prediction) ** 2).mean(dim=(1, 2, 3)).argmin())


def prediction_check_stage(models: Path, config: ReproduceConfig) -> dict:
    """How good each prediction is on its own, from every start, against the simulator's true images.

    Per task: the share of starts whose single-image expert prediction P lies nearest (MSE) the
    true image after the expert's action, among the four actions' true outcomes; the share of
    action predictions Q(a) nearest their own action's true outcome; and, per metric, the share
    of starts where comparing P with the Q(a) picks the expert's action. It tells a failure of
    the expert, of the action predictors and of the comparison apart.
    """
    from drivers.registry import open_driver

    torch.set_num_threads(config.threads_per_job)
    with open_driver(config.driver) as driver:
        view = GridView.from_camera(driver.describe()["camera"], config.model.height, config.model.width)
        images = {}
        for cell in GRID.cells():
            driver.reset_puck(cell)
            images[cell] = torch.from_numpy(view(driver.observe().image))
    actions = ActionPredictors([load_checkpoint(models / f"{a.value}.safetensors", expect=config.model)[0]
                                for a in ACTIONS])
    check = {}
    for name, task in TASKS.items():
        expert = StatefulPredictor(load_checkpoint(models / f"{name}.safetensors", expect=config.model)[0])
        expert_hits, action_hits = 0, 0
        chosen_right = dict.fromkeys(METRICS, 0)
        with torch.inference_mode():
            for start in task.starts:
                state = images[start]
                expert_prediction, action_predictions = expert.predict_single(state), actions.predict(state)
                truths = torch.stack([images[GRID.step(start, a)[0]] for a in ACTIONS])
                expert_action = task.expert_action(start)
                expert_hits += ACTIONS[_nearest(truths, expert_prediction)] == expert_action
                action_hits += sum(_nearest(truths, action_predictions[k]) == k for k in range(len(ACTIONS)))
                for metric, score in METRICS.items():
                    chosen = choose_action(score(expert_prediction, action_predictions, state).tolist())
                    chosen_right[metric] += chosen == expert_action
        n = len(task.starts)
        check[name] = {"expert_nearest_true_outcome": expert_hits / n,
                       "actions_nearest_own_outcome": action_hits / (len(ACTIONS) * n),
                       "first_action_correct": {m: hits / n for m, hits in chosen_right.items()}}
    return check


def reproduce(out: Path, config: ReproduceConfig, data: Path | None = None, command: str = "lfp reproduce",
              record: Path | None = None) -> dict:
    """Run the whole experiment into ``out``; return the metrics document also written to metrics.json.

    ``record``: also write a Rerun recording of the collection and of every evaluation run there.
    """
    out = Path(out)
    data = Path(data) if data is not None else out / "data"
    models = out / "models"
    parts = None
    if record is not None:
        from drivers.recording import check_recording_path

        record = check_recording_path(record)  # before any work: a bad path fails now
        parts = out / "recordings"
        shutil.rmtree(parts, ignore_errors=True)  # parts of an earlier run would be merged too
        parts.mkdir(parents=True)
    out.mkdir(parents=True, exist_ok=True)
    clock = Stopwatch()
    started = time.perf_counter()
    clock.run("collect", collect_stage, data, config.driver, None if parts is None else parts / "collect.rrd")
    predictors = clock.run("train", train_stage, data, models, config)
    results = clock.run("evaluate", evaluate_stage, models, out, config, parts)
    if parts is not None:
        clock.run("merge_recordings", merge_recordings, sorted(parts.glob("*.rrd")), record)
    strips = clock.run("strips", strips_stage, models, out, config)
    check = clock.run("prediction_check", prediction_check_stage, models, config)
    clock.timing_s["total"] = round(time.perf_counter() - started, 1)

    summaries = {metric: summarise(rs) for metric, rs in results.items()}
    metrics = metrics_document(summaries[config.metric], predictors, clock.timing_s,
                               {**config.to_dict(), "torch_threads_per_job": config.threads_per_job,
                                "cpu_count": os.cpu_count(), "torch": torch.__version__})
    comparison = {m: metrics_document(summaries[m], predictors, {}, {})["tasks"] for m in config.compare_metrics}
    metrics["metric_comparison"] = comparison
    metrics["prediction_check"] = check
    heatmaps = []
    for task in TASKS:
        for mode in ("sequence", "single"):
            path = f"heatmap-{task}-{mode}.png"
            write_png(out / path, success_heatmap(task, [r for r in results[config.metric] if r.mode == mode]))
            heatmaps.append(path)
    write_atomically(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    images = {"Success by start cell (label: extra steps; x: failed)": heatmaps,
              "Predicted vs actual images along a trajectory": strips,
              "Loss curves": [os.path.relpath(models / f"{n}.loss.png", out) for n in PREDICTORS]}
    notes = [f"The `{m}` comparison ran on {config.compare_starts_per_task or 'all'} evenly spread starts per "
             "task, the same networks and driver." for m in config.compare_metrics]
    write_atomically(out / "report.md", report_markdown(metrics, images, command, comparison, notes, check))
    return metrics
