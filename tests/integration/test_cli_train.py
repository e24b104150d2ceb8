"""``lfp train`` end to end on episodes the sim records: checkpoints, curves, summary, resume."""

import json

import cv2
import pytest

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.datasets.collect import collect
from lfp_baxter.lfp.datasets.episodes import EpisodeStore
from lfp_baxter.lfp.prednet import PredNetConfig, load_checkpoint
from lfp_baxter.lfp.training.sequences import predictor_episodes


def test_lfp_train_writes_a_checkpoint_per_predictor_and_keeps_fitting_ones(tmp_path, capsys):
    data, models = tmp_path / "data", tmp_path / "models"
    specs = [*predictor_episodes("up", "train"), *predictor_episodes("up", "val")]
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        collect(driver, EpisodeStore(data), specs, progress=False)
    args = ["train", "--data", str(data), "--out", str(models), "--predictors", "up", "--height", "12",
            "--width", "20", "--stack", "3,4", "--epochs", "2", "--samples-per-epoch", "8",
            "--threads", "1", "--no-progress"]
    assert main(args) == 0
    expected = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    _, sidecar = load_checkpoint(models / "up.safetensors", expect=expected)
    summary = json.loads((models / "training.json").read_text())
    assert summary["up"]["val_mse"] == sidecar["metadata"]["metrics"]["val_mse"]
    assert summary["up"]["copy_last_mse"] > 0 and summary["up"]["ratio"] > 0
    assert (models / "up.loss.png").stat().st_size > 0
    assert "ratio" in capsys.readouterr().out
    assert main(args) == 0  # a second run keeps the fitting checkpoint
    assert "kept the existing checkpoint" in capsys.readouterr().out
    assert main([*args[:-1], "--height", "16", "--no-progress"]) == 0  # another size: retrained
    assert "training again: " in (out := capsys.readouterr().out) and "differs from the expected 16x20" in out
    args = [*args[:-1], "--height", "16", "--no-progress"]
    assert main(args) == 0
    assert "kept the existing checkpoint" in capsys.readouterr().out
    # Another schedule, seed or architecture option asks for another network: trained again, saying why.
    assert main([*args, "--epochs", "3"]) == 0
    assert "its schedule differs: max_epochs 2 -> 3" in capsys.readouterr().out
    assert main([*args, "--epochs", "3", "--seed", "4"]) == 0
    assert "its schedule differs: seed 0 -> 4" in capsys.readouterr().out
    assert main([*args, "--epochs", "3", "--seed", "4", "--coordinates"]) == 0
    assert "coordinate_channels False != expected True" in capsys.readouterr().out
    assert main([*args, "--epochs", "3", "--seed", "4", "--coordinates"]) == 0
    assert "kept the existing checkpoint" in capsys.readouterr().out


def test_lfp_train_trains_again_when_the_data_changed(tmp_path, capsys):
    data, models = tmp_path / "data", tmp_path / "models"
    specs = [*predictor_episodes("up", "train"), *predictor_episodes("up", "val")]
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        collect(driver, EpisodeStore(data), specs, progress=False)
    args = ["train", "--data", str(data), "--out", str(models), "--predictors", "up", "--height", "12",
            "--width", "20", "--stack", "3,4", "--epochs", "1", "--samples-per-epoch", "4", "--threads", "1",
            "--no-progress"]
    assert main(args) == 0
    # One training frame altered (as if the episode had been recorded again, differently).
    frame = data / specs[0].name / "frame_0002.png"
    cv2.imwrite(str(frame), 255 - cv2.imread(str(frame)))
    capsys.readouterr()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "its training data differ: train_fingerprint" in out and "val_fingerprint" not in out


def test_lfp_train_refuses_unknown_predictors_and_missing_data(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "m"), "--predictors", "jump"]) == 2
    assert "unknown predictor 'jump'" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "m"), "--predictors", "up"]) == 2
    err = capsys.readouterr().err
    assert "7 episodes missing" in err and "primitive-up-train-col3" in err and "lfp collect" in err


def test_training_json_is_merged_and_a_failed_write_keeps_the_old_one(tmp_path):
    from lfp_baxter.lfp.training.models_folder import merge_training_summary

    path = tmp_path / "training.json"
    merge_training_summary(path, {"up": {"ratio": 0.5}})
    merge_training_summary(path, {"down": {"ratio": 0.4}})  # another lfp train in the same folder
    with pytest.raises(TypeError):
        merge_training_summary(path, {"left": {"ratio": object()}})
    assert json.loads(path.read_text()) == {"up": {"ratio": 0.5}, "down": {"ratio": 0.4}}
    assert [p.name for p in tmp_path.iterdir()] == ["training.json"]


def test_lfp_train_and_reproduces_workers_run_one_library_function(tmp_path, monkeypatch):
    # lfp train and every training worker of lfp reproduce call lfp_baxter.lfp.training.models_folder.train_models, with
    # the same request where they ask for the same training.
    import torch

    import lfp_baxter.lfp.training.models_folder
    from lfp_baxter.lfp.app.cli import build_parser
    from lfp_baxter.lfp.app.cli.train import train_request
    from lfp_baxter.lfp.app.reproduce import QUICK, train_jobs
    from lfp_baxter.lfp.app.reproduce.jobs import training_request
    from lfp_baxter.lfp.training.models_folder import TrainRequest
    from lfp_baxter.lfp.runtime.job_graph import _call

    calls = []
    monkeypatch.setattr(lfp_baxter.lfp.training.models_folder, "train_models", lambda request, progress=True: calls.append(request) or {})
    data, models = tmp_path / "data", tmp_path / "models"
    args = ["train", "--data", str(data), "--out", str(models), "--predictors", "up", "--epochs", "3"]
    assert main(args) == 0
    assert calls == [train_request(build_parser().parse_args(args))]
    assert calls[0].predictors == ("up",) and calls[0].schedule.max_epochs == 3 and calls[0].tasks == (
        "movetopos", "pushpull")
    threads = torch.get_num_threads()
    try:
        for job in train_jobs(data, models, QUICK):
            name = job.label.removeprefix("train ")
            assert job.command[1:4] == ["-m", "lfp_baxter.lfp.runtime.job_graph", "lfp_baxter.lfp.training.models_folder:train_worker"]
            calls.clear()
            assert _call(job.command[3:]) == 0  # what the worker process runs
            assert calls == [training_request(data, models, QUICK, name)]
            assert TrainRequest.from_dict(json.loads(json.dumps(calls[0].to_dict()))) == calls[0]
            # The very request lfp train makes of the recipe's options.
            recipe, task = QUICK.recipes[name], ["--task", name] if name in QUICK.tasks else []
            options = build_parser().parse_args(
                ["train", "--data", str(data), "--out", str(models), "--predictors", name, *task,
                 *recipe.train_arguments(), "--seed", str(QUICK.seed)])
            assert train_request(options) == calls[0]
    finally:
        torch.set_num_threads(threads)


def test_a_training_worker_reports_a_bad_request_as_lfp_train_does(tmp_path, capsys):
    from lfp_baxter.lfp.app.reproduce import QUICK
    from lfp_baxter.lfp.app.reproduce.jobs import training_request
    from lfp_baxter.lfp.training.models_folder import train_worker, worker_payload

    request = training_request(tmp_path / "none", tmp_path / "models", QUICK, "up")
    assert train_worker(worker_payload(request, threads=1)) == 2
    assert capsys.readouterr().err.startswith("lfp train: error: 7 episodes missing from ")
