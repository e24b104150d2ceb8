"""Where evaluation work runs: ``local`` (this process, or a fleet's child processes: today's
code, no Ray import) or ``ray`` (actors on a Ray cluster, :mod:`lfp_baxter.lfp.runtime.executors.ray_evaluation`);
and where the job graph of ``lfp reproduce`` and the sweeps runs (:func:`lfp_baxter.lfp.runtime.job_graph.run_jobs`:
worker processes, or Ray tasks, :mod:`lfp_baxter.lfp.runtime.executors.ray_jobs`).

Nothing here imports Ray at module level: ``lfp evaluate --executor local`` never loads it.
"""

from __future__ import annotations

EXECUTORS = ("local", "ray")

__all__ = ["EXECUTORS"]
