"""The reproduction's presentation: metrics.json's shape, heatmaps, strips and report.md."""

import json

import numpy as np
import pytest

from lfp_baxter.lfp.evaluation.evaluate import summarise
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult
from lfp_baxter.lfp.evaluation.report import (PAPER_FIGURES, StripStep, metrics_document, prediction_check_table, prediction_strip,
                        report_markdown, success_heatmap, task_metrics, write_atomically)
from lfp_baxter.lfp.tasks.catalogue import TASKS


def _result(task, mode, start, success, steps, truth, deviated, first_correct):
    return TrajectoryResult(task=task, mode=mode, metric="mse", start=start, visited=[start] * (steps + 1),
                            actions=[Action.RIGHT] * steps, scores=[{}] * steps, success=success, steps=steps,
                            ground_truth_length=truth, deviated=deviated,
                            extra_steps=steps - truth if success and deviated else None,
                            first_action_correct=first_correct)


@pytest.fixture
def results():
    return [
        _result("movetopos", "sequence", Cell(0, 0), True, 22, 22, False, True),
        _result("movetopos", "sequence", Cell(1, 0), True, 24, 21, True, True),
        _result("movetopos", "single", Cell(0, 0), True, 22, 22, False, True),
        _result("movetopos", "single", Cell(1, 0), False, 50, 21, True, False),
        _result("pushpull", "sequence", Cell(3, 1), True, 3, 3, False, True),
        _result("pushpull", "single", Cell(3, 1), False, 50, 3, True, True),
    ]


def test_metrics_document_holds_tables_i_and_ii_per_task_and_mode_and_the_predictor_ratios(results):
    predictors = {"up": {"val_mse": 0.1, "copy_last_mse": 0.4, "ratio": 0.25, "seconds": 3.0}}
    doc = metrics_document(summarise(results), predictors, {"collect": 1.0, "total": 2.0}, {"seed": 0})
    assert set(doc) == {"tasks", "predictors", "timing_s", "config"}
    mtp = doc["tasks"]["movetopos"]
    assert set(mtp) == {"sequence", "single", "correct_single_image_action_rate", "first_state"}
    for mode in ("sequence", "single"):
        assert set(mtp[mode]) == {"trajectories", "success_rate", "no_deviation_rate", "extra_steps"}
    assert mtp["sequence"]["extra_steps"] == {"median": 3, "max": 3, "min": 3}
    assert mtp["single"]["success_rate"] == 0.5
    assert mtp["correct_single_image_action_rate"] == 0.5
    assert mtp["first_state"] == {"success_correct": 1.0, "success_incorrect": 0.0,
                                  "failure_correct": 0.0, "failure_incorrect": 1.0}
    assert doc["tasks"]["pushpull"]["first_state"]["failure_correct"] == 1.0
    assert doc["predictors"] == {"up": {"val_mse": 0.1, "copy_last_mse": 0.4, "ratio": 0.25}}
    json.dumps(doc)  # serialisable as it stands


def test_task_metrics_without_a_single_image_run_leaves_table_ii_empty():
    figures = {"trajectories": 1, "success_rate": 1.0, "no_deviation_rate": 1.0, "extra_steps": None}
    out = task_metrics({"sequence": figures})
    assert out["sequence"] == figures and out["correct_single_image_action_rate"] is None and out["first_state"] is None


def test_heatmap_colours_each_start_by_its_outcome(results):
    cell_px = 40
    image = success_heatmap("movetopos", [r for r in results if r.mode == "single"], cell_px=cell_px)
    top = image.shape[0] - 9 * cell_px - 1

    def colour(cell):  # a pixel near the cell's top-left corner, clear of the label
        return tuple(image[top + (8 - cell.y) * cell_px + 5, cell.x * cell_px + 5])

    assert colour(Cell(0, 0)) == (60, 170, 75)  # succeeded
    assert colour(Cell(1, 0)) == (205, 55, 45)  # failed
    assert colour(Cell(14, 8)) == (235, 190, 40)  # the goal
    assert colour(Cell(5, 5)) == (200, 200, 200)  # not tried
    assert image.shape == (top + 9 * cell_px + 1, 15 * cell_px + 1, 3)


def test_prediction_strip_lays_out_four_rows_and_a_column_per_step():
    frame = np.zeros((3, 6, 10), np.float32)
    steps = [StripStep(frame + 0.1 * k, frame + 0.5, frame + 1.0, frame, Action.UP) for k in range(3)]
    image = prediction_strip("t", steps, scale=2)
    assert image.shape == (40 + 4 * (12 + 4), 90 + 3 * (20 + 4), 3)
    # Row 3 (Q of the chosen action) of the first column is the all-ones prediction, drawn white.
    assert (image[40 + 2 * 16 : 40 + 2 * 16 + 12, 90 : 90 + 20] == 255).all()
    assert (image[40 + 1 * 16 : 40 + 1 * 16 + 12, 90 : 90 + 20] == 127).all()  # P = 0.5
    with pytest.raises(ValueError, match="no steps"):
        prediction_strip("t", [])


