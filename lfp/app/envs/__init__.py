"""Gymnasium environments of the grid's tasks over any driver (``docs/gymnasium.md``).

Importing this package registers ``lfp/PushPull-v0``, ``lfp/MoveToPos-v0`` and one id per task
file of ``lfp/data/tasks/`` (:mod:`lfp_baxter.lfp.app.envs.registration`); ``gymnasium.make("lfp_baxter.lfp.app.envs:lfp/PushPull-v0")``
imports it itself. :func:`run_policy` runs the LfP policy through an environment.
"""

from lfp_baxter.lfp.app.envs.grid_env import GRID_VIEW_SIZE, OBSERVATIONS, GridPuckEnv
from lfp_baxter.lfp.app.envs.policy_loop import run_policy
from lfp_baxter.lfp.app.envs.registration import env_id, register_shipped, register_task_file, registered_ids

__all__ = ["GRID_VIEW_SIZE", "OBSERVATIONS", "GridPuckEnv", "env_id", "register_task_file", "registered_ids",
           "run_policy"]

register_shipped()
