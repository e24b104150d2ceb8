"""The two tasks and every recorded episode of the experiment, as data.

All definitions follow ``shared/notes/protocol.md`` (the project's exact reading of Tow et al.
2017, which leaves these details to its figures): the tasks' goals, expert rules and evaluation
starts; the human demonstrations (training and validation starts per task); and the robot's
primitive runs (each action twice across the grid, plus one validation run). Nothing else in the
code base should restate them.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field
from typing import Callable

from lfp.grid import ACTIONS, GRID, Action, Cell

# --------------------------------------------------------------------------------------------
# Tasks


@dataclass(frozen=True)
class Task:
    """A task: its goal cells, its evaluation starts and its expert's one-step rule."""

    name: str
    goals: frozenset[Cell]
    starts: tuple[Cell, ...]
    # The expert's action at an on-grid, non-goal cell; None where the rule does not apply.
    rule: Callable[[Cell], Action | None] = field(repr=False, compare=False)

    def is_goal(self, cell: Cell) -> bool:
        return cell in self.goals

    def expert_action(self, cell: Cell) -> Action | None:
        """The expert's action at ``cell``; None at a goal or where the rule does not apply."""
        GRID.require(cell)
        if self.is_goal(cell):
            return None
        return self.rule(cell)

    def expert_path(self, start: Cell) -> tuple[Cell, ...]:
        """Cells the expert visits from ``start`` to a goal, both included."""
        return self._expert_walk(start)[0]

    def expert_actions(self, start: Cell) -> tuple[Action, ...]:
        """The expert's actions along ``expert_path(start)``."""
        return self._expert_walk(start)[1]

    def _expert_walk(self, start: Cell) -> tuple[tuple[Cell, ...], tuple[Action, ...]]:
        cells = [GRID.require(start)]
        actions: list[Action] = []
        while not self.is_goal(cells[-1]):
            action = self.expert_action(cells[-1])
            if action is None:
                raise ValueError(
                    f"task {self.name!r}: no expert path from {start}; "
                    f"the expert rule does not apply at {cells[-1]}"
                )
            cell, moved = GRID.step(cells[-1], action)
            # Every expert step reaches a new cell; anything else is a broken rule, not bad input.
            if not moved or len(cells) > GRID.columns * GRID.rows:
                raise RuntimeError(f"task {self.name!r}: expert rule stalls at {cells[-1]}")
            cells.append(cell)
            actions.append(action)
        return tuple(cells), tuple(actions)

    def ground_truth_length(self, start: Cell) -> int:
        """Steps on the expert path from ``start``: the protocol's ground-truth length."""
        return len(self.expert_path(start)) - 1


MOVETOPOS_GOAL = Cell(GRID.columns - 1, GRID.rows - 1)  # (14, 8), the top-right corner
PUSHPULL_MIDDLE_ROW = 4  # neither half; not used by pushpull


def _movetopos_rule(cell: Cell) -> Action | None:
    # Right until x = 14, then up until y = 8.
    if cell.x < MOVETOPOS_GOAL.x:
        return Action.RIGHT
    if cell.y < MOVETOPOS_GOAL.y:
        return Action.UP
    return None


def _pushpull_rule(cell: Cell) -> Action | None:
    # Upper half pushes right to x = 14, lower half pulls left to x = 0.
    if cell.y > PUSHPULL_MIDDLE_ROW and cell.x < GRID.columns - 1:
        return Action.RIGHT
    if cell.y < PUSHPULL_MIDDLE_ROW and cell.x > 0:
        return Action.LEFT
    return None


_PUSHPULL_GOALS = frozenset(
    Cell(GRID.columns - 1, y) if y > PUSHPULL_MIDDLE_ROW else Cell(0, y)
    for y in range(GRID.rows)
    if y != PUSHPULL_MIDDLE_ROW
)

