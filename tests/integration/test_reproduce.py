"""``lfp reproduce --quick`` end to end on the MuJoCo sim (real arm motion): the smoke run CI makes."""

import json
from pathlib import Path

import cv2
import pytest

from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.policy.action_selection import METRICS
from lfp_baxter.lfp.app.reproduce import FULL, QUICK, ReproduceConfig
from lfp_baxter.lfp.training.sequences import PREDICTORS
from lfp_baxter.lfp.tasks.catalogue import TASKS, all_episodes

MODE_KEYS = {"trajectories", "success_rate", "no_deviation_rate", "extra_steps", "room"}  # room: the drift record's
TASK_KEYS = {"sequence", "single", "correct_single_image_action_rate", "first_state"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--out", str(out), "--record", str(out / "run.rrd")]) == 0
    return out


def test_the_recording_holds_the_collection_and_every_evaluation_run(quick_run):
    import rerun as rr

    from lfp_baxter.core.recording import read_rows

    path = quick_run / "run.rrd"
    runs = 1 + len(TASKS) * 2 * (1 + len(QUICK.compare_metrics))  # collect + task x mode x metric
    assert len(rr.chunk.RrdReader(path).recordings()) == runs
    assert not (quick_run / "run.rrd.partial").exists()
    # Every evaluated step is in it, as the JSON lines have it.
    logs = sorted((quick_run / "evaluation").glob("*/*/trajectories-*.jsonl"))
    actions = [a for log in logs for line in log.read_text().splitlines() for a in json.loads(line)["actions"]]
    logged = [row["action"][0] for row in read_rows(path, "log/decision") if row.get("cell_before")]
    assert sorted(logged) == sorted(actions) and len(actions) > 0


def test_metrics_json_holds_every_figure_and_each_rate_agrees_with_the_trajectory_logs(quick_run):
    metrics = json.loads((quick_run / "metrics.json").read_text())
    assert {"tasks", "predictors", "timing_s", "config"} <= set(metrics)
    assert set(metrics["tasks"]) == set(TASKS)
    for task, figures in metrics["tasks"].items():
        assert set(figures) == TASK_KEYS
        for mode in ("sequence", "single"):
            assert set(figures[mode]) == MODE_KEYS
            assert 0.0 <= figures[mode]["success_rate"] <= 1.0
            log = quick_run / "evaluation" / QUICK.metric / f"{task}-{mode}" / f"trajectories-{task}-{mode}.jsonl"
            lines = [json.loads(line) for line in log.read_text().splitlines()]
            assert len(lines) == figures[mode]["trajectories"] > 0
            assert figures[mode]["success_rate"] == sum(line["success"] for line in lines) / len(lines)
            assert all(len(line["actions"]) <= QUICK.max_steps for line in lines)
            # the nominal room: every decision's view checked, nothing corrected, no start lost
            room = figures[mode]["room"]
            assert room["corrections"] == {} and room["faults"] == 0 and room["lost_after_change"] == 0
            assert all(len(line.get("checks", [])) <= len(line["scores"]) for line in lines)  # one a decision
            assert any(line.get("checks") for line in lines)
            assert room["camera_residual_px_max"] < 1.0
        assert set(figures["first_state"]) == {"success_correct", "success_incorrect", "failure_correct",
                                               "failure_incorrect"}
    assert set(metrics["predictors"]) == set(PREDICTORS)
    for figures in metrics["predictors"].values():
        assert figures["ratio"] == pytest.approx(figures["val_mse"] / figures["copy_last_mse"])
    timing = metrics["timing_s"]
    assert {"collect", "train", "evaluate", "train_and_evaluate", "total"} <= set(timing)
    assert timing["total"] >= timing["collect"] + timing["train_and_evaluate"]
    assert timing["train_and_evaluate"] >= max(timing["train"], timing["evaluate"])
    for name in PREDICTORS:
        assert metrics["config"]["recipes"][name] == QUICK.recipes[name].to_dict()
    assert metrics["errors"] == []
    assert set(metrics["metric_comparison"]) == set(QUICK.compare_metrics)
    for task, check in metrics["prediction_check"].items():
        assert set(check["expert_nearest_true_outcome_by_row"]) == {str(c.y) for c in TASKS[task].starts}
        assert set(check["first_action_correct"]) == set(METRICS)  # every metric's choice from every start
    assert set(metrics["prediction_check"]) == set(TASKS)
    assert metrics["run"] == {"recovery": QUICK.recovery, "motion": "arm", "robot_images": "removed",
                              "normalisation": "flat-field"}  # lfp train's default room, stored with the models
    seen = metrics["cells_seen_vs_true"]  # the camera saw every cell where the sim had the puck
    assert seen["mismatches"] == 0 and seen["compared"] > 0
    assert set(seen["by_metric"]) == {QUICK.metric, *QUICK.compare_metrics}


def test_even_the_smoke_runs_predictors_learn(quick_run):
    # Floors a broken pipeline (data, training, read-out or policy) would miss.
    metrics = json.loads((quick_run / "metrics.json").read_text())
    for action in ("up", "down", "left", "right"):
        assert metrics["predictors"][action]["ratio"] < 1.0, action  # better than copying the last frame
    # The smoke recipe's predictors are weak (three starts, 12 steps): the closed loop must reach a
    # goal somewhere, and from the true images the comparison must choose right most of the time.
    assert max(figures[mode]["success_rate"] for figures in metrics["tasks"].values()
               for mode in ("sequence", "single")) > 0.0
    assert metrics["prediction_check"]["movetopos"]["first_action_correct"][QUICK.metric] > 0.5
    assert metrics["prediction_check"]["movetopos"]["actions_nearest_own_outcome"] > 0.5


def test_report_and_pictures_are_written(quick_run):
    report = (quick_run / "report.md").read_text()
    assert "## Table I" in report and "## Table II" in report and "| 100.0 |" in report  # the paper's column
    for task in TASKS:
        for mode in ("sequence", "single"):
            heatmap = cv2.imread(str(quick_run / f"heatmap-{task}-{mode}.png"))
            assert heatmap is not None and heatmap.shape[1] == 15 * 40 + 1
            assert f"(heatmap-{task}-{mode}.png)" in report
    strips = sorted(quick_run.glob("strip-*.png"))
    assert {p.name.split("-")[1] for p in strips} == set(TASKS)
    for strip in strips:
        assert cv2.imread(str(strip)) is not None and f"({strip.name})" in report


def test_the_workers_train_with_the_reproductions_recipes(quick_run):
    from dataclasses import asdict, replace

    from lfp_baxter.lfp.prednet import load_checkpoint
    from lfp_baxter.lfp.training.sequences import is_expert

    for name in PREDICTORS:
        recipe = QUICK.recipes[name]
        _, sidecar = load_checkpoint(quick_run / "models" / f"{name}.safetensors", expect=recipe.model)
        schedule = replace(recipe.schedule, seed=QUICK.seed)
        assert sidecar["metadata"]["train"] == {**asdict(schedule), "window_lengths": []}
        data = sidecar["metadata"]["training_data"]
        assert data["window_length"] == recipe.window
        assert data["human_arm"] == (QUICK.human_arm if is_expert(name) else "keep")


def test_a_second_run_resumes_every_stage_and_gives_the_same_figures(quick_run, capsys):
    # The same command again, into the same folder: the data, the six checkpoints and every
    # evaluation's finished starts still match what is asked, so all are kept (nothing is recorded,
    # trained or run again) and every figure comes out as the first run's. (That a training with
    # the same seed gives the same weights, byte for byte: tests/integration/test_ray_jobs.py.)
    logs = {path: path.read_text() for path in (quick_run / "evaluation").glob("*/*/trajectories-*.jsonl")}
    assert len(logs) == 4 * (1 + len(QUICK.compare_metrics))
    first = json.loads((quick_run / "metrics.json").read_text())
    capsys.readouterr()
    assert main(["reproduce", "--quick", "--out", str(quick_run)]) == 0
    err = capsys.readouterr().err
    assert f"0 episodes recorded, {len(all_episodes(list(QUICK.tasks)))} already complete" in err
    assert all(f"train {name}: kept the existing checkpoint" in err for name in PREDICTORS)
    for log, text in logs.items():
        lines = text.count("\n")
        assert f"{lines} of {lines} starts kept" in (log.parent / "evaluate.log").read_text(), log
        assert log.read_text() == text
    second = json.loads((quick_run / "metrics.json").read_text())
    for key in ("tasks", "prediction_check", "metric_comparison", "predictors", "errors"):
        assert first[key] == second[key], key
    assert first["errors"] == []


def test_the_full_default_keeps_the_papers_protocol_on_the_cpu():
    for name in ("movetopos", "pushpull"):  # the experts: the paper's nt = 5 windows, batch 4, 64 samples
        recipe = FULL.recipes[name]
        assert recipe.window == 5 and recipe.schedule.batch_size == 4 and recipe.schedule.samples_per_epoch == 64
    assert FULL.starts_per_task == 0 and FULL.compare_starts_per_task == 0  # every start, both metrics
    assert FULL.max_steps == 50 and FULL.driver == "sim" and FULL.compare_metrics == ("mse",)
    with pytest.raises(ValueError, match="unknown metric"):
        ReproduceConfig(recipes=FULL.recipes, metric="l1")
    with pytest.raises(ValueError, match="need a recipe for each predictor"):
        ReproduceConfig(recipes={"up": FULL.recipes["up"]})
    with pytest.raises(ValueError, match="unknown human-arm option"):
        ReproduceConfig(recipes=FULL.recipes, human_arm="blur")


def test_metrics_json_counts_where_the_seen_cells_differ_from_the_true_ones(tmp_path, monkeypatch):
    # The stages faked (no robot, no network): one evaluated step whose true cell differs from
    # the seen one must be counted, in its group and in all, and named in report.md.
    import lfp_baxter.lfp.app.reproduce as reproduce
    from lfp_baxter.core.grid import Action, Cell
    from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

    def result(task, mode, metric, true_after):
        start, after = Cell(0, 0), Cell(1, 0)
        return TrajectoryResult(task=task, mode=mode, metric=metric, start=start, visited=[start, after],
                                actions=[Action.RIGHT], scores=[{}], success=False, steps=1, ground_truth_length=3,
                                deviated=False, extra_steps=None, first_action_correct=True,
                                true_cells=[start, true_after])

    metrics_run = [QUICK.metric, *QUICK.compare_metrics]
    results = {m: [result(t, mode, m, Cell(2, 0) if (m, t, mode) == (QUICK.metric, "pushpull", "single") else Cell(1, 0))
                   for t in TASKS for mode in ("sequence", "single")] for m in metrics_run}
    predictors = {name: {"val_mse": 0.1, "copy_last_mse": 0.2, "ratio": 0.5} for name in QUICK.predictors}
    monkeypatch.setattr(reproduce, "collect_stage", lambda *args: None)
    monkeypatch.setattr(reproduce, "train_and_evaluate_stage",
                        lambda *args: (predictors, results, {"train": 1.0, "evaluate": 1.0, "train_and_evaluate": 1.0}))
    monkeypatch.setattr(reproduce, "strips_stage", lambda *args: ([], {
        "backend": "mujoco_sim", "motion": "kinematic", "robot_in_images": "hidden by the renderer (test oracle)"}))
    monkeypatch.setattr(reproduce, "prediction_check_stage", lambda *args: {})
    metrics = reproduce.reproduce(tmp_path, QUICK)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert {k: written[k] for k in ("run", "cells_seen_vs_true")} == {k: metrics[k] for k in ("run", "cells_seen_vs_true")}
    seen = metrics["cells_seen_vs_true"]
    assert seen["mismatches"] == 1 and seen["compared"] == 2 * 2 * len(TASKS) * len(metrics_run)
    assert seen["by_metric"][QUICK.metric]["groups"]["pushpull/single"] == {"mismatches": 1, "compared": 2}
    assert seen["by_metric"][QUICK.metric]["groups"]["movetopos/single"] == {"mismatches": 0, "compared": 2}
    assert metrics["run"] == {"recovery": QUICK.recovery, "motion": "kinematic", "robot_images": "hidden",
                              "normalisation": "none"}  # no models were trained: no room.npz
    assert metrics["tasks"]["pushpull"]["single"]["success_rate"] == 0.0  # scored from the seen cells
    report = (tmp_path / "report.md").read_text()
    assert f"Cells seen against true cells: 1 of {seen['compared']} differ" in report
    assert "views normalised to the training room: `none`" in report


def test_a_reproduction_in_random_rooms_records_each_episode_in_its_own(tmp_path, monkeypatch):
    # lfp reproduce --randomise-rooms: the collection gets the rooms the composition root drew,
    # and metrics.json says which seed; a seed without its rooms (or rooms without a seed) is refused.
    import dataclasses

    import lfp_baxter.lfp.app.reproduce as reproduce
    from lfp_baxter.lfp.app.cli import randomised_rooms

    from lfp_baxter.core.grid import Action, Cell
    from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

    def result(task, mode, metric):
        return TrajectoryResult(task=task, mode=mode, metric=metric, start=Cell(0, 0), visited=[Cell(0, 0), Cell(1, 0)],
                                actions=[Action.RIGHT], scores=[{}], success=True, steps=1, ground_truth_length=1,
                                deviated=False, extra_steps=None, first_action_correct=True)

    results = {m: [result(t, mode, m) for t in TASKS for mode in ("sequence", "single")]
               for m in (QUICK.metric, *QUICK.compare_metrics)}
    predictors = {name: {"val_mse": 0.1, "copy_last_mse": 0.2, "ratio": 0.5} for name in QUICK.predictors}
    seen = {}
    monkeypatch.setattr(reproduce, "collect_stage", lambda *args: seen.setdefault("rooms", args[-1]))
    monkeypatch.setattr(reproduce, "train_and_evaluate_stage",
                        lambda *args: (predictors, results, {"train": 1.0, "evaluate": 1.0, "train_and_evaluate": 1.0}))
    monkeypatch.setattr(reproduce, "strips_stage", lambda *args: ([], {"backend": "mujoco_sim", "motion": "kinematic"}))
    monkeypatch.setattr(reproduce, "prediction_check_stage", lambda *args: {})
    config = dataclasses.replace(QUICK, room_seed=3)
    rooms = randomised_rooms(3, "sim+kinematic")
    with pytest.raises(ValueError, match="needs both config.room_seed and the rooms"):
        reproduce.reproduce(tmp_path, config)
    with pytest.raises(ValueError, match="needs both config.room_seed and the rooms"):
        reproduce.reproduce(tmp_path, QUICK, rooms=rooms)
    metrics = reproduce.reproduce(tmp_path, config, rooms=rooms)
    assert seen["rooms"] is rooms
    assert rooms.room("movetopos-demo-train-00-x0y0")["seed"] == 3
    assert metrics["config"]["room_seed"] == 3


# --------------------------------------------------------------------------------------------
# Recipe files (recipes/*.toml, lfp/app/reproduce/recipes.py)

def _recipes_as_code():
    """FULL and QUICK built in code, value by value, as the recipe files must give them."""
    from dataclasses import replace

    from lfp_baxter.lfp.prednet import PredNetConfig
    from lfp_baxter.lfp.app.reproduce import Recipe
    from lfp_baxter.lfp.training.sequences import is_expert
    from lfp_baxter.lfp.training.predictor import TrainConfig

    def model(stack, **options):
        return PredNetConfig(channels=3, height=36, width=60, stack_sizes=stack, r_stack_sizes=stack, **options)

    def recipes(expert, action):
        return {name: expert if is_expert(name) else action for name in PREDICTORS}

    retrain = {"retrain_above_ratio": 0.2, "retrains": 2}
    expert = Recipe(model((3, 16, 32), coordinate_channels=True),
                    TrainConfig(max_epochs=60, patience_epochs=30, drop_at_fraction=0.9, first_step_weight=4.0,
                                change_weight=10.0, learning_rate=3e-3, learning_rate_after_drop=3e-3 / 10, **retrain),
                    window=5)
    action = Recipe(model((3, 8, 16)), TrainConfig(max_epochs=80, patience_epochs=40, drop_at_fraction=0.9,
                                                   learning_rate=3e-3, learning_rate_after_drop=3e-3 / 10, **retrain),
                    window=2)
    full = ReproduceConfig(recipes=recipes(expert, action), human_arm="both")
    quick = replace(
        full,
        recipes=recipes(
            Recipe(replace(expert.model, stack_sizes=(3, 8, 16), r_stack_sizes=(3, 8, 16)),
                   replace(expert.schedule, max_epochs=25, samples_per_epoch=32, patience_epochs=25,
                           learning_rate=5e-3, learning_rate_after_drop=5e-3 / 10, retrain_above_ratio=0.0, retrains=0),
                   window=3),
            Recipe(action.model, replace(action.schedule, max_epochs=25, samples_per_epoch=32, patience_epochs=25,
                                         learning_rate=5e-3, learning_rate_after_drop=5e-3 / 10,
                                         retrain_above_ratio=0.0, retrains=0),
                   window=2)),
        starts_per_task=3, compare_starts_per_task=1, max_steps=12, strip_starts=1)
    return full, quick


def test_the_recipe_files_hold_exactly_the_recipes_values():
    from lfp_baxter.lfp.app.reproduce.recipes import RECIPES_DIR, load_recipe, load_recipe_file, recipe_files

    full, quick = _recipes_as_code()
    assert FULL == full and QUICK == quick
    assert repr(FULL) == repr(full) and repr(QUICK) == repr(quick)  # every float to the last bit, in order
    assert json.dumps(FULL.to_dict()) == json.dumps(full.to_dict())  # metrics.json's config
    assert set(recipe_files()) >= {"full", "quick"}
    assert load_recipe(RECIPES_DIR / "quick.toml") == load_recipe_file(RECIPES_DIR / "quick.toml") == QUICK
    with pytest.raises(ValueError, match="no recipe 'fast'; known: .*full.*quick"):
        load_recipe("fast")


GOOD_RECIPE = (Path(__file__).resolve().parents[2] / "lfp" / "data" / "recipes" / "quick.toml").read_text()


@pytest.mark.parametrize(("change", "message", "on_line"), [
    (("max_steps = 12", "max_step = 12"), "unknown key 'max_step' in the recipe file; expected one of: .*max_steps",
     "max_step ="),
    (("max_steps = 12", 'max_steps = "12"'), "max_steps must be a whole number, got '12'", "max_steps ="),
    (("max_steps = 12", "max_steps = true"), "max_steps must be a whole number, got True", "max_steps ="),
    (('metric = "mse-minus-change"', 'metric = "l1"'), "metric: unknown metric 'l1'", "metric ="),
    (('tasks = ["movetopos", "pushpull"]', 'tasks = ["movetopos", "nowhere"]'), "tasks: .*nowhere", "tasks ="),
    (("jobs = 2", "jobs = 0"), "jobs: jobs and threads_per_job must be at least 1", "jobs ="),
    (("max_epochs = 25\n", "max_epochs = 25.5\n"), "expert.schedule.max_epochs must be a whole number, got 25.5",
     "max_epochs = 25.5"),
    (("batch_size = 4\n", "batch_size = 4\nseed = 3\n"), "expert.schedule.seed: seed is the run's", "seed = 3"),
    (("batch_size = 4\n", "batch_size = 4\nepochs = 3\n"),
     r"unknown key 'epochs' in \[expert.schedule\]; expected one of: .*max_epochs", "epochs = 3"),
    (("drop_at_fraction = 0.9\n", "drop_at_fraction = 1.5\n"),
     r"\[expert.schedule\]: drop_at_fraction must lie in \[0, 1\], got 1.5", "[expert.schedule]"),
    (("stack_sizes = [3, 8, 16]\nheight = 36\nwidth = 60\ncoordinate_channels",
      "stack_sizes = [4, 8]\nheight = 36\nwidth = 60\ncoordinate_channels"),
     r"\[expert.model\]: stack_sizes\[0\] = 4 must equal the number of image channels", "[expert.model]"),
    (("height = 36\n", ""), "expert.model.height is missing", "[expert.model]"),
    (("[actions]\n", "[action]\n"), "unknown key 'action' in the recipe file", "[action]"),
])
def test_a_bad_recipe_file_fails_naming_its_file_line_and_field(tmp_path, change, message, on_line):
    import re

    from lfp_baxter.lfp.app.reproduce.recipes import RecipeFileError, load_recipe_file

    old, new = change
    assert old in GOOD_RECIPE
    path = tmp_path / "bad.toml"
    path.write_text(GOOD_RECIPE.replace(old, new, 1))
    with pytest.raises(RecipeFileError, match=message) as raised:
        load_recipe_file(path)
    where = re.match(rf"{re.escape(str(path))} line (\d+): ", str(raised.value))
    assert where is not None, raised.value
    assert path.read_text().splitlines()[int(where.group(1)) - 1].startswith(on_line)  # the line named holds the field


def test_a_recipe_file_needs_both_recipes_and_cannot_be_read_where_absent(tmp_path):
    from lfp_baxter.lfp.app.reproduce.recipes import RecipeFileError, load_recipe_file

    path = tmp_path / "half.toml"
    path.write_text(GOOD_RECIPE[:GOOD_RECIPE.index("[actions]")])
    with pytest.raises(RecipeFileError, match=r"half.toml: no \[actions\] table: the recipe of the four action"):
        load_recipe_file(path)
    with pytest.raises(RecipeFileError, match=r"cannot read recipe file .*missing.toml"):
        load_recipe_file(tmp_path / "missing.toml")
    path.write_text(GOOD_RECIPE.replace("max_steps = 12", "max_steps = 12 x"))
    with pytest.raises(RecipeFileError, match=r"half.toml: not valid TOML"):
        load_recipe_file(path)
