"""A recording of the whole loop (lfp/evaluation/loop_recording.py with the sim driver's side), read back with
Rerun's reader: what it logged for each step must equal what the policy computed at that step."""

import json

import cv2
import numpy as np
import pytest
import rerun as rr
import torch

from lfp_baxter.core import recording as robot
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.core.recording import read_rows, summarise_recording
from lfp_baxter.lfp.evaluation import loop_recording as loop
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.core.grid import ACTIONS, Cell
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, LfPPolicy
from lfp_baxter.lfp.evaluation.trajectory import run_trajectory
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, save_checkpoint
from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder
from lfp_baxter.lfp.training.sequences import PREDICTORS
from lfp_baxter.lfp.tasks.catalogue import get_task
from lfp_baxter.lfp.observation.grid_view import GridView


class KeepingPolicy:
    """Passes an LfPPolicy's decisions through and keeps them."""

    def __init__(self, policy):
        self.policy, self.mode, self.metric = policy, policy.mode, policy.metric
        self.decisions = []

    def reset(self):
        self.policy.reset()

    def decide(self, image, puck_cell=None):
        self.decisions.append(self.policy.decide(image, puck_cell))
        return self.decisions[-1]


@pytest.fixture(scope="module")
def recorded_loop(tmp_path_factory):
    torch.manual_seed(1)
    config = PredNetConfig(channels=3, height=36, width=60, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    path = tmp_path_factory.mktemp("loop") / "loop.rrd"
    task = get_task("pushpull")
    with MujocoSimDriver() as driver, LoopRecorder.open(path, "test loop", driver, metrics=("mse",)) as recorder:
        view = GridView.from_camera(driver.describe()["camera"], 36, 60)
        policy = KeepingPolicy(LfPPolicy(PredNet(config).eval(), ActionPredictors([PredNet(config).eval() for _ in ACTIONS]),
                                         view, mode="sequence", metric="mse"))
        results = [run_trajectory(driver, policy, task, start, max_steps=3, recorder=recorder)
                   for start in task.starts[:2]]
    return path, results, policy.decisions


def _per_step(path, entity, component):
    return {r["step"]: r[component] for r in read_rows(path, entity) if r.get(component) is not None}


def test_the_logged_mses_and_actions_are_what_the_policy_computed(recorded_loop):
    path, results, decisions = recorded_loop
    steps = sum(r.steps for r in results)
    assert steps == len(decisions) >= 2
    logged = read_rows(path, loop.DECISION)
    assert [row["action"][0] for row in logged] == [a.value for r in results for a in r.actions]
    assert [row["action"][0] for row in logged] == [d.action.value for d in decisions]
    step_ids = [row["step"] for row in logged]
    assert step_ids == sorted(set(step_ids))  # one step each, in order
    for row, decision in zip(logged, decisions):
        for metric, scores in decision.scores_by_metric.items():  # both metrics, every action
            for action in ACTIONS:
                value = _per_step(path, loop.score_path(metric, action), "Scalars:scalars")[row["step"]]
                assert value == [scores[action.value]]
        runner_up = sorted(decision.scores.values())[1]
        assert row["margin"][0] == pytest.approx(runner_up - min(decision.scores.values()))
    cells = [(row["cell_before"], row["cell_after"]) for row in logged]
    assert cells == [(c.as_list(), n.as_list()) for r in results for c, n in zip(r.visited, r.visited[1:])]


def test_the_images_are_the_policys_own_and_laid_out_with_a_blueprint(recorded_loop):
    path, results, decisions = recorded_loop
    first_step = read_rows(path, loop.DECISION)[0]["step"]
    def image_at(entity):
        row = [r for r in read_rows(path, entity) if r["step"] == first_step][0]
        return cv2.imdecode(np.frombuffer(bytes(row["EncodedImage:blob"][0]), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]

    assert np.array_equal(image_at(loop.VIEW), loop._image(decisions[0].state_view))  # PNG: lossless
    assert np.array_equal(image_at(loop.EXPERT), loop._image(decisions[0].expert_prediction))
    for k, action in enumerate(ACTIONS):
        assert np.array_equal(image_at(loop.prediction_path(action)), loop._image(decisions[0].action_predictions[k]))
    entities = summarise_recording(path)
    for entity in (robot.CAMERA, robot.ARM_REMOVED, loop.VIEW, robot.JOINTS, robot.PUCK, robot.ARM_JOINTS,
                   "/world/baxter/visual_geometries/right_wrist/visual_0"):
        assert "/" + entity.strip("/") in entities, entity
    assert set(entities["/" + loop.VIEW]["timelines"]) == {robot.STEP, robot.TRAJECTORY, robot.SIM_TIME}
    assert len(rr.chunk.RrdReader(path).blueprints()) == 1
    outcomes = [r["TextLog:text"][0] for r in read_rows(path, loop.TRAJECTORY_LOG)]
    assert len(outcomes) == 2 * len(results) and outcomes[1].startswith("trajectory 0: ")


def _untrained_models(folder):
    torch.manual_seed(0)
    config = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    for name in PREDICTORS:
        save_checkpoint(folder / f"{name}.safetensors", PredNet(config), {"predictor": name})


def test_lfp_evaluate_records_and_lfp_view_summarises(tmp_path, capsys):
    _untrained_models(tmp_path / "models")
    path = tmp_path / "rec" / "evaluate.rrd"
    args = ["evaluate", "--models", str(tmp_path / "models"), "--out", str(tmp_path / "eval"), "--task", "movetopos",
            "--mode", "single", "--sample", "2", "--max-steps", "2", "--threads", "1", "--no-progress",
            "--record", str(path)]
    assert main(args) == 0
    lines = [json.loads(x) for x in (tmp_path / "eval" / "trajectories-movetopos-single.jsonl").read_text().splitlines()]
    logged = read_rows(path, loop.DECISION)
    assert [row["action"][0] for row in logged] == [a for line in lines for a in line["actions"]]
    scores = [s["mse-minus-change"] for line in lines for s in line["scores"]]
    right = _per_step(path, loop.score_path("mse-minus-change", "right"), "Scalars:scalars")
    assert [right[row["step"]][0] for row in logged] == [s["right"] for s in scores]
    capsys.readouterr()
    assert main(["view", str(path), "--summary"]) == 0
    assert "/predictions/expert" in capsys.readouterr().out


def test_a_recording_that_cannot_be_written_stops_the_run_before_it_starts(tmp_path, capsys):
    _untrained_models(tmp_path / "models")
    (tmp_path / "not-a-folder").write_text("x")
    args = ["evaluate", "--models", str(tmp_path / "models"), "--out", str(tmp_path / "eval"), "--task", "movetopos",
            "--sample", "1", "--no-progress", "--record", str(tmp_path / "not-a-folder" / "run.rrd")]
    assert main(args) == 2
    assert "cannot write the recording" in capsys.readouterr().err
    assert not list((tmp_path / "eval").glob("*.jsonl"))  # no trajectory ran
    assert main(["collect", "--out", str(tmp_path / "data"), "--record", str(tmp_path / "run.mp4")]) == 2
    assert "must end in .rrd" in capsys.readouterr().err
    assert not (tmp_path / "data").exists()
    assert main(["bridge", "--record", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_lfp_collect_records_the_human_and_the_robot_episodes(tmp_path):
    path = tmp_path / "collect.rrd"
    demo, primitive = "movetopos-demo-train-00-x0y0", "primitive-up-val-col7"  # 23 and 9 frames
    assert main(["collect", "--out", str(tmp_path / "data"), "--only", demo, primitive, "--no-progress",
                 "--record", str(path)]) == 0
    frames = read_rows(path, robot.CAMERA)
    logged = read_rows(path, loop.DECISION)
    texts = [row["TextLog:text"][0] for row in logged]
    assert texts[0].startswith(f"{demo} frame 0: start")
    assert f"{primitive} frame 1: up, puck at (7, 1)" in texts
    assert len(texts) == 23 + 9
    episodes = {row["trajectory"] for row in logged}
    assert episodes == {0, 1}
    # One camera frame per recorded frame: the human's as they are, the robot's before removal.
    camera_steps = {r["step"] for r in frames if r.get("EncodedImage:blob")}
    assert camera_steps == {row["step"] for row in logged}
    removed_steps = {r["step"] for r in read_rows(path, robot.ARM_REMOVED)}
    primitive_steps = {row["step"] for row in logged if row["trajectory"] == 1}
    assert removed_steps == primitive_steps  # arm removal only where the robot acts