TASKS: dict[str, Task] = {
    "movetopos": Task(
        name="movetopos",
        goals=frozenset({MOVETOPOS_GOAL}),
        starts=tuple(c for c in GRID.cells() if c != MOVETOPOS_GOAL),
        rule=_movetopos_rule,
    ),
    "pushpull": Task(
        name="pushpull",
        goals=_PUSHPULL_GOALS,
        starts=tuple(
            c for c in GRID.cells() if c.y != PUSHPULL_MIDDLE_ROW and c not in _PUSHPULL_GOALS
        ),
        rule=_pushpull_rule,
    ),
}


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}") from None


# --------------------------------------------------------------------------------------------
# Episodes

DEMONSTRATION = "demonstration"
PRIMITIVE = "primitive"
TRAIN = "train"
VAL = "val"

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
    actions: tuple[Action, ...]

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


# Human demonstrations: each episode is the expert path from its start.
# pushpull: rows 1 and 3 right to left from x = 14, rows 5 and 7 left to right from x = 0;
# validation row 2 right to left, row 6 left to right. Rows 0 and 8 are never demonstrated.
DEMONSTRATION_STARTS: dict[str, dict[str, tuple[Cell, ...]]] = {
    "movetopos": {
        TRAIN: (Cell(0, 0), Cell(0, 6), Cell(6, 3), Cell(10, 1)),
        VAL: (Cell(3, 7), Cell(12, 4)),
    },
    "pushpull": {
        TRAIN: (Cell(14, 1), Cell(14, 3), Cell(0, 5), Cell(0, 7)),
        VAL: (Cell(14, 2), Cell(0, 6)),
    },
}

# Robot primitives, each a full run across the grid: the rows (for left/right) or columns
# (for up/down) of the training runs, and of the one validation run.
PRIMITIVE_LINES: dict[Action, dict[str, tuple[int, ...]]] = {
    Action.RIGHT: {TRAIN: (2, 6), VAL: (4,)},
    Action.LEFT: {TRAIN: (2, 6), VAL: (4,)},
    Action.UP: {TRAIN: (3, 11), VAL: (7,)},
    Action.DOWN: {TRAIN: (3, 11), VAL: (7,)},
}


def demonstration_episodes(task_name: str) -> tuple[EpisodeSpec, ...]:
    """The task's demonstrations: training episodes, then validation, in protocol order."""
    task = get_task(task_name)
    specs = []
    for split, starts in DEMONSTRATION_STARTS[task.name].items():
        for index, start in enumerate(starts):
            specs.append(
                EpisodeSpec(
                    name=f"{task.name}-demo-{split}-{index:02d}-x{start.x}y{start.y}",
                    kind=DEMONSTRATION,
                    task=task.name,
                    action=None,
                    split=split,
                    cells=task.expert_path(start),
                    actions=task.expert_actions(start),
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
    cells = [start]
    for _ in range(moves):
        cells.append(GRID.step(cells[-1], action)[0])
    return EpisodeSpec(
        name=f"{PRIMITIVE}-{action.value}-{split}-{label}",
        kind=PRIMITIVE,
        task=PRIMITIVE,
        action=action.value,
        split=split,
        cells=tuple(cells),
        actions=(action,) * moves,
    )


def primitive_episodes(action: Action | str | None = None) -> tuple[EpisodeSpec, ...]:
    """The robot's primitive runs (of one action, or all in ACTIONS order), training first."""
    actions = ACTIONS if action is None else (Action.parse(action),)
    return tuple(
        _primitive_episode(a, split, line)
        for a in actions
        for split, lines in PRIMITIVE_LINES[a].items()
        for line in lines
    )


@functools.cache
def all_episodes() -> tuple[EpisodeSpec, ...]:
    """Every episode to record: both tasks' demonstrations, then the primitives."""
    demos = tuple(spec for name in TASKS for spec in demonstration_episodes(name))
    return demos + primitive_episodes()


def get_episode(name: str) -> EpisodeSpec:
    for spec in all_episodes():
        if spec.name == name:
            return spec
    raise ValueError(f"unknown episode {name!r}; see lfp.tasks.all_episodes() for the names")