def test_report_puts_ours_beside_the_papers_figures(results):
    predictors = {"up": {"val_mse": 0.1, "copy_last_mse": 0.4, "ratio": 0.25}}
    doc = metrics_document(summarise(results), predictors, {"train": 60.0, "total": 2400.0},
                           {"driver": "sim", "metric": "mse", "max_steps": 50})
    text = report_markdown(doc, {"Heatmaps": ["heatmap-movetopos-single.png"]}, "lfp reproduce --out x")
    assert "| success %, sequence | 100.0 | 100.0 (met) | 74.1 | 100.0 (met) |" in text
    assert "| success %, single image | 10.4 | 50.0 (goal 95: missed by 45.0) | 37.5 | 0.0" in text
    assert f"{PAPER_FIGURES['pushpull']['correct_single_image_action']:.1f} | 100.0" in text
    assert "| up | 0.10000 | 0.40000 | 0.250 | missed by 0.050 |" in text
    assert "Whole run: 40.0 min (goal <= 30 min: missed by 10.0 min)." in text
    assert "![heatmap-movetopos-single](heatmap-movetopos-single.png)" in text
    assert "Cells seen against true cells" not in text  # a document from before they were counted
    doc["cells_seen_vs_true"] = {"mismatches": 1, "compared": 40, "by_metric": {}}
    doc["run"] = {"recovery": "untried", "motion": "arm", "robot_images": "removed", "normalisation": "flat-field"}
    text = report_markdown(doc, {}, "lfp reproduce --out x")
    assert ("Cells seen against true cells: 1 of 40 differ (metrics.json `cells_seen_vs_true`). Motion: `arm`; "
            "robot in the images: `removed`; views normalised to the training room: `flat-field`.") in text.splitlines()


def test_driver_modes_read_the_description():
    from lfp_baxter.lfp.evaluation.report import driver_modes

    assert driver_modes({"motion": "kinematic", "robot_in_images": "hidden by the renderer (test oracle)"}) == {
        "motion": "kinematic", "robot_images": "hidden"}
    assert driver_modes({"backend": "zenoh", "robot_in_images": "removed: robot model"}) == {
        "motion": None, "robot_images": "removed"}


def test_report_shows_every_metric_side_by_side(results):
    predictors = {"up": {"val_mse": 0.1, "copy_last_mse": 0.4, "ratio": 0.25}}
    default = metrics_document(summarise(results), predictors, {"total": 60.0},
                               {"driver": "sim", "metric": "mse-minus-change", "max_steps": 50})
    flipped = [_result(r.task, r.mode, r.start, not r.success, r.steps, r.ground_truth_length, r.deviated,
                       r.first_action_correct) for r in results]
    other = metrics_document(summarise(flipped), predictors, {}, {})["tasks"]
    text = report_markdown(default, {}, "lfp reproduce --out x", comparison={"mse": other})
    header = ("| figure | movetopos paper | movetopos `mse-minus-change` | movetopos `mse` | pushpull paper | "
              "pushpull `mse-minus-change` | pushpull `mse` |")
    assert header in text
    assert "| success %, sequence | 100.0 | 100.0 (met) | 0.0 (goal 100: missed by 100.0) | 74.1 | 100.0 (met) | 0.0" in text


def test_paper_figures_cover_every_task():
    assert set(PAPER_FIGURES) == set(TASKS)


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "sub" / "metrics.json"
    write_atomically(target, "{}")
    assert target.read_text() == "{}"
    with pytest.raises(TypeError):
        write_atomically(target, 42)  # type: ignore[arg-type]
    assert target.read_text() == "{}" and [p.name for p in target.parent.iterdir()] == ["metrics.json"]


def test_prediction_check_table_lists_every_metric():
    check = {"movetopos": {"expert_nearest_true_outcome": 0.955, "actions_nearest_own_outcome": 0.98,
                           "expert_nearest_true_outcome_by_row": {"0": 1.0, "8": 0.5},
                           "first_action_correct": {"mse": 0.5, "mse-minus-change": 0.99}}}
    table = prediction_check_table(check)
    assert "first action right, `mse` % | first action right, `mse-minus-change` %" in table
    assert "| movetopos | 95.5 (goal 98: missed by 2.5) | 98.0 | 50.0 (goal 98: missed by 48.0) | 99.0 (met) |" in table
    assert "| task | row 0 | row 8 |" in table and "| movetopos | 100.0 | 50.0 |" in table


def test_a_task_of_ones_own_gets_no_paper_column_and_no_goal():
    from lfp_baxter.lfp.evaluation.report import table_i, table_ii

    figures = {"sequence": {"success_rate": 1.0, "no_deviation_rate": 0.5, "extra_steps": None},
               "single": {"success_rate": 0.5, "no_deviation_rate": 1.0, "extra_steps": None,
                          "correct_single_image_action_rate": 1.0,
                          "first_state": {"success_correct": 1.0, "success_incorrect": 0.0,
                                          "failure_correct": 1.0, "failure_incorrect": 0.0}}}
    table = table_i({"centre": figures})
    assert "centre paper" not in table and "| success %, single image | 50.0 |" in table
    assert "(met)" not in table and "missed" not in table
    assert "centre paper" not in table_ii({"centre": figures})
