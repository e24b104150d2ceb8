"""The tasks and every recorded episode of the experiment, as data.

A task is a file (``lfp/data/tasks/NAME.toml``, or any path; the format: ``lfp_baxter.lfp.tasks.files``): its goal
cells, its expert rule (which the sim's human follows and the scorer measures against), the moves
its human can make, its evaluation starts and its demonstrations. The paper's two tasks are
``lfp/data/tasks/movetopos.toml`` and ``lfp/data/tasks/pushpull.toml``, exactly as ``docs/protocol.md``
defines them; the robot's primitive runs (each action twice across the grid, plus one validation
run, and short runs that push into the grid's edge) are defined here. Nothing else in the code
base restates them.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell, HumanMove
from lfp_baxter.lfp.tasks.files import load_task_file
from lfp_baxter.lfp.tasks.model import (  # noqa: F401  (re-exported: the task model is part of this module's interface)
    DEMONSTRATION,
    FOUR_MOVES,
    PRIMITIVE,
    TRAIN,
    VAL,
    Demonstration,
    Region,
    Rule,
    Task,
)

# --------------------------------------------------------------------------------------------
# Tasks

#: Where the task files live (inside the package, so an installed wheel has them too); the
#: paper's two tasks are loaded from here at import.
TASKS_DIR = Path(__file__).resolve().parents[1] / "data" / "tasks"
PAPER_TASKS: tuple[str, ...] = ("movetopos", "pushpull")


class _TaskCatalogue:
    """Every task known to this process: the paper's, then any loaded by name or path."""

    def __init__(self) -> None:
        self.loaded: dict[str, Task] = {}

    def add(self, task: Task) -> Task:
        known = self.loaded.get(task.name)
        if known is not None and known != task:
            raise ValueError(f"two tasks named {task.name!r}: {known.source} and {task.source}; "
                             "give one of them another name")
        if known is not None and (task.source is None or known.source == task.source):
            return known
        self.loaded[task.name] = task  # the same task from another file: the file given last
        return task


_CATALOGUE = _TaskCatalogue()


def _paper_tasks() -> dict[str, Task]:
    return {name: _CATALOGUE.add(load_task_file(TASKS_DIR / f"{name}.toml")) for name in PAPER_TASKS}


def task_files() -> dict[str, Path]:
    """The task files under ``lfp/data/tasks/``, by file stem."""
    return {p.stem: p for p in sorted(TASKS_DIR.glob("*.toml"))}


def get_task(name_or_path: str | Path | Task) -> Task:
    """A task by name (the paper's, one loaded before, or ``lfp/data/tasks/NAME.toml``) or by the path of
    its file; a ValueError naming what is known otherwise."""
    if isinstance(name_or_path, Task):
        return _CATALOGUE.add(name_or_path)
    text = str(name_or_path)
    if text in _CATALOGUE.loaded:
        return _CATALOGUE.loaded[text]
    path = Path(text)
    if text.endswith(".toml") or path.is_file():
        return _CATALOGUE.add(load_task_file(path))
    if text in task_files():
        return _CATALOGUE.add(load_task_file(task_files()[text]))
    known = ", ".join(dict.fromkeys([*_CATALOGUE.loaded, *task_files()]))
    raise ValueError(f"unknown task {text!r}; known tasks: {known} (or give a task file's path)")


def task_reference(task: Task) -> str:
    """How another process finds ``task`` again: its name where the name alone finds this very
    task there (the paper's, or ``lfp/data/tasks/NAME.toml``), else its file's path."""
    if TASKS.get(task.name) == task:
        return task.name
    shipped = task_files().get(task.name)
    if shipped is not None and load_task_file(shipped) == task:
        return task.name
    if task.source is None:
        raise ValueError(f"task {task.name!r} has no file that another process could read")
    return task.source


# --------------------------------------------------------------------------------------------
# Episodes


_EPISODE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def check_episode_name(name: str) -> str:
    """Return ``name`` if it is safe as a single folder name, else raise a ValueError."""
    if not isinstance(name, str) or not _EPISODE_NAME.fullmatch(name):
        raise ValueError(
            f"bad episode name {name!r}: use letters, digits, '_', '.', '-', "
            "starting with a letter or digit"
        )
    return name


@dataclass(frozen=True)
class EpisodeSpec:
    """What one recorded episode must contain: the puck's cell in each frame and the actions."""

    name: str
    kind: str  # DEMONSTRATION or PRIMITIVE
    task: str  # a task name, or PRIMITIVE for the robot's primitive runs
    action: str | None  # for primitives: the action's value; None for demonstrations
    split: str  # TRAIN or VAL
    cells: tuple[Cell, ...]
    actions: tuple[HumanMove, ...]  # a demonstration's may be moves the robot lacks

    def __post_init__(self) -> None:
        check_episode_name(self.name)
        if self.kind not in (DEMONSTRATION, PRIMITIVE):
            raise ValueError(f"episode {self.name}: unknown kind {self.kind!r}")
        if self.split not in (TRAIN, VAL):
            raise ValueError(f"episode {self.name}: unknown split {self.split!r}")
        if len(self.cells) != len(self.actions) + 1:
            raise ValueError(
                f"episode {self.name}: {len(self.cells)} cells for {len(self.actions)} actions "
                "(need one more cell than actions)"
            )

    @property
    def start(self) -> Cell:
        return self.cells[0]

    @property
    def withdrawn_frames(self) -> bool:
        """Whether each frame also comes with one taken after the human withdrew the hand (the
        demonstrations: arm-less copies of the human's frames for training the experts)."""
        return self.kind == DEMONSTRATION


