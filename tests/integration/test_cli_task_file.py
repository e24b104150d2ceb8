"""A new task from a task file alone: ``lfp collect / train / evaluate / reproduce --task FILE``."""

import json
import textwrap
from dataclasses import replace

from lfp_baxter.core.output_folder import MARK
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.app.reproduce import QUICK, evaluate_jobs, train_jobs
from lfp_baxter.lfp.training.models_folder import TrainRequest

# A small task of its own (no code knows it): push the puck down column 2 to the bottom row.
TASK = """\
    name = "column-two-down"
    [[rule]]
    x = [2, 2]
    y = [1, 8]
    move = "down"
    [goal]
    cells = [[2, 0]]
    [evaluation]
    starts = [[2, 2], [2, 3]]
    [demonstrations]
    train = [[2, 3]]
    val = [[2, 2]]
    """


def test_a_task_file_goes_through_collect_train_and_evaluate(tmp_path, capsys):
    task = tmp_path / "column.toml"
    task.write_text(textwrap.dedent(TASK))
    data, models, out = tmp_path / "data", tmp_path / "models", tmp_path / "eval"
    common = ["--task", str(task)]
    assert main(["collect", "--out", str(data), "--driver", "sim+kinematic", "--kind", "demonstration",
                 *common, "--no-progress"]) == 0
    recorded = sorted(p.name for p in data.iterdir())
    assert recorded == [MARK, "column-two-down-demo-train-00-x2y3", "column-two-down-demo-val-00-x2y2"]
    assert main(["train", "--data", str(data), "--out", str(models), *common, "--predictors", "column-two-down",
                 "--stack", "3,4", "--height", "12", "--width", "20", "--window", "3", "--epochs", "2",
                 "--samples-per-epoch", "4", "--threads", "1", "--no-progress"]) == 0
    assert json.loads((models / "training.json").read_text())["column-two-down"]["epochs_run"] == 2
    # The four action predictors come from elsewhere (here: untrained ones of the same shape).
    from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, save_checkpoint

    config = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    for action in ("up", "down", "left", "right"):
        save_checkpoint(models / f"{action}.safetensors", PredNet(config), {"predictor": action})
    assert main(["evaluate", "--models", str(models), "--out", str(out), *common, "--mode", "single",
                 "--driver", "sim+kinematic", "--max-steps", "2", "--threads", "1", "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())["tasks"]
    assert summary["column-two-down"]["single"]["trajectories"] == 2
    lines = (out / "trajectories-column-two-down-single.jsonl").read_text().splitlines()
    assert [json.loads(line)["start"] for line in lines] == [[2, 2], [2, 3]]
    assert [json.loads(line)["ground_truth_length"] for line in lines] == [2, 3]
    assert (out / "heatmap-column-two-down-single.png").stat().st_size > 0


def test_a_bad_task_file_fails_before_any_work_naming_its_line(tmp_path, capsys):
    task = tmp_path / "bad.toml"
    task.write_text(textwrap.dedent(TASK).replace("cells = [[2, 0]]", "cells = [[2, 9]]"))
    assert main(["collect", "--out", str(tmp_path / "data"), "--task", str(task)]) == 2
    assert "bad.toml line 7: cell (2, 9) is off the 15 x 9 grid" in capsys.readouterr().err
    assert not (tmp_path / "data").exists()


def test_reproduce_on_a_task_file_passes_it_to_every_worker(tmp_path):
    task = tmp_path / "column.toml"
    task.write_text(textwrap.dedent(TASK))
    config = QUICK.with_tasks([str(task)])
    assert config.tasks == (str(task),)
    assert config.predictors == ("column-two-down", "up", "down", "left", "right")
    # Each training worker gets its request (lfp_baxter.lfp.training.models_folder.train_worker): the expert's names the file.
    train = {job.label: TrainRequest.from_dict(json.loads(job.command[-1])["request"])
             for job in train_jobs(tmp_path / "d", tmp_path / "m", config)}
    assert train["train column-two-down"].tasks == (str(task),) and str(task) not in train["train up"].tasks
    evaluations = evaluate_jobs(tmp_path / "m", tmp_path / "o", config, None)
    assert {job.label for job in evaluations} >= {"evaluate column-two-down sequence (mse-minus-change)",
                                                   "evaluate column-two-down single (mse-minus-change)"}
    assert all(str(task) in job.command for job in evaluations)
    # Every evaluation recovers as the config says (untried by default; none: the paper's loop).
    assert all(job.command[job.command.index("--recovery") + 1] == "untried" for job in evaluations)
    plain = evaluate_jobs(tmp_path / "m", tmp_path / "o", replace(config, recovery="none"), None)
    assert all(job.command[job.command.index("--recovery") + 1] == "none" for job in plain)
    # The paper's tasks go by name.
    assert QUICK.with_tasks(["movetopos"]).tasks == ("movetopos",)
