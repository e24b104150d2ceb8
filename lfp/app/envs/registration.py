"""The Gymnasium ids of the tasks: one per task file, registered when :mod:`lfp_baxter.lfp.app.envs` is imported.

Gymnasium 1.x loads no plugins of its own accord (its entry-point discovery went in 1.0), so a
user either imports ``lfp_baxter.lfp.app.envs`` before ``gymnasium.make("lfp/PushPull-v0")`` or names the
module in the id: ``gymnasium.make("lfp_baxter.lfp.app.envs:lfp/PushPull-v0")``.

An id is ``lfp/NAME-v0``, NAME the task file's stem in CamelCase: each ``-`` or ``_`` separated
word capitalised, the paper's two tasks spelt as the paper spells them (``movetopos`` ->
``MoveToPos``, ``pushpull`` -> ``PushPull``): ``lfp/data/tasks/pushpull-two-cell-odd.toml`` is
``lfp/PushPullTwoCellOdd-v0``. A task file elsewhere gets its id from :func:`register_task_file`.
"""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym

from lfp_baxter.lfp.tasks.catalogue import get_task, task_files

__all__ = ["ENTRY_POINT", "NAMESPACE", "env_id", "register_task_file", "registered_ids"]

NAMESPACE = "lfp"
ENTRY_POINT = "lfp_baxter.lfp.app.envs.grid_env:GridPuckEnv"
_PAPER_WORDS = {"movetopos": "MoveToPos", "pushpull": "PushPull"}
_REGISTERED: dict[str, str] = {}  # id -> the task it makes (a shipped task's name, or a file's path)


def env_id(task_name: str) -> str:
    """The id of the task file (or task) named ``task_name``: ``lfp/CamelCase-v0``."""
    words = [w for w in re.split(r"[-_]", task_name) if w]
    if not words:
        raise ValueError(f"no id for the task name {task_name!r}")
    return f"{NAMESPACE}/{''.join(_PAPER_WORDS.get(w, w[:1].upper() + w[1:]) for w in words)}-v0"


def _register(env: str, task: str) -> str:
    known = _REGISTERED.get(env)
    if known is not None and known != task:
        raise ValueError(f"{env} is already the task {known}; give the task file {task} another name")
    if known is None:
        gym.register(id=env, entry_point=ENTRY_POINT, kwargs={"task": task})
        _REGISTERED[env] = task
    return env


def register_task_file(path: str | Path) -> str:
    """Register the task in the file ``path`` (any folder) under ``lfp/NAME-v0`` from its task's
    name; its id. A bad file fails here, naming the line (``lfp_baxter.lfp.tasks.files``)."""
    task = get_task(Path(path))
    return _register(env_id(task.name), str(Path(path).resolve()))


def registered_ids() -> dict[str, str]:
    """Every registered id and the task it makes."""
    return dict(_REGISTERED)


def register_shipped() -> None:
    """One id per file of ``lfp/data/tasks/`` (by the file's stem; the environment loads it by name)."""
    for stem in task_files():
        _register(env_id(stem), stem)