# Robot primitives, each a full run across the grid: the rows (for left/right) or columns
# (for up/down) of the training runs, and of the one validation run.
PRIMITIVE_LINES: dict[Action, dict[str, tuple[int, ...]]] = {
    Action.RIGHT: {TRAIN: (2, 6), VAL: (4,)},
    Action.LEFT: {TRAIN: (2, 6), VAL: (4,)},
    Action.UP: {TRAIN: (3, 11), VAL: (7,)},
    Action.DOWN: {TRAIN: (3, 11), VAL: (7,)},
}


# Blocked moves: the full runs stop at the edge, so no action predictor ever saw a move into it
# (the puck stays, the image is unchanged) and one may predict anything there. Each edge run
# starts EDGE_APPROACH cells from the edge of the action's direction, reaches it and pushes into
# it EDGE_BLOCKED times (6 frames: two windows of 5, each with blocked steps), on lines the full
# runs do not use (the grid's outer lines among them).
EDGE_LINES: dict[Action, dict[str, tuple[int, ...]]] = {
    Action.RIGHT: {TRAIN: (0, 5, 8), VAL: (3,)},
    Action.LEFT: {TRAIN: (0, 5, 8), VAL: (3,)},
    Action.UP: {TRAIN: (0, 6, 14), VAL: (9,)},
    Action.DOWN: {TRAIN: (0, 6, 14), VAL: (9,)},
}
EDGE_APPROACH = 2
EDGE_BLOCKED = 3


def demonstration_episodes(task: str | Task) -> tuple[EpisodeSpec, ...]:
    """The task's demonstrations (a task or its name): training episodes, then validation, each
    split in its file's order."""
    task = get_task(task)
    specs = []
    for split in (TRAIN, VAL):
        demonstrations = [d for d in task.demonstrations if d.split == split]
        for index, demonstration in enumerate(demonstrations):
            start = demonstration.start
            specs.append(
                EpisodeSpec(
                    name=f"{task.name}-demo-{split}-{index:02d}-x{start.x}y{start.y}",
                    kind=DEMONSTRATION,
                    task=task.name,
                    action=None,
                    split=split,
                    cells=demonstration.cells,
                    actions=demonstration.moves,
                )
            )
    return tuple(specs)


def _primitive_episode(action: Action, split: str, line: int) -> EpisodeSpec:
    horizontal = action in (Action.LEFT, Action.RIGHT)
    if horizontal:
        start = Cell(0 if action is Action.RIGHT else GRID.columns - 1, line)
        moves = GRID.columns - 1
        label = f"row{line}"
    else:
        start = Cell(line, 0 if action is Action.UP else GRID.rows - 1)
        moves = GRID.rows - 1
        label = f"col{line}"
    return _primitive_run(action, split, label, start, moves)


def _primitive_run(action: Action, split: str, label: str, start: Cell, moves: int) -> EpisodeSpec:
    """``moves`` steps of ``action`` from ``start`` (steps into the grid's edge leave the puck)."""
    cells = [start]
    for _ in range(moves):
        cells.append(GRID.step(cells[-1], action)[0])
    return EpisodeSpec(name=f"{PRIMITIVE}-{action.value}-{split}-{label}", kind=PRIMITIVE, task=PRIMITIVE,
                       action=action.value, split=split, cells=tuple(cells), actions=(action,) * moves)


def _edge_episode(action: Action, split: str, line: int) -> EpisodeSpec:
    horizontal = action in (Action.LEFT, Action.RIGHT)
    edge = {Action.RIGHT: GRID.columns - 1, Action.LEFT: 0, Action.UP: GRID.rows - 1, Action.DOWN: 0}[action]
    away = -1 if action in (Action.RIGHT, Action.UP) else 1
    start_along = edge + away * EDGE_APPROACH
    start = Cell(start_along, line) if horizontal else Cell(line, start_along)
    return _primitive_run(action, split, f"edge-{'row' if horizontal else 'col'}{line}", start,
                          EDGE_APPROACH + EDGE_BLOCKED)


def primitive_episodes(action: Action | str | None = None, edges: bool = True) -> tuple[EpisodeSpec, ...]:
    """The robot's primitive runs (of one action, or all in ACTIONS order): per action its full
    runs across the grid (training first), then with ``edges`` its runs into the edge."""
    actions = ACTIONS if action is None else (Action.parse(action),)
    specs = []
    for a in actions:
        specs += [_primitive_episode(a, split, line) for split, lines in PRIMITIVE_LINES[a].items() for line in lines]
        if edges:
            specs += [_edge_episode(a, split, line) for split, lines in EDGE_LINES[a].items() for line in lines]
    return tuple(specs)


def all_episodes(tasks: Sequence[str | Task] | None = None) -> tuple[EpisodeSpec, ...]:
    """Every episode to record: the demonstrations of ``tasks`` (default: the paper's two), then
    the primitives."""
    return _all_episodes(tuple(get_task(t) for t in (TASKS if tasks is None else tasks)))


@functools.cache
def _all_episodes(tasks: tuple[Task, ...]) -> tuple[EpisodeSpec, ...]:
    demos = tuple(spec for task in tasks for spec in demonstration_episodes(task))
    return demos + primitive_episodes()


def get_episode(name: str, tasks: Sequence[str | Task] | None = None) -> EpisodeSpec:
    for spec in all_episodes(tasks):
        if spec.name == name:
            return spec
    raise ValueError(f"unknown episode {name!r}; see lfp_baxter.lfp.tasks.catalogue.all_episodes() for the names")


#: The paper's two tasks, the ones ``lfp reproduce`` runs unless told otherwise.
TASKS: dict[str, Task] = _paper_tasks()
