"""The Gymnasium environments (lfp/app/envs/) on the real MuJoCo sim: Gymnasium's own checker, the
ids, the rules of an episode, a driver error, the grid view, and the LfP policy run through an
environment giving the trajectories lfp_baxter.lfp.evaluation.evaluate gives.

Most tests share one environment on ``sim+kinematic`` (the sim's puck placed without arm motion:
check_env resets it a dozen times, which costs seconds more with the arm); one episode runs with
real arm motion (test_with_the_arm_the_grid_view_is_the_networks_view_and_close_closes)."""

import dataclasses
import json
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

from lfp_baxter.core.grid import ACTIONS, Cell
from lfp_baxter.lfp.policy.checkpoint_policy import CheckpointPolicy
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.app.envs import env_id, register_task_file, registered_ids, run_policy  # registers the ids
from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.lfp.tasks.catalogue import get_task, task_files
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult
from lfp_baxter.lfp.observation.grid_view import GridView, darkest_cell

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "docs" / "results" / "models"  # the reference run's checkpoints, shipped
MAX_STEPS = 4


@pytest.fixture(scope="module")
def kin_env():
    """lfp/PushPull-v0 on the kinematic sim, as a user makes it (Gymnasium's wrappers included)."""
    torch.set_num_threads(1)
    env = gym.make("lfp/PushPull-v0", driver="sim+kinematic", max_steps=MAX_STEPS, render_mode="rgb_array")
    yield env
    env.close()


