"""What a task is: its goal cells, evaluation starts, expert rule, human and demonstrations.

The data model behind task files (read by :mod:`lfp_baxter.lfp.tasks.files`, catalogued by :mod:`lfp_baxter.lfp.tasks.catalogue`,
which re-exports these names). Pure data: picklable, comparable, no file access.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell, HumanMove, move_between, primitives_of

# Episode kinds and splits (an episode's manifest names them).
DEMONSTRATION = "demonstration"
PRIMITIVE = "primitive"
TRAIN = "train"
VAL = "val"

#: What the human can do unless a task file says otherwise: the robot's four one-cell moves.
FOUR_MOVES: frozenset[HumanMove] = frozenset(ACTIONS)


@dataclass(frozen=True)
class Region:
    """Cells with ``x`` and ``y`` in inclusive ranges; a range left out is the whole grid's."""

    x: tuple[int, int] = (0, GRID.columns - 1)
    y: tuple[int, int] = (0, GRID.rows - 1)

    def contains(self, cell: Cell) -> bool:
        return self.x[0] <= cell.x <= self.x[1] and self.y[0] <= cell.y <= self.y[1]

    def cells(self) -> tuple[Cell, ...]:
        return tuple(c for c in GRID.cells() if self.contains(c))


@dataclass(frozen=True)
class Rule:
    """One clause of an expert: in ``where``, the expert makes ``move``."""

    where: Region
    move: HumanMove
    line: int | None = field(default=None, compare=False)  # where the task file states it


@dataclass(frozen=True)
class Demonstration:
    """One human demonstration: the cells the puck visits (start first) and its split."""

    split: str
    cells: tuple[Cell, ...]

    @property
    def start(self) -> Cell:
        return self.cells[0]

    @property
    def moves(self) -> tuple[HumanMove, ...]:
        return tuple(move_between(a, b) for a, b in zip(self.cells, self.cells[1:]))


@dataclass(frozen=True)
class Task:
    """A task: its goal cells, evaluation starts, expert rule, human and demonstrations.

    Made from a task file (``lfp_baxter.lfp.tasks.files``; the paper's two are ``lfp/data/tasks/movetopos.toml`` and
    ``lfp/data/tasks/pushpull.toml``). The expert is the first :class:`Rule` whose region holds the puck's
    cell; the sim's human follows it, and the scorer measures every trajectory against it. The
    human may have moves the robot lacks (``human_moves``): the robot, with its four one-cell
    actions, then needs ``len(primitives_of(move))`` steps per human step.
    """

    name: str
    goals: frozenset[Cell]
    starts: tuple[Cell, ...]
    rules: tuple[Rule, ...] = field(repr=False)
    demonstrations: tuple[Demonstration, ...] = field(default=(), repr=False)
    human_moves: frozenset[HumanMove] = FOUR_MOVES
    description: str = ""
    source: str | None = field(default=None, compare=False)  # the task file

    def is_goal(self, cell: Cell) -> bool:
        return cell in self.goals

    @property
    def human_has_other_moves(self) -> bool:
        """Whether the human moves otherwise than the robot can (diagonally, several cells)."""
        return not self.human_moves <= FOUR_MOVES

    def expert_move(self, cell: Cell) -> HumanMove | None:
        """The expert's move at ``cell``; None at a goal or where no rule applies."""
        GRID.require(cell)
        if self.is_goal(cell):
            return None
        for rule in self.rules:
            if rule.where.contains(cell):
                return rule.move
        return None

    def expert_path(self, start: Cell) -> tuple[Cell, ...]:
        """Cells the expert visits from ``start`` to a goal, both included."""
        return self._expert_walk(start)[0]

    def expert_moves(self, start: Cell) -> tuple[HumanMove, ...]:
        """The expert's moves along ``expert_path(start)``."""
        return self._expert_walk(start)[1]

    def _expert_walk(self, start: Cell) -> tuple[tuple[Cell, ...], tuple[HumanMove, ...]]:
        cells = [GRID.require(start)]
        moves: list[HumanMove] = []
        while not self.is_goal(cells[-1]):
            move = self.expert_move(cells[-1])
            if move is None:
                raise ValueError(
                    f"task {self.name!r}: no expert path from {start}; "
                    f"the expert rule does not apply at {cells[-1]}"
                )
            cell, moved = GRID.step(cells[-1], move)
            # Task files are checked for this when loaded: here it is a bug, not bad input.
            if not moved or cell in cells:
                raise RuntimeError(f"task {self.name!r}: expert rule stalls at {cells[-1]}")
            cells.append(cell)
            moves.append(move)
        return tuple(cells), tuple(moves)

    def expert_first_actions(self, start: Cell) -> frozenset[Action]:
        """The robot's actions that begin the expert's first move from ``start`` (one for the
        four one-cell moves; either part of a diagonal step)."""
        move = self.expert_move(start)
        return frozenset() if move is None else frozenset(primitives_of(move))

    def ground_truth_length(self, start: Cell) -> int:
        """The robot's steps along the expert path from ``start`` (the protocol's ground-truth
        length; for a human with other moves, each move counts its primitives)."""
        return sum(len(primitives_of(m)) for m in self.expert_moves(start))

    def follows_expert(self, start: Cell, visited: Sequence[Cell]) -> bool:
        """Whether the robot's ``visited`` cells are the expert's path (no deviation): it
        passes every cell the expert visits, each after the expert's number of primitives, and
        takes no more steps. For the four one-cell moves: ``visited == expert_path(start)``."""
        path, moves = self._expert_walk(start)
        if len(visited) - 1 != sum(len(primitives_of(m)) for m in moves):
            return False
        index = 0
        for cell, move in zip(path, (*moves, None)):
            if visited[index] != cell:
                return False
            if move is not None:
                index += len(primitives_of(move))
        return True
