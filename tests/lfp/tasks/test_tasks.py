import pytest

from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell
from lfp_baxter.lfp.tasks.catalogue import (
    TASKS,
    EpisodeSpec,
    all_episodes,
    demonstration_episodes,
    get_episode,
    get_task,
    primitive_episodes,
)

MOVETOPOS = TASKS["movetopos"]
PUSHPULL = TASKS["pushpull"]


def by_split(specs, split):
    return [s for s in specs if s.split == split]


# ---- tasks


def test_start_counts_and_goals():
    assert len(MOVETOPOS.starts) == 134
    assert len(PUSHPULL.starts) == 112
    assert MOVETOPOS.goals == {Cell(14, 8)}
    upper_goals = {Cell(14, y) for y in (5, 6, 7, 8)}
    assert PUSHPULL.goals == upper_goals | {Cell(0, y) for y in (0, 1, 2, 3)}
    for task in TASKS.values():
        assert len(set(task.starts)) == len(task.starts)
        assert not set(task.starts) & task.goals
        assert all(GRID.contains(c) for c in task.starts)


def test_pushpull_starts_skip_middle_row():
    assert {c.y for c in PUSHPULL.starts} == {0, 1, 2, 3, 5, 6, 7, 8}


@pytest.mark.parametrize("task", TASKS.values(), ids=TASKS.keys())
def test_every_expert_path_is_one_cell_steps_to_a_goal(task):
    for start in task.starts:
        path = task.expert_path(start)
        actions = task.expert_moves(start)
        assert path[0] == start
        assert task.is_goal(path[-1])
        assert not any(task.is_goal(c) for c in path[:-1])
        assert len(actions) == len(path) - 1 == task.ground_truth_length(start)
        for cell, action, nxt in zip(path, actions, path[1:]):
            assert GRID.step(cell, action) == (nxt, True)
        # No detours: the length is the Manhattan distance to the goal the expert reaches.
        goal = path[-1]
        assert len(actions) == abs(goal.x - start.x) + abs(goal.y - start.y)
        if task is PUSHPULL:  # pushpull's expert never leaves the start's row
            assert {c.y for c in path} == {start.y}


@pytest.mark.parametrize("task, start, length", [
    (MOVETOPOS, Cell(0, 0), 22), (MOVETOPOS, Cell(14, 0), 8), (MOVETOPOS, Cell(13, 8), 1),
    (PUSHPULL, Cell(3, 6), 11), (PUSHPULL, Cell(3, 2), 3), (PUSHPULL, Cell(14, 0), 14),
])
def test_ground_truth_lengths(task, start, length):
    assert task.ground_truth_length(start) == length


def test_expert_rules():
    assert MOVETOPOS.expert_move(Cell(0, 0)) is Action.RIGHT
    assert MOVETOPOS.expert_move(Cell(13, 8)) is Action.RIGHT
    assert MOVETOPOS.expert_move(Cell(14, 0)) is Action.UP
    assert MOVETOPOS.expert_move(Cell(14, 8)) is None
    path = (Cell(12, 7), Cell(13, 7), Cell(14, 7), Cell(14, 8))
    assert MOVETOPOS.expert_path(Cell(12, 7)) == path
    assert PUSHPULL.expert_move(Cell(0, 5)) is Action.RIGHT
    assert PUSHPULL.expert_move(Cell(14, 3)) is Action.LEFT
    assert PUSHPULL.expert_move(Cell(0, 3)) is None
    assert PUSHPULL.expert_move(Cell(14, 8)) is None
    assert PUSHPULL.expert_moves(Cell(2, 1)) == (Action.LEFT, Action.LEFT)


def test_goal_is_its_own_path():
    assert MOVETOPOS.expert_path(Cell(14, 8)) == (Cell(14, 8),)
    assert MOVETOPOS.ground_truth_length(Cell(14, 8)) == 0


def test_pushpull_middle_row_has_no_expert():
    for x in range(GRID.columns):
        cell = Cell(x, 4)
        assert PUSHPULL.expert_move(cell) is None
        with pytest.raises(ValueError, match=r"\(%d, 4\)" % x):
            PUSHPULL.expert_path(cell)


def test_off_grid_cells_are_rejected():
    for task in TASKS.values():
        with pytest.raises(ValueError, match=r"\(15, 3\)"):
            task.expert_move(Cell(15, 3))
        with pytest.raises(ValueError, match=r"\(-1, 0\)"):
            task.expert_path(Cell(-1, 0))


def test_get_task():
    assert get_task("pushpull") is PUSHPULL
    with pytest.raises(ValueError, match="movetopos, pushpull"):
        get_task("stack")


# ---- episode specifications


def test_movetopos_demonstrations():
    specs = demonstration_episodes("movetopos")
    train_starts = [Cell(0, 0), Cell(0, 6), Cell(6, 3), Cell(10, 1)]
    assert [s.start for s in by_split(specs, "train")] == train_starts
    assert [s.start for s in by_split(specs, "val")] == [Cell(3, 7), Cell(12, 4)]
    assert len(specs) == 6
    for s in specs:
        assert (s.kind, s.task, s.action) == ("demonstration", "movetopos", None)
        assert s.cells == MOVETOPOS.expert_path(s.start)
        assert s.actions == MOVETOPOS.expert_moves(s.start)
    assert specs[0].name == "movetopos-demo-train-00-x0y0"


