"""What decides a reproduction's figures: a :class:`Recipe` per predictor (how it is built and
trained) and the run's :class:`ReproduceConfig` (tasks, evaluation, workers), written whole into
metrics.json. The recipes ``lfp reproduce`` runs are data files (``lfp/data/recipes/``,
:mod:`lfp_baxter.lfp.app.reproduce.recipes`)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace

from lfp_baxter.core.driver_spec import SimSpec, parse_driver_spec
from lfp_baxter.lfp.runtime.fleet import robot_names
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.policy.metrics import DEFAULT_METRIC, PAPER_METRIC
from lfp_baxter.lfp.prednet import PredNetConfig
from lfp_baxter.lfp.training.sequences import HUMAN_ARM_OPTIONS, PRODUCT_HUMAN_ARM, is_expert, predictors_for
from lfp_baxter.lfp.tasks.catalogue import PAPER_TASKS, Task, get_task, task_reference
from lfp_baxter.lfp.training.predictor import TrainConfig

__all__ = ["DEFAULT_METRIC", "PAPER_METRIC", "Recipe", "ReproduceConfig"]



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
                *(["--coordinates"] if m.coordinate_channels else []),
                # a dilated top layer is the ablation's (the experimental train, lfp_baxter.lfp.experimental.options)
                *(["--top-dilation", str(m.top_dilation)] if m.top_dilation != 1 else []),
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
    tasks: tuple[str, ...] = PAPER_TASKS  # names, or task files' paths (lfp_baxter.lfp.tasks.catalogue.get_task)
    human_arm: str = PRODUCT_HUMAN_ARM  # the experts' training frames (lfp_baxter.lfp.training.sequences.HUMAN_ARM_OPTIONS)
    seed: int = 0  # of every predictor's training (the sim and the collection are deterministic)
    starts_per_task: int = 0  # 0: every start of the task
    max_steps: int = 50
    # The policy's options (lfp_baxter.lfp.policy.config.PolicyConfig, its defaults): the metric every
    # evaluation but the comparisons' uses, and the recovery of all of them.
    metric: str = PolicyConfig.metric
    compare_metrics: tuple[str, ...] = (PAPER_METRIC,)  # also evaluated, reported beside
    # What the closed loop does when the puck is seen again in a cell (lfp_baxter.lfp.policy.loop_breaking): "untried"
    # helped wherever it triggered and never triggers for the committed predictors
    # (docs/results/beyond_the_paper.md); "none": Algorithm 1 as the paper has it.
    recovery: str = PolicyConfig.recovery
    compare_starts_per_task: int = 0  # 0: every start
    driver: str = "sim"  # collects (the sim's human demonstrates), draws the strips, checks the predictions
    evaluation_drivers: tuple[str, ...] = ()  # the robots every evaluation spreads over (lfp_baxter.lfp.runtime.fleet); (): driver
    jobs: int = 2
    threads_per_job: int = 1
    device: str = "cpu"  # where the networks train and run (every published figure: the CPU)
    strip_starts: int = 2  # trajectories per task drawn as prediction strips
    # The demonstrations and primitives recorded each in a random room of its own, drawn from this
    # seed (lfp collect --randomise-rooms); None: all in the sim's one nominal room.
    room_seed: int | None = None

    def __post_init__(self) -> None:
        for metric in (self.metric, *self.compare_metrics):
            self.policy(metric)  # an unknown metric or recovery fails now
        robot_names(self.evaluation_robots)  # a remote robot given twice fails now
        if self.jobs < 1 or self.threads_per_job < 1:
            raise ValueError("jobs and threads_per_job must be at least 1")
        if set(self.recipes) != set(self.predictors):
            raise ValueError(f"need a recipe for each predictor {list(self.predictors)}, got {sorted(self.recipes)}")
        if self.human_arm not in HUMAN_ARM_OPTIONS:
            raise ValueError(f"unknown human-arm option {self.human_arm!r}; expected one of {HUMAN_ARM_OPTIONS}")
        shapes = {(r.model.height, r.model.width) for r in self.recipes.values()}
        if len(shapes) != 1:
            raise ValueError(f"every predictor must see one view size, got {sorted(shapes)}")

    def policy(self, metric: str) -> PolicyConfig:
        """The policy of the evaluations under ``metric`` (the others: PolicyConfig's defaults)."""
        return PolicyConfig(metric=metric, recovery=self.recovery)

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
        """The run on ``specs`` (``lfp reproduce --driver``): one drives every stage; several make
        the evaluations' fleet, and the first simulation among them (else ``driver``) collects,
        draws the strips and checks the predictions."""
        specs = tuple(specs)
        if len(specs) <= 1:
            return replace(self, driver=specs[0]) if specs else self
        first_sim = next((s for s in specs if isinstance(parse_driver_spec(s), SimSpec)), self.driver)
        return replace(self, driver=first_sim, evaluation_drivers=specs)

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

