"""Recipe files: a reproduction's settings as data, read from TOML with errors that name the line.

A recipe file (``lfp/data/recipes/NAME.toml``; ``lfp/data/recipes/full.toml`` is ``lfp reproduce``'s default,
``lfp/data/recipes/quick.toml`` its ``--quick`` smoke run)::

    description = "..."          # optional
    human_arm = "both"           # any field of ReproduceConfig but its recipes (lfp_baxter.lfp.app.reproduce.config);
    max_steps = 50               # one left out keeps the dataclass's default

    [expert]                     # how every task's expert is built and trained
    window = 5                   # frames per training window (nt)
    [expert.model]               # lfp_baxter.lfp.prednet.PredNetConfig: stack_sizes, height, width, ...
    stack_sizes = [3, 16, 32]    # r_stack_sizes: the same unless given
    [expert.schedule]            # lfp_baxter.lfp.training.predictor.TrainConfig but seed and device (the run's, above)
    learning_rate = 3e-3         # learning_rate_after_drop: a tenth of it unless given

    [actions]                    # the four action predictors, as [expert]

Every key is checked when the file is read: an unknown one, a value of the wrong type, a setting
the configuration refuses. The error is a :class:`RecipeFileError` naming the file, the line and
the field.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from lfp_baxter.lfp.prednet import PredNetConfig
from lfp_baxter.lfp.app.reproduce.config import Recipe, ReproduceConfig
from lfp_baxter.lfp.training.sequences import is_expert, predictors_for
from lfp_baxter.lfp.tasks.toml_lines import TomlReader, read_toml
from lfp_baxter.lfp.training.predictor import TrainConfig

__all__ = ["RECIPES_DIR", "RecipeFileError", "load_recipe", "load_recipe_file", "recipe_files"]

#: Where the recipe files live (inside the package, so an installed wheel has them too).
RECIPES_DIR = Path(__file__).resolve().parents[2] / "data" / "recipes"

_GROUPS = {"expert": "every task's expert", "actions": "the four action predictors"}
_RUN_ONLY = ("seed", "device")  # set once for the run, not per predictor


class RecipeFileError(ValueError):
    """A recipe file that cannot be used; the message names the file, the line and the field."""


def recipe_files() -> dict[str, Path]:
    """The recipe files under ``lfp/data/recipes/``, by file stem."""
    return {p.stem: p for p in sorted(RECIPES_DIR.glob("*.toml"))}


def load_recipe(name_or_path: str | Path) -> ReproduceConfig:
    """The reproduction ``lfp/data/recipes/NAME.toml`` (or the recipe file at a path) describes."""
    text = str(name_or_path)
    if text in recipe_files():
        return load_recipe_file(recipe_files()[text])
    path = Path(text)
    if path.suffix != ".toml":
        raise RecipeFileError(f"no recipe {text!r}; known: {', '.join(recipe_files())} (or a recipe file's path)")
    return load_recipe_file(path)


def load_recipe_file(path: str | Path) -> ReproduceConfig:
    """The reproduction the TOML file ``path`` describes; a :class:`RecipeFileError` naming the
    line and field otherwise."""
    path = Path(path)
    data, text = read_toml(path, "recipe file", RecipeFileError)
    reader = TomlReader(path, text, RecipeFileError)
    run_fields = {f.name: f for f in dataclasses.fields(ReproduceConfig) if f.name != "recipes"}
    reader.check_keys(data, {"description", *run_fields, *_GROUPS}, "", None, "the recipe file")
    if not isinstance(data.get("description", ""), str):
        raise reader.fail(reader.lines.of("", None, "description"), "description must be a string")
    run = {name: _value(reader, "", name, data[name], run_fields[name].type) for name in run_fields if name in data}
    groups = {}
    for group, what in _GROUPS.items():
        if not isinstance(data.get(group), dict):
            raise reader.fail(reader.lines.of(group, None), f"no [{group}] table: the recipe of {what}")
        groups[group] = _recipe(reader, group, data[group])

    def config(**settings) -> ReproduceConfig:
        tasks = settings.get("tasks", _default(run_fields["tasks"]))
        return ReproduceConfig(recipes={name: groups["expert" if is_expert(name) else "actions"]
                                        for name in predictors_for(tasks)}, **settings)

    for name, value in run.items():  # each setting on its own first: an error names its line
        try:
            config(**{name: value})
        except ValueError as error:
            raise reader.fail(reader.lines.of("", None, name), f"{name}: {error}") from None
    try:
        return config(**run)
    except ValueError as error:  # settings that do not go together
        raise reader.fail(None, str(error)) from None


def _recipe(reader: TomlReader, group: str, data: dict) -> Recipe:
    reader.check_keys(data, ("window", "model", "schedule"), group, None, f"[{group}]")
    for table in ("model", "schedule"):
        if not isinstance(data.get(table), dict):
            raise reader.fail(reader.lines.of(group, None), f"no [{group}.{table}] table")
    window = _value(reader, group, "window", data["window"], "int") if "window" in data \
        else _default(_field(Recipe, "window"))
    model = _fields(reader, f"{group}.model", data["model"], PredNetConfig, ())
    model.setdefault("r_stack_sizes", model.get("stack_sizes"))
    for field in dataclasses.fields(PredNetConfig):
        if model.get(field.name) is None and _default(field) is dataclasses.MISSING:
            raise reader.fail(reader.lines.of(f"{group}.model", None), f"{group}.model.{field.name} is missing")
    schedule = _fields(reader, f"{group}.schedule", data["schedule"], TrainConfig, _RUN_ONLY)
    learning_rate = schedule.get("learning_rate", _default(_field(TrainConfig, "learning_rate")))
    schedule.setdefault("learning_rate_after_drop", learning_rate / 10)  # as lfp train has it
    try:
        built_model = PredNetConfig(**model)
    except ValueError as error:
        raise reader.fail(reader.lines.of(f"{group}.model", None), f"[{group}.model]: {error}") from None
    try:
        built_schedule = TrainConfig(**schedule)
    except ValueError as error:
        raise reader.fail(reader.lines.of(f"{group}.schedule", None), f"[{group}.schedule]: {error}") from None
    if window < 2:
        raise reader.fail(reader.lines.of(group, None, "window"), f"{group}.window must be at least 2, got {window}")
    return Recipe(built_model, built_schedule, window)


def _fields(reader: TomlReader, table: str, data: dict, kind: type, refused: tuple[str, ...]) -> dict:
    """``data`` checked against the fields of the dataclass ``kind`` (but ``refused``)."""
    fields = {f.name: f for f in dataclasses.fields(kind) if f.name not in refused}
    for name in refused:
        if name in data:
            raise reader.fail(reader.lines.of(table, None, name), f"{table}.{name}: {name} is the run's, for every "
                                                                  "predictor: set it at the top of the file")
    reader.check_keys(data, fields, table, None, f"[{table}]")
    return {name: _value(reader, table, name, value, fields[name].type) for name, value in data.items()}


def _field(kind: type, name: str) -> dataclasses.Field:
    return next(f for f in dataclasses.fields(kind) if f.name == name)


def _default(field: dataclasses.Field):
    return field.default_factory() if field.default_factory is not dataclasses.MISSING else field.default


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


#: A field's type (as its dataclass writes it) -> the check of a TOML value, what to call it, and
#: the value the field takes.
_TYPES = {
    "int": (_whole, "a whole number", int),
    "float": (_number, "a number", float),
    "bool": (lambda v: isinstance(v, bool), "true or false", bool),
    "str": (lambda v: isinstance(v, str), "a string", str),
    "int | None": (_whole, "a whole number", int),
    "tuple[int, ...]": (lambda v: isinstance(v, list) and all(map(_whole, v)), "a list of whole numbers", tuple),
    "tuple[str, ...]": (lambda v: isinstance(v, list) and all(isinstance(s, str) for s in v), "a list of strings",
                        tuple),
    "tuple[float, ...] | None": (lambda v: isinstance(v, list) and all(map(_number, v)), "a list of numbers",
                                 lambda v: tuple(float(x) for x in v)),
}


def _value(reader: TomlReader, table: str, name: str, value, annotation):
    type_name = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
    check, what, convert = _TYPES[type_name]
    if not check(value):
        field = f"{table}.{name}" if table else name
        raise reader.fail(reader.lines.of(table, None, name), f"{field} must be {what}, got {value!r}")
    return convert(value)