def test_pushpull_demonstrations():
    specs = demonstration_episodes("pushpull")
    assert len(specs) == 6
    train, val = by_split(specs, "train"), by_split(specs, "val")
    assert sorted(s.start.y for s in train) == [1, 3, 5, 7]
    assert sorted(s.start.y for s in val) == [2, 6]
    for s in specs:
        assert (s.kind, s.task, s.action) == ("demonstration", "pushpull", None)
        row = {c.y for c in s.cells}
        assert row == {s.start.y}
        if s.start.y < 4:  # right to left across the whole row
            assert s.start.x == 14 and s.cells[-1] == Cell(0, s.start.y)
            assert set(s.actions) == {Action.LEFT}
        else:  # left to right across the whole row
            assert s.start.x == 0 and s.cells[-1] == Cell(14, s.start.y)
            assert set(s.actions) == {Action.RIGHT}
        assert len(s.actions) == 14
        assert s.cells == PUSHPULL.expert_path(s.start)
    demonstrated_rows = {c.y for s in specs for c in s.cells}
    assert 0 not in demonstrated_rows and 8 not in demonstrated_rows and 4 not in demonstrated_rows


def test_unknown_task_demonstrations():
    with pytest.raises(ValueError, match="known tasks"):
        demonstration_episodes("primitive")


def test_primitives():
    specs = primitive_episodes(edges=False)
    assert len(specs) == 12
    expected = {
        # action: (train lines, val line, moves)
        Action.RIGHT: ({2, 6}, 4, 14), Action.LEFT: ({2, 6}, 4, 14),
        Action.UP: ({3, 11}, 7, 8), Action.DOWN: ({3, 11}, 7, 8),
    }
    for action, (train_lines, val_line, moves) in expected.items():
        runs = primitive_episodes(action, edges=False)
        assert primitive_episodes(action.value, edges=False) == runs
        assert len(runs) == 3 and all(s in specs for s in runs)
        horizontal = action in (Action.LEFT, Action.RIGHT)
        line = (lambda s: s.start.y) if horizontal else (lambda s: s.start.x)
        assert {line(s) for s in by_split(runs, "train")} == train_lines
        assert [line(s) for s in by_split(runs, "val")] == [val_line]
        for s in runs:
            assert (s.kind, s.task, s.action) == ("primitive", "primitive", action.value)
            assert s.actions == (action,) * moves
            # Full run across the grid: from one edge to the opposite one.
            assert not GRID.contains(GRID.target(s.cells[0], _opposite(action)))
            assert not GRID.contains(GRID.target(s.cells[-1], action))
    assert get_episode("primitive-right-val-row4").cells[0] == Cell(0, 4)
    assert get_episode("primitive-down-val-col7").cells[0] == Cell(7, 8)


def test_edge_primitives_push_into_the_edge_and_the_puck_stays():
    edges = [s for s in primitive_episodes() if "-edge-" in s.name]
    assert len(edges) == 16 and set(primitive_episodes()) == set(primitive_episodes(edges=False)) | set(edges)
    for action in ACTIONS:
        runs = [s for s in edges if s.action == action.value]
        assert [s.split for s in runs] == ["train"] * 3 + ["val"]
        horizontal = action in (Action.LEFT, Action.RIGHT)
        full_lines = {s.start.y if horizontal else s.start.x for s in primitive_episodes(action, edges=False)}
        assert not {s.start.y if horizontal else s.start.x for s in runs} & full_lines  # other lines
        for s in runs:
            assert s.actions == (action,) * 5 and len(s.cells) == 6
            moved = [GRID.step(c, a)[1] for c, a in zip(s.cells, s.actions)]
            assert moved == [True, True, False, False, False]  # reaches the edge, then blocked three times
            assert s.cells[2] == s.cells[3] == s.cells[4] == s.cells[5]
            assert not GRID.contains(GRID.target(s.cells[-1], action))
    assert get_episode("primitive-down-train-edge-col6").cells == (Cell(6, 2), Cell(6, 1)) + (Cell(6, 0),) * 4


def _opposite(action):
    return {Action.UP: Action.DOWN, Action.DOWN: Action.UP,
            Action.LEFT: Action.RIGHT, Action.RIGHT: Action.LEFT}[action]


def test_all_episodes_order_names_and_cells():
    specs = all_episodes()
    assert len(specs) == 6 + 6 + 12 + 16
    demos = demonstration_episodes("movetopos") + demonstration_episodes("pushpull")
    assert specs == demos + primitive_episodes()
    names = [s.name for s in specs]
    assert len(set(names)) == len(names)
    for s in specs:
        assert s.start == s.cells[0]
        assert len(s.cells) == len(s.actions) + 1
        assert all(a in ACTIONS for a in s.actions)
        for cell, action, nxt in zip(s.cells, s.actions, s.cells[1:]):
            # every move moves the puck, but the edge runs' pushes into the edge
            assert GRID.step(cell, action) == (nxt, "-edge-" not in s.name or nxt != cell), s.name
        assert s.name.replace("-", "").isalnum()
        assert get_episode(s.name) == s


def test_get_episode_unknown():
    with pytest.raises(ValueError, match="unknown episode"):
        get_episode("movetopos-demo-train-99")


def test_episode_spec_validation():
    cells, actions = (Cell(0, 0), Cell(1, 0)), (Action.RIGHT,)
    EpisodeSpec("ok", "primitive", "primitive", "right", "train", cells, actions)
    with pytest.raises(ValueError, match="one more cell"):
        EpisodeSpec("short", "primitive", "primitive", "right", "train", cells, actions * 2)
    with pytest.raises(ValueError, match="kind"):
        EpisodeSpec("k", "dream", "primitive", "right", "train", cells, actions)
    with pytest.raises(ValueError, match="split"):
        EpisodeSpec("s", "primitive", "primitive", "right", "test", cells, actions)
    for bad in ("../up", "a/b", ".hidden", ""):
        with pytest.raises(ValueError, match="episode name"):
            EpisodeSpec(bad, "primitive", "primitive", "right", "train", cells, actions)
