"""``lfp reproduce``: the paper's whole experiment from a fresh checkout, in one command.

Stages, each timed: collect the demonstrations and primitive runs (episodes already complete are
kept), train the six predictors, evaluate both tasks in both modes through the driver (real arm
motion in the default sim), then draw and write the results (:mod:`lfp.report`).

Training and evaluation run as ``jobs`` worker processes side by side (:mod:`lfp.workers`), each
``lfp train`` or ``lfp evaluate`` with one torch thread: on a 2-core CPU, two single-threaded
PredNets train faster together than one on two threads (the convolutions are too small to split
well). A task's evaluations start as soon as its expert and the action predictors are trained.
Workers write their own files (a checkpoint per predictor, a log per task and mode), so a
stopped run is resumed by running it again: checkpoints that match what is asked (architecture,
schedule, seed, training data) are kept, anything else is trained again; evaluations rerun whole.
Every worker's progress is shown on the terminal as it goes. With several evaluation drivers
(``evaluation_drivers``: ``lfp reproduce --driver A --driver B``), each evaluation spreads its
starts over those robots (:mod:`lfp.fleet`), one evaluation at a time; the collection, the
strips and the prediction check stay on ``driver`` (the collection needs the sim's human).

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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from core.atomic_files import atomic_path
from lfp.evaluate import cell_mismatches, summarise
from lfp.fleet import robot_names
from core.grid import ACTIONS, GRID, Action
from lfp.policy import METRICS, ActionPredictors, Decision, LfPPolicy, choose_action
from lfp.prednet import PredNetConfig, StatefulPredictor, load_checkpoint, read_sidecar
from lfp.report import (
    StripStep,
    driver_modes,
    metrics_document,
    prediction_strip,
    report_markdown,
    success_heatmap,
    write_atomically,
    write_png,
)
from lfp.recovery import check_recovery
from lfp.room import room_method
from lfp.sequences import HUMAN_ARM_OPTIONS, PREDICTORS, is_expert, predictors_for
from lfp.tasks import PAPER_TASKS, Task, all_episodes, get_task, task_reference
from lfp.train import TrainConfig
from lfp.trajectory import TrajectoryResult, run_trajectory
from lfp.view import GridView
from lfp.workers import Job, lfp_command, run_jobs

if TYPE_CHECKING:
    from lfp.collect import Rooms

DEFAULT_METRIC = "mse-minus-change"
PAPER_METRIC = "mse"


@dataclass(frozen=True)
class Recipe:
    """How one predictor is built and trained: its architecture, schedule and training windows."""

    model: PredNetConfig
    schedule: TrainConfig
    window: int = 5  # nt of the training windows (the paper's 5)

    def to_dict(self) -> dict:
        return {"model": self.model.to_dict(), "schedule": json.loads(json.dumps(asdict(self.schedule))),
                "window": self.window}

    def train_arguments(self) -> list[str]:
        """This recipe as ``lfp train`` options."""
        m, s = self.model, self.schedule
        return ["--height", str(m.height), "--width", str(m.width), "--stack", ",".join(map(str, m.stack_sizes)),
                *(["--coordinates"] if m.coordinate_channels else []), "--top-dilation", str(m.top_dilation),
                "--window", str(self.window), "--window-lengths", ",".join(map(str, s.window_lengths)) or "none",
                "--epochs", str(s.max_epochs), "--samples-per-epoch", str(s.samples_per_epoch),
                "--patience", str(s.patience_epochs), "--drop-at", str(s.drop_at_fraction),
                "--learning-rate", str(s.learning_rate),
                "--first-step-weight", str(s.first_step_weight), "--change-weight", str(s.change_weight),
                "--retrain-above-ratio", str(s.retrain_above_ratio), "--retrains", str(s.retrains)]


@dataclass(frozen=True)
class ReproduceConfig:
    """Everything that decides a reproduction's figures (written into metrics.json)."""

    recipes: Mapping[str, Recipe]  # one per predictor (the tasks' experts and the four actions)
    tasks: tuple[str, ...] = PAPER_TASKS  # names, or task files' paths (lfp.tasks.get_task)
    human_arm: str = "keep"  # the experts' training frames (lfp.sequences.HUMAN_ARM_OPTIONS)
    seed: int = 0  # of every predictor's training (the sim and the collection are deterministic)
    starts_per_task: int = 0  # 0: every start of the task
    max_steps: int = 50
    metric: str = DEFAULT_METRIC
    compare_metrics: tuple[str, ...] = (PAPER_METRIC,)  # also evaluated, reported beside
    # What the closed loop does when the puck is seen again in a cell (lfp.recovery): "untried"
    # helped wherever it triggered and never triggers for the committed predictors
    # (docs/results/beyond_the_paper.md); "none": Algorithm 1 as the paper has it.
    recovery: str = "untried"
    compare_starts_per_task: int = 0  # 0: every start
    driver: str = "sim"  # collects (the sim's human demonstrates), draws the strips, checks the predictions
    evaluation_drivers: tuple[str, ...] = ()  # the robots every evaluation spreads over (lfp.fleet); (): driver
    jobs: int = 2
    threads_per_job: int = 1
    device: str = "cpu"  # where the networks train and run (every published figure: the CPU)
    strip_starts: int = 2  # trajectories per task drawn as prediction strips
    # The demonstrations and primitives recorded each in a random room of its own, drawn from this
    # seed (lfp collect --randomise-rooms); None: all in the sim's one nominal room.
    room_seed: int | None = None

    def __post_init__(self) -> None:
        for name in (self.metric, *self.compare_metrics):
            if name not in METRICS:
                raise ValueError(f"unknown metric {name!r}; expected one of {sorted(METRICS)}")
        robot_names(self.evaluation_robots)  # a remote robot given twice fails now
        if self.recovery != "none":
            check_recovery(self.recovery)
        if self.jobs < 1 or self.threads_per_job < 1:
            raise ValueError("jobs and threads_per_job must be at least 1")
        if set(self.recipes) != set(self.predictors):
            raise ValueError(f"need a recipe for each predictor {list(self.predictors)}, got {sorted(self.recipes)}")
        if self.human_arm not in HUMAN_ARM_OPTIONS:
            raise ValueError(f"unknown human-arm option {self.human_arm!r}; expected one of {HUMAN_ARM_OPTIONS}")
        shapes = {(r.model.height, r.model.width) for r in self.recipes.values()}
        if len(shapes) != 1:
            raise ValueError(f"every predictor must see one view size, got {sorted(shapes)}")

    @property
    def task_list(self) -> list[Task]:
        return [get_task(t) for t in self.tasks]

    @property
    def predictors(self) -> tuple[str, ...]:
        """The tasks' experts, then the four action predictors."""
        return predictors_for(self.tasks)

    def with_tasks(self, tasks: Sequence[str | Task]) -> ReproduceConfig:
        """The run on other tasks (``lfp reproduce --task``): each expert trains with this run's
        expert recipe, the action predictors with theirs."""
        expert = next(r for name, r in self.recipes.items() if is_expert(name))
        found = [get_task(t) for t in tasks]
        if len({t.name for t in found}) != len(found):
            raise ValueError(f"a task is given twice: {[t.name for t in found]}")
        references = tuple(task_reference(t) for t in found)
        return replace(self, tasks=references, recipes={name: expert if is_expert(name) else self.recipes[name]
                                                        for name in predictors_for(references)})

    @property
    def evaluation_robots(self) -> tuple[str, ...]:
        """The driver specs the evaluations run on: several make a fleet."""
        return tuple(self.evaluation_drivers) or (self.driver,)

    @property
    def view_size(self) -> tuple[int, int]:
        return next(iter(self.recipes.values())).model.height, next(iter(self.recipes.values())).model.width

    def with_drivers(self, specs: Sequence[str]) -> ReproduceConfig:
        """The run on ``specs`` (``lfp reproduce --driver``): one drives every stage, as it always
        did; several make the evaluations' fleet, and the first simulation among them (else
        ``driver``) collects, draws the strips and checks the predictions."""
        specs = tuple(specs)
        if len(specs) <= 1:
            return replace(self, driver=specs[0]) if specs else self
        return replace(self, driver=next((s for s in specs if s.startswith("sim")), self.driver),
                       evaluation_drivers=specs)

    def with_seed(self, seed: int) -> ReproduceConfig:
        return replace(self, seed=seed)

    def with_schedule(self, **changes) -> ReproduceConfig:
        """Every predictor's schedule with ``changes`` (e.g. ``max_epochs``, ``device``)."""
        return replace(self, recipes={n: replace(r, schedule=replace(r.schedule, **changes))
                                      for n, r in self.recipes.items()})

    def schedule(self, predictor: str) -> TrainConfig:
        """The schedule ``predictor`` trains with: its recipe's, with this run's seed and device."""
        return replace(self.recipes[predictor].schedule, seed=self.seed, device=self.device)

    def to_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k != "recipes"}
        out["recipes"] = {name: recipe.to_dict() for name, recipe in self.recipes.items()}
        return out


