"""``lfp evaluate`` end to end: checkpoints -> policy -> sim driver -> JSON lines and summary."""

import json

import torch

from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, save_checkpoint
from lfp_baxter.lfp.training.sequences import PREDICTORS


def test_lfp_evaluate_writes_trajectories_and_the_papers_figures(tmp_path, capsys):
    torch.manual_seed(0)
    config = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    for name in PREDICTORS:  # untrained networks: the wiring is under test, not the skill
        save_checkpoint(tmp_path / "models" / f"{name}.safetensors", PredNet(config), {"predictor": name})
    out = tmp_path / "eval"
    args = ["evaluate", "--models", str(tmp_path / "models"), "--out", str(out), "--task", "movetopos",
            "--driver", "sim+kinematic", "--sample", "3", "--max-steps", "3", "--threads", "1", "--no-progress"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metric"] == "mse-minus-change"
    figures = summary["tasks"]["movetopos"]
    assert set(figures) == {"sequence", "single"}
    assert "correct_single_image_action_rate" in figures["single"]
    for mode in ("sequence", "single"):
        lines = (out / f"trajectories-movetopos-{mode}.jsonl").read_text().splitlines()
        assert len(lines) == figures[mode]["trajectories"] >= 3
        first = json.loads(lines[0])
        assert first["mode"] == mode and len(first["actions"]) <= 3 and len(first["scores"]) == len(first["actions"])
    assert "evaluate movetopos single: success" in capsys.readouterr().out
    assert main(args) == 0  # rerun: the logs are rewritten, not appended to
    assert len((out / "trajectories-movetopos-single.jsonl").read_text().splitlines()) == figures["single"]["trajectories"]


def test_lfp_evaluate_names_a_missing_checkpoint(tmp_path, capsys):
    assert main(["evaluate", "--models", str(tmp_path), "--out", str(tmp_path / "e")]) == 2
    assert "up.safetensors" in capsys.readouterr().err


def test_lfp_evaluate_and_reproduce_refuse_a_device_that_is_not_there(tmp_path, capsys):
    if torch.cuda.is_available():
        bad = "tpu"
        expected = "--device must be cpu or cuda"
    else:
        bad = "cuda"
        expected = "no CUDA device is available here"
    assert main(["evaluate", "--models", str(tmp_path), "--out", str(tmp_path / "e"), "--device", bad]) == 2
    assert expected in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--device", bad]) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before any work


def test_the_committed_predictors_run_right_after_setup(tmp_path, capsys):
    # docs/results/models: the reference run's six checkpoints, shipped with the repository.
    from pathlib import Path

    models = Path(__file__).resolve().parents[2] / "docs" / "results" / "models"
    out = tmp_path / "eval"
    args = ["evaluate", "--models", str(models), "--out", str(out), "--task", "all", "--mode", "single",
            "--driver", "sim+kinematic", "--sample", "6", "--max-steps", "30", "--threads", "1", "--no-progress"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())["tasks"]
    # A handful of starts, the puck placed without the arm: the reference predictors get every one right.
    for task in ("movetopos", "pushpull"):
        assert summary[task]["single"]["trajectories"] >= 6
        assert summary[task]["single"]["success_rate"] == 1.0
        assert summary[task]["single"]["correct_single_image_action_rate"] == 1.0