def _checked(env):
    """check_env on the unwrapped env, every warning it gives an error. Its render and close checks
    build new environments from the spec (a sim each); the render check runs here on ``env``
    itself, the close check in test_with_the_arm_the_grid_view_is_the_networks_view_and_close_closes."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True, skip_close_check=True)
        if env.unwrapped.render_mode is not None:
            env_render_passive_checker(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_gymnasiums_checker_passes_and_render_gives_the_camera_frame(kin_env):
    _checked(kin_env)
    env = kin_env.unwrapped
    assert env.action_space == gym.spaces.Discrete(4)
    assert env.observation_space == gym.spaces.Box(0, 255, (480, 640, 3), np.uint8)
    image, _ = kin_env.reset(options={"start": (3, 2)})
    frame = kin_env.render()
    last = env.last_observation
    assert np.array_equal(image, last.image) and image is not last.image
    assert frame.shape == image.shape and np.array_equal(frame, last.raw_image)  # before arm removal


def test_every_task_file_has_its_id_and_the_module_syntax_registers_them():
    assert registered_ids()["lfp/PushPull-v0"] == "pushpull"
    assert registered_ids()["lfp/MoveToPos-v0"] == "movetopos"
    assert {env_id(stem) for stem in task_files()} <= set(gym.registry)
    assert env_id("pushpull-two-cell-odd") == "lfp/PushPullTwoCellOdd-v0"
    assert env_id("movetopos-diagonal") == "lfp/MoveToPosDiagonal-v0"
    # A fresh interpreter: Gymnasium alone knows no lfp id (it loads no plugins); the module
    # syntax imports lfp_baxter.lfp.app.envs, which loads neither torch nor MuJoCo, and a bad driver is named.
    script = (
        "import sys, gymnasium as gym\n"
        "assert 'lfp/PushPull-v0' not in gym.registry\n"
        "try:\n"
        "    gym.make('lfp_baxter.lfp.app.envs:lfp/PushPull-v0', driver='robot9000')\n"
        "except ValueError as error:\n"
        "    print('refused:', error)\n"
        "print('lfp/MoveToPos-v0' in gym.registry, 'torch' in sys.modules, 'mujoco' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "refused: unknown driver 'robot9000'" in done.stdout
    assert done.stdout.strip().endswith("True False False")


def test_a_task_file_elsewhere_gets_its_id(tmp_path):
    text = (ROOT / "lfp" / "data" / "tasks" / "centre.toml").read_text().replace('name = "centre"', 'name = "my-centre"')
    (tmp_path / "mine.toml").write_text(text)
    assert register_task_file(tmp_path / "mine.toml") == "lfp/MyCentre-v0"
    assert gym.spec("lfp/MyCentre-v0").kwargs == {"task": str((tmp_path / "mine.toml").resolve())}
    with pytest.raises(ValueError, match="unknown observation 'pixels'"):  # refused before a sim starts
        gym.make("lfp/MyCentre-v0", observation="pixels")


def test_an_episode_ends_at_the_goal_with_its_reward_or_at_the_step_limit(kin_env):
    env = kin_env.unwrapped
    task = get_task("pushpull")
    start = Cell(2, 2)
    _, info = kin_env.reset(options={"start": start})
    assert info["cell"] == (2, 2) and info["true_cell"] == (2, 2) and info["steps"] == 0
    assert env.goal == task.expert_path(start)[-1] and "goal" not in info  # the scorer's, not the agent's
    for move in task.expert_moves(start):
        _, reward, terminated, truncated, info = kin_env.step(ACTIONS.index(move))
    assert (reward, terminated, truncated) == (1.0, True, False)
    assert info["cell"] == (env.goal.x, env.goal.y) == info["true_cell"] and info["steps"] == 2 and info["moved"]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    # Away from the goal: truncated after max_steps, no reward; up into the top edge is blocked.
    kin_env.reset(options={"start": (3, 7)})
    outcomes = [kin_env.step(0) for _ in range(MAX_STEPS)]
    assert [o[1:4] for o in outcomes] == [(0.0, False, False)] * (MAX_STEPS - 1) + [(0.0, False, True)]
    assert [o[4]["cell"] for o in outcomes] == [(3, 8)] * MAX_STEPS
    assert [o[4]["moved"] for o in outcomes] == [True] + [False] * (MAX_STEPS - 1)
    # A seeded reset draws the same evaluation start; the starts drawn are the task's.
    drawn = [kin_env.reset(seed=seed)[1]["start"] for seed in (7, 7, 8, 9)]
    assert drawn[0] == drawn[1] and all(Cell(*s) in task.starts for s in drawn) and len(set(drawn)) > 1


def test_bad_input_is_refused_naming_the_problem(kin_env):
    with pytest.raises(ValueError, match=r"off the 15 x 9 grid"):
        kin_env.reset(options={"start": (15, 0)})
    with pytest.raises(ValueError, match=r"\(0, 2\) is a goal of 'pushpull'"):
        kin_env.reset(options={"start": (0, 2)})
    with pytest.raises(ValueError, match="unknown reset option"):
        kin_env.reset(options={"begin": (1, 1)})
    kin_env.reset(options={"start": (3, 2)})
    with pytest.raises(ValueError, match=r"invalid action 4: expected 0..3 \(0 up, 1 down, 2 left, 3 right\)"):
        kin_env.unwrapped.step(4)
    with pytest.raises(ValueError, match="max_steps must be a whole number >= 1"):
        gym.make("lfp/PushPull-v0", max_steps=0)
    with pytest.raises(ValueError, match="unknown driver 'robot9000'"):
        gym.make("lfp/PushPull-v0", driver="robot9000")


def test_a_driver_error_ends_the_episode_truncated_and_the_next_reset_recovers(kin_env):
    env = kin_env.unwrapped
    driver = env.driver
    kin_env.reset(options={"start": (3, 2)})
    kept = driver.config
    driver.config = dataclasses.replace(kept, placement_tolerance_m=1e-9)  # every real motion now "misses"
    try:
        _, reward, terminated, truncated, info = kin_env.step(2)
    finally:
        driver.config = kept
    assert (reward, terminated, truncated) == (0.0, False, True)
    assert info["error"].startswith("MotionError: ") and "not within 0 mm" in info["error"]
    assert not info["robot_fault"] and driver.state.value == "error"
    _, info = kin_env.reset(options={"start": (3, 2)})
    assert driver.state.value == "active" and info["error"] is None
    assert kin_env.step(2)[4]["cell"] == (2, 2)


@pytest.mark.parametrize("mode, starts", [("single", [(3, 2), (12, 6)]), ("sequence", [(11, 5)])])
def test_the_lfp_policy_through_the_env_makes_the_trajectories_of_lfp_evaluate(kin_env, mode, starts):
    env = kin_env.unwrapped
    task = env.task
    policy = CheckpointPolicy(MODELS, mode, PolicyConfig())(env.driver, task)
    through_env = [run_policy(kin_env, policy, start) for start in starts]
    direct = evaluate(env.driver, policy, task, [Cell(*s) for s in starts], max_steps=MAX_STEPS, progress=False)
    assert [r.to_dict() for r in through_env] == [r.to_dict() for r in direct]  # cells, actions, scores, verdict
    assert all(r.steps >= 1 and r.true_cells for r in through_env)
    line = json.loads(through_env[0].to_json())  # the JSON line lfp evaluate writes
    assert TrajectoryResult.from_dict(line).to_dict() == direct[0].to_dict()


def test_with_the_arm_the_grid_view_is_the_networks_view_and_close_closes():
    env = gym.make("lfp/MoveToPos-v0", driver="sim", observation="grid", max_steps=3)
    inner = env.unwrapped
    try:
        assert inner.observation_space == gym.spaces.Box(0.0, 1.0, (3, 36, 60), np.float32)
        view, info = env.reset(options={"start": (13, 7)})
        expected = GridView.from_camera(inner.driver.describe()["camera"], 36, 60)(inner.last_observation.image)
        assert np.array_equal(view, expected) and view in inner.observation_space
        assert darkest_cell(view) == Cell(13, 7) == Cell(*info["cell"])
        view, reward, terminated, truncated, info = env.step(3)  # right, by the arm
        assert darkest_cell(view) == Cell(14, 7) == Cell(*info["cell"]) == Cell(*info["true_cell"])
        assert (reward, terminated, truncated) == (0.0, False, False)
        assert env.step(0)[1:3] == (1.0, True)  # up into the goal (14, 8)
        assert env.render() is None  # no render_mode
    finally:
        env.close()
    env.close()  # again: nothing
    assert inner.driver.state.value == "closed"
    with pytest.raises(Exception, match="not active"):
        inner.driver.observe()