def _model(stack: tuple[int, ...], height: int = 36, width: int = 60, **options) -> PredNetConfig:
    return PredNetConfig(channels=3, height=height, width=width, stack_sizes=stack, r_stack_sizes=stack, **options)


def _recipes(expert: Recipe, action: Recipe) -> dict[str, Recipe]:
    return {name: expert if is_expert(name) else action for name in PREDICTORS}


#: The default, chosen by measurement on a 2-core CPU (docs/results/findings.md, the ablation):
#:
#: * experts: the reference PredNet (3, 16, 32) at 36 x 60 with coordinate channels (position
#:   becomes learnable), trained on the paper's nt = 5 windows of the recorded demonstrations and
#:   of their copies with the hand withdrawn (``human_arm="both"``: the robot's images have no
#:   arm), the first prediction (the single-image read-out) weighted 4x, and the pixels that
#:   change weighted 10x (the puck's move, about 1% of the image, decides the loss); 60 epochs of
#:   the paper's 64 samples at a learning rate of 3e-3, dropping tenfold for the last 10%.
#: * action predictors: only ever asked for one step from one image, so they train on nt = 2
#:   windows (the prediction the policy uses, at 2/5 of the cost of nt = 5), with (3, 8, 16) (a
#:   quarter of the cost of (3, 16, 32)) at a learning rate of 3e-3 (the "down" predictor's
#:   ratio after 80 epochs: 0.061, against 0.515 at 1e-3).
#: * both: a predictor whose ratio ends above 0.2 (about twice what the others reach: 0.06-0.12
#:   over seeds 0-2) is trained again from another initialisation, twice at most, the best kept
#:   (seed 2's "right" stayed on a plateau until its last epochs, ratio 0.29).
_RETRAIN = {"retrain_above_ratio": 0.2, "retrains": 2}
EXPERT_RECIPE = Recipe(_model((3, 16, 32), coordinate_channels=True),
                       TrainConfig(max_epochs=60, patience_epochs=30, drop_at_fraction=0.9, first_step_weight=4.0,
                                   change_weight=10.0, learning_rate=3e-3, learning_rate_after_drop=3e-3 / 10,
                                   **_RETRAIN),
                       window=5)
