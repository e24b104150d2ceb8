"""The task space of the experiment: a 15 x 9 grid of cells and four one-cell actions.

This is the only place the grid's size and the actions are defined. Cell (x, y): x = 0..14 left to
right, y = 0..8 bottom to top as the overhead camera sees it. Metric geometry (cell size, where the
grid lies on the table) is workspace configuration and lives in ``robots/workspace.toml``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Iterator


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

    def target(self, cell: Cell, action: Action | str) -> Cell:
        """Where ``action`` would take the puck from ``cell`` (possibly off the grid)."""
        dx, dy = Action.parse(action).delta
        return Cell(cell.x + dx, cell.y + dy)

    def step(self, cell: Cell, action: Action | str) -> tuple[Cell, bool]:
        """Apply ``action`` at ``cell``: (new cell, moved). A move off the grid is blocked."""
        self.require(cell)
        target = self.target(cell, action)
        if self.contains(target):
            return target, True
        return cell, False


GRID = Grid()
