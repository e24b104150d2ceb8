"""The task space of the experiment: a 15 x 9 grid of cells and four one-cell actions.

This is the only place the grid's size, the robot's actions and the human's other moves are defined. Cell (x, y): x = 0..14 left to
right, y = 0..8 bottom to top as the overhead camera sees it. Metric geometry (cell size, where the
grid lies on the table) is workspace configuration and lives in ``robots/workspace.toml``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Iterator

__all__ = ["ACTIONS", "GRID", "Action", "Cell", "Grid", "HumanMove", "Move", "move_between", "move_of",
           "parse_move", "primitives_of"]


@dataclass(frozen=True, order=True)
class Cell:
    """A grid cell. May lie off the grid (a blocked move's target); ``Grid.contains`` tells."""

    x: int
    y: int

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"Cell.{name} must be an int, got {value!r}")

    def __str__(self) -> str:
        return f"({self.x}, {self.y})"

    def as_list(self) -> list[int]:
        return [self.x, self.y]

    @classmethod
    def from_sequence(cls, values) -> "Cell":
        x, y = values
        return cls(int(x), int(y))


class Action(str, enum.Enum):
    """The robot's (and the human's) one-cell moves, in image terms."""

    UP = "up"
    DOWN = "down"
    LEFT = "left"
    RIGHT = "right"

    @property
    def delta(self) -> tuple[int, int]:
        return _DELTAS[self]

    @classmethod
    def parse(cls, value: "Action | str") -> "Action":
        if isinstance(value, Action):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            names = ", ".join(a.value for a in cls)
            raise ValueError(f"unknown action {value!r}; expected one of: {names}") from None


_DELTAS = {Action.UP: (0, 1), Action.DOWN: (0, -1), Action.LEFT: (-1, 0), Action.RIGHT: (1, 0)}

#: Fixed order used wherever the four actions are stacked (predictor batches, logs).
ACTIONS: tuple[Action, ...] = (Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT)


@dataclass(frozen=True)
class Move:
    """A move the human can make in one step that is none of the robot's four actions: a
    diagonal step, or several cells at once (a task file says which its human makes).

    Named by its primitives, vertical first, joined by ``+``: ``up+right`` is one diagonal step,
    ``right+right`` two cells to the right. The robot, which has only the four actions, needs
    ``len(primitives)`` steps for it. Use :func:`parse_move`: it gives an :class:`Action` for the
    four one-cell moves, so each move has one spelling and one type.
    """

    dx: int
    dy: int

    def __post_init__(self) -> None:
        for name in ("dx", "dy"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"Move.{name} must be an int, got {value!r}")
        if (self.dx, self.dy) == (0, 0):
            raise ValueError("a move must change the cell")

    @property
    def delta(self) -> tuple[int, int]:
        return self.dx, self.dy

    @property
    def primitives(self) -> tuple[Action, ...]:
        vertical = (Action.UP if self.dy > 0 else Action.DOWN,) * abs(self.dy)
        horizontal = (Action.RIGHT if self.dx > 0 else Action.LEFT,) * abs(self.dx)
        return vertical + horizontal

    @property
    def value(self) -> str:
        return "+".join(a.value for a in self.primitives)

    def __str__(self) -> str:
        return self.value


#: Anything the human may do in one step (the robot: an Action only).
HumanMove = Action | Move


def move_between(start: Cell, end: Cell) -> HumanMove:
    """The move that takes the puck from ``start`` to ``end`` (an Action where it is one)."""
    return move_of(end.x - start.x, end.y - start.y)


def move_of(dx: int, dy: int) -> HumanMove:
    """The move with this displacement: an Action for the four one-cell moves, else a Move."""
    for action in ACTIONS:
        if action.delta == (dx, dy):
            return action
    return Move(dx, dy)


def parse_move(value: HumanMove | str) -> HumanMove:
    """``"up"`` -> Action.UP, ``"up+right"`` -> Move(1, 1); a clear ValueError for anything else."""
    if isinstance(value, (Action, Move)):
        return move_of(*value.delta)
    parts = str(value).lower().split("+")
    try:
        actions = [Action.parse(part.strip()) for part in parts]
    except ValueError:
        raise ValueError(f"unknown move {value!r}: one of up, down, left, right, or several joined "
                         "by '+' (up+right: one diagonal step; right+right: two cells)") from None
    dx, dy = sum(a.delta[0] for a in actions), sum(a.delta[1] for a in actions)
    if (dx, dy) == (0, 0):
        raise ValueError(f"move {value!r} goes nowhere")
    return move_of(dx, dy)


def primitives_of(move: HumanMove) -> tuple[Action, ...]:
    """The robot's actions that together make ``move`` (vertical first)."""
    return (move,) if isinstance(move, Action) else move.primitives


@dataclass(frozen=True)
class Grid:
    columns: int = 15
    rows: int = 9

    def contains(self, cell: Cell) -> bool:
        return 0 <= cell.x < self.columns and 0 <= cell.y < self.rows

    def require(self, cell: Cell) -> Cell:
        """Return ``cell`` if it lies on the grid, else raise a ValueError naming it."""
        if not isinstance(cell, Cell):
            raise TypeError(f"expected a Cell, got {cell!r}")
        if not self.contains(cell):
            raise ValueError(
                f"cell {cell} is off the {self.columns} x {self.rows} grid "
                f"(x must be 0..{self.columns - 1}, y 0..{self.rows - 1})"
            )
        return cell

    def cells(self) -> Iterator[Cell]:
        """All cells, row by row from the bottom."""
        for y in range(self.rows):
            for x in range(self.columns):
                yield Cell(x, y)

    def target(self, cell: Cell, action: HumanMove | str) -> Cell:
        """Where ``action`` (an Action, or a human's Move) would take the puck from ``cell``
        (possibly off the grid)."""
        dx, dy = parse_move(action).delta
        return Cell(cell.x + dx, cell.y + dy)

    def step(self, cell: Cell, action: HumanMove | str) -> tuple[Cell, bool]:
        """Apply ``action`` at ``cell``: (new cell, moved). A move off the grid is blocked whole."""
        self.require(cell)
        target = self.target(cell, action)
        if self.contains(target):
            return target, True
        return cell, False


GRID = Grid()
