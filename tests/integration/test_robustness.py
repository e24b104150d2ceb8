"""lfp/evaluation/robustness.py: the suite's starts, its table (robustness_table.py), and the
command's plumbing on a tiny run (the kinematic sim, the committed predictors, a few steps): every
group once, a rerun keeps what finished and runs only what is new, a robot that cannot start is a
result."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.evaluation.robustness import PerturbationInfo, Robustness, RobustnessConfig, sampled_starts
from lfp_baxter.lfp.evaluation.robustness_table import BASELINE, markdown_table, table_rows
from lfp_baxter.lfp.tasks.catalogue import get_task

MODELS = Path(__file__).resolve().parents[2] / "docs" / "results" / "models"
DISTRACTOR = PerturbationInfo.from_summary(get_perturbation("distractor").summary())
SLEEVE = PerturbationInfo.from_summary(get_perturbation("sleeve-colour").summary())


def test_starts_whose_path_crosses_the_distractor_are_left_out():
    task = get_task("movetopos")
    kept = sampled_starts(task, 0, DISTRACTOR.avoid_cells)
    left_out = set(task.starts) - set(kept)
    assert left_out == {Cell(x, 4) for x in range(8)}  # along row 4 through (7, 4), then up column 14
    assert sampled_starts(get_task("pushpull"), 0, DISTRACTOR.avoid_cells) == list(get_task("pushpull").starts)
    assert sampled_starts(task, 12) == list(task.starts[:: len(task.starts) // 12])


def test_the_table_compares_with_the_baseline_on_the_same_starts():
    def group(outcomes):
        return {"starts": [[x, y] for x, y, _ in outcomes], "outcomes": outcomes,
                "figures": {"success_rate": sum(o for *_, o in outcomes) / len(outcomes)}}
    results = {"groups": {
        f"{BASELINE}/movetopos/sequence": group([[0, 0, True], [7, 4, False], [3, 2, True]]),
        "distractor/movetopos/sequence": group([[0, 0, True], [3, 2, False]]),  # (7, 4) left out
        "noise/movetopos/sequence": group([[0, 0, True], [7, 4, False], [3, 2, True]]),
        "light-bright/movetopos/sequence": {"error": "GridNotFoundError: 11 lines", "figures": {"success_rate": 0.0}},
        "sleeve-colour/movetopos/sequence": {"skipped": "needs experts"},
    }}
    rows = {r["perturbation"]: r for r in table_rows(results)}
    assert rows["distractor"]["ratio"] == pytest.approx(0.5) and rows["distractor"]["goal_met"] is False
    assert rows["noise"]["ratio"] == pytest.approx(1.0) and rows["noise"]["goal_met"] is True
    assert rows["light-bright"]["success"] == 0.0 and rows["light-bright"]["note"] == "the robot could not start: GridNotFoundError"
    assert rows["sleeve-colour"]["success"] is None and rows[BASELINE]["goal_met"] is None
    table = markdown_table(results)
    assert "| distractor | movetopos | sequence | 2 | 50% | 50% | **missed** |" in table
    assert "| noise | movetopos | sequence | 3 | 67% | 100% | met |" in table


class CountingOpener:
    """The real registry's drivers, counted; a name in ``broken`` cannot start (a test double)."""

    def __init__(self, broken=()):
        self.specs, self.broken = [], set(broken)

    def __call__(self, spec, calibration):
        self.specs.append(spec)
        if any(spec.endswith(f"perturb={name}") for name in self.broken):
            raise RuntimeError("the grid is not in view")
        return open_driver(spec, calibration)


def run(out: Path, opener, perturbations) -> dict:
    config = RobustnessConfig(models=MODELS, out=out, perturbations=perturbations, tasks=("movetopos",),
                              modes=("sequence",), sample=2, max_steps=2, driver="sim+kinematic", progress=False,
                              policy=PolicyConfig(recovery="none"))
    def calibrate(spec, folder):
        raise AssertionError("nothing here needs a calibration")
    return Robustness(config, opener, calibrate, lambda models, mode: CheckpointPolicy(models, mode, config.policy)).run()


def test_every_group_once_kept_on_rerun_and_only_the_new_one_run(tmp_path):
    out = tmp_path / "rb"
    broken = PerturbationInfo("light-bright", "a light the grid detector cannot take")
    first = CountingOpener(broken=["light-bright"])
    results = run(out, first, [SLEEVE, broken])
    assert first.specs == ["sim+kinematic", "sim+kinematic+perturb=light-bright"]
    groups = results["groups"]
    assert groups["none/movetopos/sequence"]["starts"] == [[0, 0], [7, 4]]
    assert groups["none/movetopos/sequence"]["run"] == {"recovery": "none", "motion": "kinematic",
                                                        "robot_images": "removed", "normalisation": "flat-field"}
    seen = groups["none/movetopos/sequence"]["cells_seen_vs_true"]
    assert seen["mismatches"] == 0 and seen["compared"] == 2 * (1 + 2)  # 2 starts, each reset and 2 steps
    assert "skipped" in groups["sleeve-colour/movetopos/sequence"]  # no --sleeve-models
    assert "the grid is not in view" in groups["light-bright/movetopos/sequence"]["error"]
    failure = groups["none/movetopos/sequence"]["failures"][0]  # 2 steps cannot reach the goal
    assert failure["start"] == [0, 0] and failure["first_wrong_decision"] is None and failure["error"] is None
    assert json.loads((out / "results.json").read_text()) == results

    # Stopped here and run again with one more perturbation: only its scene starts.
    second = CountingOpener()
    groups = run(out, second, [DISTRACTOR, SLEEVE, broken])["groups"]
    assert second.specs == ["sim+kinematic+perturb=distractor"]
    assert groups["none/movetopos/sequence"] == results["groups"]["none/movetopos/sequence"]  # kept
    assert groups["distractor/movetopos/sequence"]["starts"] == [[0, 0]]  # (7, 4)'s path crosses the block
    assert groups["distractor/movetopos/sequence"]["figures"]["trajectories"] == 1
    assert {p.name for p in (out / "pictures").iterdir()} == {"none.png", "distractor.png"}

    third = CountingOpener()
    assert run(out, third, [DISTRACTOR, SLEEVE, broken])["groups"] == groups  # the skipped one stays skipped
    assert third.specs == []  # every finished group (and picture) kept


def test_results_of_another_setup_are_not_mixed_in(tmp_path):
    (tmp_path / "results.json").write_text(json.dumps({"setup": {"version": 1, "sample": 99}, "groups": {}}))
    with pytest.raises(ValueError, match="another setup"):
        run(tmp_path, CountingOpener(), [])
