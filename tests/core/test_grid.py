import pytest

from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell, Grid


def test_cells_count_and_order():
    cells = list(GRID.cells())
    assert len(cells) == 135 == GRID.columns * GRID.rows
    assert len(set(cells)) == 135
    assert cells[0] == Cell(0, 0) and cells[1] == Cell(1, 0) and cells[-1] == Cell(14, 8)


@pytest.mark.parametrize("cell, inside", [
    (Cell(0, 0), True), (Cell(14, 8), True), (Cell(7, 4), True),
    (Cell(-1, 0), False), (Cell(15, 0), False), (Cell(0, 9), False), (Cell(0, -1), False),
])
def test_contains(cell, inside):
    assert GRID.contains(cell) is inside


def test_require_names_off_grid_cell():
    assert GRID.require(Cell(3, 4)) == Cell(3, 4)
    with pytest.raises(ValueError, match=r"\(15, 2\)"):
        GRID.require(Cell(15, 2))
    with pytest.raises(TypeError):
        GRID.require((3, 4))


def test_step_moves_one_cell():
    assert GRID.step(Cell(5, 5), Action.UP) == (Cell(5, 6), True)
    assert GRID.step(Cell(5, 5), Action.DOWN) == (Cell(5, 4), True)
    assert GRID.step(Cell(5, 5), "left") == (Cell(4, 5), True)
    assert GRID.step(Cell(5, 5), "RIGHT") == (Cell(6, 5), True)


@pytest.mark.parametrize("cell, action", [
    (Cell(0, 3), Action.LEFT), (Cell(14, 3), Action.RIGHT),
    (Cell(4, 0), Action.DOWN), (Cell(4, 8), Action.UP),
    (Cell(0, 0), Action.DOWN), (Cell(14, 8), Action.RIGHT),
])
def test_step_blocked_at_edges(cell, action):
    assert GRID.target(cell, action) != cell
    assert not GRID.contains(GRID.target(cell, action))
    assert GRID.step(cell, action) == (cell, False)


def test_step_rejects_off_grid_start():
    with pytest.raises(ValueError):
        GRID.step(Cell(20, 0), Action.LEFT)


def test_smaller_grid_blocks_at_its_own_edge():
    grid = Grid(columns=3, rows=2)
    assert grid.step(Cell(2, 1), Action.RIGHT) == (Cell(2, 1), False)
    assert len(list(grid.cells())) == 6


def test_action_parse():
    assert Action.parse("up") is Action.UP
    assert Action.parse("Down") is Action.DOWN
    assert Action.parse(Action.LEFT) is Action.LEFT
    for bad in ("forward", "", None, 3):
        with pytest.raises(ValueError, match="expected one of: up, down, left, right"):
            Action.parse(bad)


def test_actions_order_and_deltas():
    assert ACTIONS == (Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT)
    assert [a.delta for a in ACTIONS] == [(0, 1), (0, -1), (-1, 0), (1, 0)]


@pytest.mark.parametrize("x, y", [(1.0, 2), (1, "2"), (True, 0), (0, False), (None, 0)])
def test_cell_rejects_non_int_coordinates(x, y):
    with pytest.raises(TypeError):
        Cell(x, y)


def test_cell_conversions_and_ordering():
    cell = Cell(3, 7)
    assert cell.as_list() == [3, 7]
    assert Cell.from_sequence([3, 7]) == cell
    assert Cell.from_sequence((3.0, 7.0)) == cell
    assert str(cell) == "(3, 7)"
    assert Cell(1, 9) < Cell(2, 0)
    assert hash(Cell(3, 7)) == hash(cell)
