"""Where evaluation work runs: ``local`` (this process, or a fleet's child processes: today's
code, no Ray import) or ``ray`` (actors on a Ray cluster, :mod:`lfp.executors.ray_evaluation`).

Nothing here imports Ray at module level: ``lfp evaluate --executor local`` never loads it.
"""

from __future__ import annotations

EXECUTORS = ("local", "ray")

__all__ = ["EXECUTORS", "check_executor"]


def check_executor(name: str) -> str:
    """``name`` if it is an executor, else a ValueError naming the choices."""
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; expected one of {', '.join(EXECUTORS)}")
    return name