ACTION_RECIPE = Recipe(_model((3, 8, 16)), TrainConfig(max_epochs=80, patience_epochs=40, drop_at_fraction=0.9,
                                                     learning_rate=3e-3, learning_rate_after_drop=3e-3 / 10,
                                                     **_RETRAIN), window=2)
FULL = ReproduceConfig(recipes=_recipes(EXPERT_RECIPE, ACTION_RECIPE), human_arm="both")

#: A smoke run of a few minutes (what CI runs): small networks trained briefly at a higher rate,
#: a few starts. Its action predictors still beat copying the last frame, and its movetopos
#: expert reaches the goal from the start nearest it: a broken pipeline would not.
QUICK = replace(
    FULL,
    recipes=_recipes(
        Recipe(replace(EXPERT_RECIPE.model, stack_sizes=(3, 8, 16), r_stack_sizes=(3, 8, 16)),
               replace(EXPERT_RECIPE.schedule, max_epochs=25, samples_per_epoch=32, patience_epochs=25,
                       learning_rate=5e-3, learning_rate_after_drop=5e-3 / 10, retrain_above_ratio=0.0, retrains=0),
               window=3),
        Recipe(ACTION_RECIPE.model, replace(ACTION_RECIPE.schedule, max_epochs=25, samples_per_epoch=32,
                                            patience_epochs=25, learning_rate=5e-3, learning_rate_after_drop=5e-3 / 10,
                                            retrain_above_ratio=0.0, retrains=0),
               window=2)),
    starts_per_task=3,
    compare_starts_per_task=2,
    max_steps=12,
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


def collect_stage(data: Path, driver_name: str, record: Path | None = None, tasks: Sequence[str] = PAPER_TASKS,
                  rooms: Rooms | None = None) -> None:
    from drivers.registry import open_driver  # the driver is chosen here, at start-up
    from lfp.collect import collect
    from lfp.episodes import EpisodeStore
    from lfp.recording import LoopRecorder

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


def _train_jobs(data: Path, models: Path, config: ReproduceConfig) -> list[Job]:
    jobs = []
    references = {get_task(t).name: t for t in config.tasks}
    for name in config.predictors:
        recipe = config.recipes[name]
        task = ["--task", references[name]] if name in references else []
        jobs.append(Job(f"train {name}",
                        lfp_command("train", "--data", str(data), "--out", str(models), "--predictors", name, *task,
                                    *recipe.train_arguments(), "--human-arm", config.human_arm,
                                    "--seed", str(config.seed), "--threads", str(config.threads_per_job),
                                    "--device", config.device),
                        models / f"{name}.log"))
    return jobs


def _training_cost(recipe: Recipe) -> float:
    """Roughly proportional to a recipe's training time: frames through the network, times its width."""
    s = recipe.schedule
    return s.max_epochs * s.samples_per_epoch * recipe.window * sum(recipe.model.r_stack_sizes)


def _evaluation_dir(out: Path, metric: str) -> Path:
    return out / "evaluation" / metric


def _recording_part(parts: Path | None, name: str) -> list[str]:
    return [] if parts is None else ["--record", str(parts / f"{name}.rrd")]


def _evaluation_runs(config: ReproduceConfig) -> list[tuple[str, int]]:
    """(metric, starts per task) of every evaluation: the default metric first."""
    return [(config.metric, config.starts_per_task)] + [(m, config.compare_starts_per_task)
                                                        for m in config.compare_metrics]


def _evaluate_jobs(models: Path, out: Path, config: ReproduceConfig, parts: Path | None) -> list[Job]:
    jobs = []
    robots = config.evaluation_robots
    drivers = [part for spec in robots for part in ("--driver", spec)]
    for metric, starts in _evaluation_runs(config):
        for reference in config.tasks:
            task = get_task(reference).name
            for mode in ("sequence", "single"):
                folder = _evaluation_dir(out, metric) / f"{task}-{mode}"
                # A fleet's robots serve one evaluation at a time (a robot runs one start at a
                # time): each evaluation waits for the one before it, and spreads over them all.
                previous = (jobs[-1].label,) if len(robots) > 1 and jobs else ()
                jobs.append(Job(f"evaluate {task} {mode} ({metric})",
                                lfp_command("evaluate", "--models", str(models), "--out", str(folder), "--task", reference,
                                            "--mode", mode, "--metric", metric, "--recovery", config.recovery,
                                            *drivers,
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
    for metric, _ in _evaluation_runs(config):
        for path in sorted(_evaluation_dir(out, metric).glob("*/summary.json")):
            for robot in json.loads(path.read_text()).get("robots", []):
                entry = robots.setdefault(robot["name"], {"name": robot["name"], "starts": 0, "dropped": []})
                entry["starts"] += robot["starts"]
                if robot["dropped"]:
                    entry["dropped"].append(f"evaluate {path.parent.name} ({metric}): {robot['dropped']}")
    return list(robots.values())


def _fleet_note(robots: list[dict]) -> str:
    ran = ", ".join(f"`{r['name']}` {r['starts']}" for r in robots)
    note = f"The evaluations spread over {len(robots)} robots (starts run: {ran})."
    for robot in robots:
        for why in robot["dropped"]:
            note += f" `{robot['name']}` left the fleet in {why}; its unfinished starts ran on the others."
    return note


def train_and_evaluate_stage(data: Path, models: Path, out: Path, config: ReproduceConfig,
                             parts: Path | None = None) -> tuple[dict[str, dict], dict[str, list[TrajectoryResult]],
                                                                 dict[str, float]]:
    """Train the six predictors and evaluate both tasks in both modes under every metric, as
    worker processes: a task's evaluations start as soon as its expert and the four action
    predictors are trained, while the other expert may still train. Returns the predictors'
    training summaries, the trajectories by metric, and the stages' wall times (they overlap)."""
    started = time.perf_counter()
    finished: dict[str, float] = {}
    begun: dict[str, float] = {}
    train, evaluate = _train_jobs(data, models, config), _evaluate_jobs(models, out, config, parts)
    for job in evaluate:  # an evaluation of this run must not be mistaken for an older one
        for stale in job.log.parent.glob("trajectories-*.jsonl"):
            stale.unlink()

    def on_start(job: Job) -> None:
        begun[job.label] = time.perf_counter() - started

    def on_done(job: Job) -> None:
        finished[job.label] = time.perf_counter() - started

    # The longest first: the experts (the pushpull expert trains longest), then the action
    # predictors; evaluations as their networks become ready.
    order = sorted(train, key=lambda j: -_training_cost(config.recipes[j.label.split()[-1]]))
    run_jobs([*order, *evaluate], config.jobs, config.threads_per_job, on_start=on_start, on_done=on_done)
    predictors = {name: read_sidecar(models / f"{name}.safetensors")["metadata"]["metrics"] for name in config.predictors}
    results = {}
    for metric, _ in _evaluation_runs(config):
        lines = []
        for path in sorted(_evaluation_dir(out, metric).glob("*/trajectories-*.jsonl")):
            lines += [TrajectoryResult.from_dict(json.loads(line)) for line in path.read_text().splitlines()]
        results[metric] = lines
    train_end = max(finished[j.label] for j in train)
    evaluate_start = min(begun[j.label] for j in evaluate)
    timing = {"train": round(train_end, 1), "evaluate": round(time.perf_counter() - started - evaluate_start, 1),
              "train_and_evaluate": round(time.perf_counter() - started, 1)}
    return predictors, results, timing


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


class _RecordingPolicy:
    """Passes decisions through from an :class:`LfPPolicy` and keeps them, for the strips."""

    def __init__(self, policy: LfPPolicy):
        self.policy, self.mode, self.metric = policy, policy.mode, policy.metric
        self.decisions: list[Decision] = []

    def reset(self) -> None:
        self.decisions.clear()
        self.policy.reset()

    def decide(self, image: np.ndarray, puck_cell=None) -> Decision:
        decision = self.policy.decide(image, puck_cell)
        self.decisions.append(decision)
        return decision


def strips_stage(models: Path, out: Path, config: ReproduceConfig) -> tuple[list[str], dict]:
    """Rerun a few sequence-mode trajectories per task, recording what the policy saw and predicted.
    Returns the strips written and the driver's ``describe()``."""
    from drivers.registry import open_driver
    from lfp.fleet import room_normaliser

    torch.set_num_threads(config.threads_per_job)
    actions = ActionPredictors([_load(models, a.value, config) for a in ACTIONS])
    written = []
    with open_driver(config.driver) as driver:
        description = driver.describe()
        view = GridView.from_camera(description["camera"], *config.view_size)
        for task in config.task_list:
            name = task.name
            expert = _load(models, name, config)
            policy = _RecordingPolicy(LfPPolicy(expert, actions, view, mode="sequence", metric=config.metric,
                                                room=room_normaliser(models, driver, view)))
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
    return written, description


def _load(models: Path, name: str, config: ReproduceConfig):
    return load_checkpoint(models / f"{name}.safetensors", expect=config.recipes[name].model)[0]


def _nearest(truths: torch.Tensor, prediction: torch.Tensor) -> int:
    return int(((truths - prediction) ** 2).mean(dim=(1, 2, 3)).argmin())


def cell_images(driver_name: str, height: int, width: int) -> dict:
    """The robot's view (as the networks see it) of the puck in every cell: the simulator's true images."""
    from drivers.registry import open_driver

    with open_driver(driver_name) as driver:
        view = GridView.from_camera(driver.describe()["camera"], height, width)
        images = {}
        for cell in GRID.cells():
            driver.reset_puck(cell)
            images[cell] = torch.from_numpy(view(driver.observe().image))
    return images


def prediction_check(checkpoints: Mapping[str, Path], images: Mapping, tasks: Sequence[str | Task] = PAPER_TASKS) -> dict:
    """How good each prediction is on its own, from every start, against the simulator's true images.

    ``checkpoints``: predictor name -> checkpoint; ``images``: :func:`cell_images`. Per task: the
    share of starts whose single-image expert prediction P lies nearest (MSE) the true image after
    the expert's action, among the four actions' true outcomes (overall and by row); the share of
    action predictions Q(a) nearest their own action's true outcome; and, per metric, the share
    of starts where comparing P with the Q(a) picks the expert's action. It tells a failure of
    the expert, of the action predictors and of the comparison apart.
    """
    actions = ActionPredictors([load_checkpoint(checkpoints[a.value])[0] for a in ACTIONS])
    check = {}
    for task in map(get_task, tasks):
        name = task.name
        expert = StatefulPredictor(load_checkpoint(checkpoints[name])[0])
        expert_hits, action_hits, by_row = 0, 0, {}
        chosen_right = dict.fromkeys(METRICS, 0)
        with torch.inference_mode():
            for start in task.starts:
                state = images[start]
                expert_prediction, action_predictions = expert.predict_single(state), actions.predict(state)
                # The four actions' outcomes, and the expert's where its move is none of them
                # (a diagonal step, two cells): P must lie nearest the expert's.
                expert_move = task.expert_move(start)
                moves = [*ACTIONS, *([] if expert_move in ACTIONS else [expert_move])]
                truths = torch.stack([images[GRID.step(start, m)[0]] for m in moves])
                hit = moves[_nearest(truths, expert_prediction)] == expert_move
                expert_hits += hit
                by_row.setdefault(start.y, []).append(hit)
                action_hits += sum(_nearest(truths[:len(ACTIONS)], action_predictions[k]) == k for k in range(len(ACTIONS)))
                for metric, score in METRICS.items():
                    chosen = choose_action(score(expert_prediction, action_predictions, state).tolist())
                    chosen_right[metric] += chosen in task.expert_first_actions(start)
        n = len(task.starts)
        check[name] = {"expert_nearest_true_outcome": expert_hits / n,
                       "expert_nearest_true_outcome_by_row": {str(y): sum(h) / len(h) for y, h in sorted(by_row.items())},
                       "actions_nearest_own_outcome": action_hits / (len(ACTIONS) * n),
                       "first_action_correct": {m: hits / n for m, hits in chosen_right.items()}}
    return check


def prediction_check_stage(models: Path, config: ReproduceConfig) -> dict:
    """:func:`prediction_check` of this run's six predictors."""
    torch.set_num_threads(config.threads_per_job)
    images = cell_images(config.driver, *config.view_size)
    return prediction_check({name: models / f"{name}.safetensors" for name in config.predictors}, images, config.tasks)


def seen_against_true(results: Mapping[str, Sequence[TrajectoryResult]]) -> dict:
    """Every evaluation's cells the camera saw against the sim's true cells
    (:func:`lfp.evaluate.cell_mismatches`), by metric and in all; expected: none differ."""
    by_metric = {metric: cell_mismatches(rs) for metric, rs in results.items()}
    compared = sum(m["compared"] for m in by_metric.values())
    return {"mismatches": sum(m["mismatches"] or 0 for m in by_metric.values()) if compared else None,
            "compared": compared, "by_metric": by_metric}


def reproduce(out: Path, config: ReproduceConfig, data: Path | None = None, command: str = "lfp reproduce",
              record: Path | None = None, rooms: Rooms | None = None) -> dict:
    """Run the whole experiment into ``out``; return the metrics document also written to metrics.json.

    ``record``: also write a Rerun recording of the collection and of every evaluation run there.
    ``rooms``: the random rooms of ``config.room_seed`` (:class:`lfp.collect.Rooms`, which the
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
        from core.recording import check_recording_path

        record = check_recording_path(record)  # before any work: a bad path fails now
        parts = out / "recordings"
        shutil.rmtree(parts, ignore_errors=True)  # parts of an earlier run would be merged too
        parts.mkdir(parents=True)
    out.mkdir(parents=True, exist_ok=True)
    clock = Stopwatch()
    started = time.perf_counter()
    clock.run("collect", collect_stage, data, config.driver, None if parts is None else parts / "collect.rrd",
              config.tasks, rooms)
    predictors, results, stage_times = train_and_evaluate_stage(data, models, out, config, parts)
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
        notes.append(_fleet_note(robots))
    write_atomically(out / "report.md", report_markdown(metrics, images, command, comparison, notes, check))
    return metrics
