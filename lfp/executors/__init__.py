"""Where evaluation work runs: ``local`` (this process, or a fleet's child processes: today's
code, no Ray import) or ``ray`` (actors on a Ray cluster, :mod:`lfp.executors.ray_evaluation`).

Nothing here imports Ray at module level: ``lfp evaluate --executor local`` never loads it.
"""

from __future__ import annotations

EXECUTORS = ("local", "ray")

__all__ = ["EXECUTORS"]
