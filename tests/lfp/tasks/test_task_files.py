"""Task files: the shipped ones, and bad ones whose errors name the line."""

import textwrap

import pytest

from lfp_baxter.core.grid import Action, Cell, Move, parse_move
from lfp_baxter.lfp.tasks.files import TaskFileError, load_task_file
from lfp_baxter.lfp.tasks.catalogue import TASKS, demonstration_episodes, get_task, task_files, task_reference

GOOD = """\
name = "corner"
[[rule]]
x = [0, 13]
move = "right"
[[rule]]
x = [14, 14]
move = "up"
[goal]
cells = [[14, 8]]
[demonstrations]
train = [[0, 0], [3, 4]]
val = [[5, 8]]
"""


def write(tmp_path, text, name="task.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def error_of(tmp_path, text) -> str:
    with pytest.raises(TaskFileError) as caught:
        load_task_file(write(tmp_path, text))
    return str(caught.value)


def test_shipped_task_files_load():
    assert set(task_files()) >= {"movetopos", "pushpull", "centre", "movetopos-diagonal", "pushpull-two-cell"}
    for name in task_files():
        task = get_task(name)
        assert task.name == name
        assert task.starts and task.demonstrations
        for start in task.starts:  # every start reaches one of the task's goals
            assert task.is_goal(task.expert_path(start)[-1])


def test_centre_task_moves_x_then_y():
    centre = get_task("centre")
    assert centre.goals == {Cell(7, 4)}
    assert len(centre.starts) == 134
    assert centre.expert_path(Cell(5, 1)) == (Cell(5, 1), Cell(6, 1), Cell(7, 1), Cell(7, 2), Cell(7, 3), Cell(7, 4))
    assert centre.expert_path(Cell(9, 8))[:3] == (Cell(9, 8), Cell(8, 8), Cell(7, 8))
    assert not centre.human_has_other_moves


def test_a_human_that_steps_diagonally():
    task = get_task("movetopos-diagonal")
    assert task.human_has_other_moves
    assert task.expert_move(Cell(0, 0)) == Move(1, 1)
    assert task.expert_path(Cell(0, 0))[:3] == (Cell(0, 0), Cell(1, 1), Cell(2, 2))
    # The robot needs two actions per diagonal step: the ground truth counts them.
    assert task.ground_truth_length(Cell(0, 0)) == 22 == TASKS["movetopos"].ground_truth_length(Cell(0, 0))
    assert task.expert_first_actions(Cell(0, 0)) == {Action.UP, Action.RIGHT}
    # No deviation: every diagonal waypoint visited, whichever action came first.
    up_first = [Cell(12, 6), Cell(12, 7), Cell(13, 7), Cell(13, 8), Cell(14, 8)]
    right_first = [Cell(12, 6), Cell(13, 6), Cell(13, 7), Cell(14, 7), Cell(14, 8)]
    assert task.follows_expert(Cell(12, 6), up_first)
    assert task.follows_expert(Cell(12, 6), right_first)
    detour = [Cell(12, 6), Cell(13, 6), Cell(14, 6), Cell(14, 7), Cell(14, 8)]  # misses (13, 7)
    assert not task.follows_expert(Cell(12, 6), detour)
    specs = demonstration_episodes(task)
    assert specs[0].actions[0] == Move(1, 1) and specs[0].actions[0].value == "up+right"


def test_a_human_that_moves_two_cells():
    task = get_task("pushpull-two-cell")
    assert task.expert_moves(Cell(9, 6)) == (parse_move("right+right"), parse_move("right+right"), Action.RIGHT)
    assert task.ground_truth_length(Cell(9, 6)) == 5


def test_the_paper_tasks_are_their_files():
    assert TASKS["movetopos"].source.endswith("lfp/data/tasks/movetopos.toml")
    assert task_reference(TASKS["pushpull"]) == "pushpull"


def test_a_task_by_path_is_found_by_name_after(tmp_path):
    task = get_task(write(tmp_path, GOOD))
    assert get_task("corner") is task
    assert task_reference(task) == str(tmp_path / "task.toml")
    assert [s.name for s in demonstration_episodes("corner")] == [
        "corner-demo-train-00-x0y0", "corner-demo-train-01-x3y4", "corner-demo-val-00-x5y8"]


def test_another_file_with_a_known_name_is_refused(tmp_path):
    with pytest.raises(ValueError, match="two tasks named 'pushpull'"):
        get_task(write(tmp_path, GOOD.replace('"corner"', '"pushpull"'), "other.toml"))


@pytest.mark.parametrize("change, line, message", [
    (("cells = [[14, 8]]", "cells = [[15, 8]]"), 9, r"cell \(15, 8\) is off the 15 x 9 grid"),
    (("train = [[0, 0], [3, 4]]", "train = [[0, 0], [3]]"), 11, r"\[3\] is not a cell"),
    (("x = [0, 13]", "x = [0, 14]"), 2, r"from \(14, 0\) the move right leaves the grid"),
    (("move = \"up\"", "move = \"up+up\""), 7, r"move 'up\+up' is not one the human can make"),
    (("move = \"up\"", "move = \"upward\""), 7, r"unknown move 'upward'"),
    (("train = [[0, 0], [3, 4]]", "train = [[0, 0], [0, 0]]"), 11, r"train demonstration start \(0, 0\) is given twice"),
    (("train = [[0, 0], [3, 4]]", "train = [[0, 0], [14, 8]]"), 11, r"\(14, 8\) is a goal"),
    (("[goal]", "[goals]"), 8, r"unknown key 'goals' in the task file"),
    (("name = \"corner\"", "name = \"Up\""), 1, r"name must be lower-case"),
    (("name = \"corner\"", "name = \"up\""), 1, r"none of .*up"),
])
def test_bad_task_files_name_the_line(tmp_path, change, line, message):
    text = GOOD.replace(*change)
    assert text != GOOD
    error = error_of(tmp_path, text)
    assert f"task.toml line {line}:" in error
    assert __import__("re").search(message, error), error


def test_a_step_longer_than_the_human_can_move(tmp_path):
    text = GOOD + textwrap.dedent("""\
        [[demonstration]]
        split = "train"
        path = [[10, 8],
                [11, 8],
                [13, 8], [14, 8]]
        """)
    error = error_of(tmp_path, text)
    assert "task.toml line 17:" in error
    assert "the step (11, 8) -> (13, 8) is not a move the human can make" in error


def test_a_rule_that_loops_and_bad_toml(tmp_path):
    looping = GOOD.replace('[[rule]]\nx = [14, 14]\nmove = "up"',
                           '[[rule]]\nx = [14, 14]\ny = [0, 3]\nmove = "up"\n[[rule]]\nx = [14, 14]\ny = [4, 7]\n'
                           'move = "down"')
    assert "loops" in error_of(tmp_path, looping)
    duplicate = error_of(tmp_path, "name = 'again'\n" + GOOD)  # a duplicate key: tomllib names its line
    assert "not valid TOML" in duplicate and "line 2" in duplicate


def test_unknown_task_lists_the_known_ones():
    with pytest.raises(ValueError, match="known tasks: movetopos, pushpull.*centre"):
        get_task("stack")
