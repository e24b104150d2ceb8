"""Task files: a task as data, read from TOML with errors that name the line.

A task file (``lfp/data/tasks/NAME.toml``; ``lfp/data/tasks/movetopos.toml`` is the paper's first task)::

    name = "centre"                      # lower case; names the task's expert predictor too
    description = "..."                  # optional

    [human]                              # optional: the moves the demonstrator can make
    moves = "four"                       # "four" (default: the robot's), "diagonal" (and the four
                                         # diagonal steps), "two-cell" (and two cells at once), or
                                         # a list of moves: ["up", "up+right", "right+right", ...]

    [[rule]]                             # the expert: the first rule whose region holds the
    x = [0, 6]                           # puck's cell gives the move (x, y: inclusive ranges,
    move = "right"                       # the whole grid where left out)

    [goal]                               # scoring only: where the task is done
    cells = [[7, 4]]                     # and/or regions = [{x = [14, 14], y = [5, 8]}]

    [evaluation]                         # optional
    starts = "all"                       # every non-goal cell the expert reaches a goal from,
                                         # or a list of cells

    [demonstrations]                     # the sim's human follows the rule from these starts
    train = [[0, 0], [3, 7]]
    val = [[12, 2]]

    [[demonstration]]                    # and/or a demonstration given as its cells
    split = "train"
    path = [[0, 8], [1, 8], [2, 8]]

Everything is checked when the file is read: an unknown key, a cell off the grid, a rule that
pushes the puck off the grid or loops, a step longer than the human can move, a start given twice,
a name another task has. The error is a :class:`TaskFileError` naming the file and the line.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

from lfp_baxter.core.grid import ACTIONS, GRID, Cell, HumanMove, move_between, parse_move
from lfp_baxter.lfp.tasks.model import (
    FOUR_MOVES,
    PRIMITIVE,
    TRAIN,
    VAL,
    Demonstration,
    Region,
    Rule,
    Task,
)
from lfp_baxter.lfp.tasks.toml_lines import TomlReader, read_toml

__all__ = ["TaskFileError", "load_task_file", "parse_task"]

_NAME = re.compile(r"[a-z][a-z0-9_-]*")
_RESERVED_NAMES = {"all", "actions", PRIMITIVE, *(a.value for a in ACTIONS)}  # predictor names too
_TOP_KEYS = {"name", "description", "human", "rule", "goal", "evaluation", "demonstrations", "demonstration"}
_MOVE_SETS: dict[str, frozenset[HumanMove]] = {
    "four": FOUR_MOVES,
    "diagonal": FOUR_MOVES | {parse_move(m) for m in ("up+right", "up+left", "down+right", "down+left")},
    "two-cell": FOUR_MOVES | {parse_move(m) for m in ("up+up", "down+down", "left+left", "right+right")},
}


class TaskFileError(ValueError):
    """A task file that cannot be used; the message names the file and the line."""


class _Reader(TomlReader):
    """A task file being checked: the values it writes, each named by its line."""

    def __init__(self, path: Path, text: str) -> None:
        super().__init__(path, text, TaskFileError)

    def cell(self, value, line: int | None) -> Cell:
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                    for v in value)):
            raise self.fail(line, f"{value!r} is not a cell: write it as [x, y] with whole numbers")
        cell = Cell(*value)
        if not GRID.contains(cell):
            raise self.fail(self.lines.of_cell(line, cell),
                            f"cell {cell} is off the {GRID.columns} x {GRID.rows} grid "
                            f"(x must be 0..{GRID.columns - 1}, y 0..{GRID.rows - 1})")
        return cell

    def cells(self, value, line: int | None, what: str) -> list[Cell]:
        if not isinstance(value, list) or not value:
            raise self.fail(line, f"{what} must be a non-empty list of cells [[x, y], ...], got {value!r}")
        return [self.cell(v, line) for v in value]

    def span(self, value, line: int | None, axis: str) -> tuple[int, int]:
        limit = GRID.columns if axis == "x" else GRID.rows
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                    for v in value)):
            raise self.fail(line, f"{axis} must be an inclusive range [low, high], got {value!r}")
        low, high = value
        if not 0 <= low <= high < limit:
            raise self.fail(line, f"{axis} = {value} leaves the {GRID.columns} x {GRID.rows} grid or is empty "
                                  f"({axis} runs 0..{limit - 1}, low <= high)")
        return low, high

    def region(self, data, line_of) -> Region:
        """A region from ``{x = [low, high], y = [low, high]}``; ``line_of(key)`` says where each
        key is written."""
        if not isinstance(data, dict):
            raise self.fail(line_of(None), f"a region is a table {{x = [low, high], y = [low, high]}}, got {data!r}")
        for name in data:
            if name not in ("x", "y"):
                raise self.fail(line_of(name), f"unknown key {name!r} in a region; expected x, y")
        return Region(**{axis: self.span(data[axis], line_of(axis), axis) for axis in ("x", "y") if axis in data})

    def move(self, value, line: int | None, human_moves: frozenset[HumanMove]) -> HumanMove:
        try:
            move = parse_move(value)
        except ValueError as error:
            raise self.fail(line, str(error)) from None
        if move not in human_moves:
            raise self.fail(line, f"move {move.value!r} is not one the human can make (its moves: "
                                  f"{_names(human_moves)}; set [human] moves)")
        return move


def _names(moves: Iterable[HumanMove]) -> str:
    return ", ".join(sorted(m.value for m in moves))


def load_task_file(path: str | Path) -> Task:
    """The task in the TOML file ``path``; a :class:`TaskFileError` naming the line otherwise."""
    path = Path(path)
    data, text = read_toml(path, "task file", TaskFileError)
    return parse_task(data, _Reader(path, text))


def parse_task(data: dict, reader: _Reader) -> Task:
    lines = reader.lines
    reader.check_keys(data, _TOP_KEYS, "", None, "the task file")

    name = data.get("name")
    if not isinstance(name, str) or not _NAME.fullmatch(name) or name in _RESERVED_NAMES:
        raise reader.fail(lines.of("", None, "name"),
                          f"name must be lower-case letters, digits, '-' or '_', starting with a letter, and "
                          f"none of {', '.join(sorted(_RESERVED_NAMES))}; got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise reader.fail(lines.of("", None, "description"), "description must be a string")

    human_moves = _human_moves(data.get("human", {}), reader)
    rules = _rules(data.get("rule"), reader, human_moves)
    goals = _goals(data.get("goal"), reader)
    _check_rules_reach_goals(rules, goals, reader, name)

    def expert_path(start: Cell) -> tuple[Cell, ...]:
        return Task(name, goals, (), rules).expert_path(start)

    def reaches_goal(cell: Cell) -> bool:
        try:
            expert_path(cell)
        except ValueError:
            return False
        return True

    starts = _starts(data.get("evaluation", {}), reader, goals, reaches_goal)
    demonstrations = _demonstrations(data, reader, goals, human_moves, expert_path, reaches_goal)
    return Task(name=name, goals=goals, starts=starts, rules=rules, demonstrations=demonstrations,
                human_moves=human_moves, description=description, source=str(reader.path))


def _human_moves(human, reader: _Reader) -> frozenset[HumanMove]:
    lines = reader.lines
    if not isinstance(human, dict):
        raise reader.fail(lines.of("", None, "human"), "[human] must be a table")
    reader.check_keys(human, {"moves"}, "human", None, "[human]")
    value = human.get("moves", "four")
    line = lines.of("human", None, "moves")
    if isinstance(value, str):
        if value not in _MOVE_SETS:
            raise reader.fail(line, f"moves = {value!r}: expected one of {', '.join(_MOVE_SETS)} or a list of moves")
        return _MOVE_SETS[value]
    if not isinstance(value, list) or not value:
        raise reader.fail(line, f"moves must name a set ({', '.join(_MOVE_SETS)}) or list moves, got {value!r}")
    moves = set()
    for item in value:
        try:
            moves.add(parse_move(item))
        except ValueError as error:
            raise reader.fail(line, str(error)) from None
    return frozenset(moves)


def _rules(rules, reader: _Reader, human_moves: frozenset[HumanMove]) -> tuple[Rule, ...]:
    lines = reader.lines
    if not isinstance(rules, list) or not rules:
        raise reader.fail(None, "no [[rule]]: the expert needs at least one (x, y ranges and a move)")
    parsed = []
    for index, rule in enumerate(rules):
        line = lines.of("rule", index)
        if not isinstance(rule, dict):
            raise reader.fail(line, "each [[rule]] must be a table")
        reader.check_keys(rule, {"x", "y", "move"}, "rule", index, "a [[rule]]")
        if "move" not in rule:
            raise reader.fail(line, "this [[rule]] has no move")
        where = reader.region({k: v for k, v in rule.items() if k != "move"},
                              lambda key, index=index: lines.of("rule", index, key))
        move = reader.move(rule["move"], lines.of("rule", index, "move"), human_moves)
        parsed.append(Rule(where, move, line))
    return tuple(parsed)


def _goals(goal, reader: _Reader) -> frozenset[Cell]:
    lines = reader.lines
    if not isinstance(goal, dict):
        raise reader.fail(lines.of("goal", None), "no [goal]: give cells = [[x, y], ...] and/or regions")
    reader.check_keys(goal, {"cells", "regions"}, "goal", None, "[goal]")
    cells: set[Cell] = set()
    if "cells" in goal:
        cells |= set(reader.cells(goal["cells"], lines.of("goal", None, "cells"), "[goal] cells"))
    regions = goal.get("regions", [])
    regions_line = lines.of("goal", None, "regions")
    if not isinstance(regions, list):
        raise reader.fail(regions_line, "regions must be a list of {x = [low, high], y = [low, high]}")
    for region in regions:
        cells |= set(reader.region(region, lambda key: regions_line).cells())
    if not cells:
        raise reader.fail(lines.of("goal", None), "the goal holds no cell")
    return frozenset(cells)


def _check_rules_reach_goals(rules: tuple[Rule, ...], goals: frozenset[Cell], reader: _Reader, name: str) -> None:
    """No rule may push the puck off the grid, and no walk of the expert may loop."""
    def first_rule(cell: Cell) -> Rule | None:
        return next((r for r in rules if r.where.contains(cell)), None)

    for cell in GRID.cells():
        if cell in goals:
            continue
        rule = first_rule(cell)
        if rule is None:
            continue
        target, moved = GRID.step(cell, rule.move)
        if not moved:
            raise reader.fail(rule.line, f"from {cell} the move {rule.move.value} leaves the grid "
                                         f"({GRID.columns} x {GRID.rows}); narrow this rule's x / y")
    for cell in GRID.cells():
        seen = [cell]
        while seen[-1] not in goals and (rule := first_rule(seen[-1])) is not None:
            nxt = GRID.step(seen[-1], rule.move)[0]
            if nxt in seen:
                loop = " -> ".join(str(c) for c in seen[seen.index(nxt):] + [nxt])
                raise reader.fail(rule.line, f"the expert of {name!r} loops: {loop}")
            seen.append(nxt)


def _starts(evaluation, reader: _Reader, goals: frozenset[Cell], reaches_goal) -> tuple[Cell, ...]:
    lines = reader.lines
    if not isinstance(evaluation, dict):
        raise reader.fail(lines.of("evaluation", None), "[evaluation] must be a table")
    reader.check_keys(evaluation, {"starts"}, "evaluation", None, "[evaluation]")
    value = evaluation.get("starts", "all")
    line = lines.of("evaluation", None, "starts")
    if value == "all":
        starts = tuple(c for c in GRID.cells() if c not in goals and reaches_goal(c))
        if not starts:
            raise reader.fail(lines.of("rule", 0), "the expert reaches a goal from no cell: there is nothing to evaluate")
        return starts
    if isinstance(value, str):
        raise reader.fail(line, f"starts = {value!r}: give \"all\" or a list of cells")
    starts = reader.cells(value, line, "starts")
    _check_starts(starts, reader, line, goals, reaches_goal, "evaluation start")
    return tuple(starts)


def _check_starts(starts: list[Cell], reader: _Reader, line, goals, reaches_goal, what: str) -> None:
    seen = set()
    for start in starts:
        where = reader.lines.of_cell(line, start)
        if start in seen:
            raise reader.fail(where, f"{what} {start} is given twice")
        if start in goals:
            raise reader.fail(where, f"{what} {start} is a goal: there is nothing to do from it")
        if not reaches_goal(start):
            raise reader.fail(where, f"{what} {start}: no rule takes the expert from it to a goal")
        seen.add(start)


def _demonstrations(data: dict, reader: _Reader, goals, human_moves, expert_path, reaches_goal
                    ) -> tuple[Demonstration, ...]:
    lines = reader.lines
    by_start = data.get("demonstrations", {})
    if not isinstance(by_start, dict):
        raise reader.fail(lines.of("", None, "demonstrations"), "[demonstrations] must be a table of train / val starts")
    reader.check_keys(by_start, {TRAIN, VAL}, "demonstrations", None, "[demonstrations]")
    found: list[Demonstration] = []
    for split in (TRAIN, VAL):
        if split not in by_start:
            continue
        line = lines.of("demonstrations", None, split)
        starts = reader.cells(by_start[split], line, f"[demonstrations] {split}")
        _check_starts(starts, reader, line, goals, reaches_goal, f"{split} demonstration start")
        found += [Demonstration(split, expert_path(s)) for s in starts]
    explicit = data.get("demonstration", [])
    if not isinstance(explicit, list):
        raise reader.fail(lines.of("", None, "demonstration"), "[[demonstration]] must be an array of tables")
    for index, item in enumerate(explicit):
        line = lines.of("demonstration", index)
        if not isinstance(item, dict):
            raise reader.fail(line, "each [[demonstration]] must be a table")
        reader.check_keys(item, {"split", "path"}, "demonstration", index, "a [[demonstration]]")
        split = item.get("split")
        if split not in (TRAIN, VAL):
            raise reader.fail(lines.of("demonstration", index, "split") or line,
                              f"split must be {TRAIN!r} or {VAL!r}, got {split!r}")
        path_line = lines.of("demonstration", index, "path") or line
        cells = reader.cells(item.get("path"), path_line, "a demonstration's path")
        if len(cells) < 2:
            raise reader.fail(path_line, "a demonstration's path needs at least two cells")
        for a, b in zip(cells, cells[1:]):
            step_line = lines.of_cell(path_line, b)
            try:
                move = move_between(a, b) if a != b else None
            except ValueError:
                move = None
            if move is None or move not in human_moves:
                raise reader.fail(step_line, f"the step {a} -> {b} is not a move the human can make "
                                             f"(its moves: {_names(human_moves)})")
        if cells[-1] not in goals:
            raise reader.fail(path_line, f"this demonstration ends at {cells[-1]}, which is no goal")
        if any(c in goals for c in cells[:-1]):
            raise reader.fail(path_line, "this demonstration passes a goal before its end")
        found.append(Demonstration(split, tuple(cells)))
    for split in (TRAIN, VAL):
        splits = [d for d in found if d.split == split]
        if not splits:
            raise reader.fail(None, f"no {split} demonstration: give [demonstrations] {split} = [[x, y], ...] "
                                    "or a [[demonstration]] with that split")
        starts = [d.start for d in splits]
        for start in starts:
            if starts.count(start) > 1:  # two episodes of one split would get the same name
                raise reader.fail(lines.of("demonstrations", None, split) or lines.of("demonstration", 0),
                                  f"two {split} demonstrations start at {start}")
    return tuple(found)

