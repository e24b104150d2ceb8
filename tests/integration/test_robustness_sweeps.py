"""lfp/evaluation/robustness_sweeps.py: the sweep list parses, a combination's flags reach the suite, and
the sweep tables, goal verdicts and plot come out of a synthetic results.json (no sim runs)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation
from lfp_baxter.lfp.app.cli import build_parser
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.evaluation.robustness import PerturbationInfo, Robustness, RobustnessConfig, file_name, write_report
from lfp_baxter.lfp.evaluation.robustness_table import BASELINE
from lfp_baxter.lfp.evaluation.robustness_sweeps import (
    COLOURS, COMBINATIONS, LEGEND_H, PANEL, SWEEPS, sweep_perturbations, sweep_rows, sweep_table,
)
from lfp_baxter.lfp.tasks.catalogue import get_task

STARTS = [[0, 0], [1, 0], [2, 0], [3, 0]]


def test_every_sweep_point_and_combination_parses_under_its_own_name():
    names = sweep_perturbations()
    assert len(names) == 6 + 4 + 3 + 3 + 3 + 3 + 3 and names[-3:] == list(COMBINATIONS)
    assert {"light=0.4", "light=2", "puck-size=1.2", "noise=16", "blur=3", "camera-shift=0.06",
            "camera-tilt=6"} <= set(names)
    infos = {n: PerturbationInfo.from_summary(get_perturbation(n).summary()) for n in names}
    assert all(info.name == n for n, info in infos.items())  # results are keyed by the text itself
    recalibrated = {n for n, info in infos.items() if info.recalibrate}
    assert recalibrated == {n for n in names if n.startswith(("camera-shift=", "camera-tilt="))} | {COMBINATIONS[0]}
    assert {n: info.avoid_cells for n, info in infos.items() if info.avoid_cells} == {COMBINATIONS[2]: (Cell(7, 4),)}


def test_file_names_keep_the_syntax_and_replace_what_a_path_or_link_cannot_hold():
    assert file_name("light=0.6,noise=8,camera-moved") == "light=0.6,noise=8,camera-moved"
    assert file_name("camera-shift=-0.01") == "camera-shift=-0.01"
    assert file_name("tint=1:0.9:0.8") == "tint=1_0.9_0.8"


def test_the_cli_takes_sweep_and_its_family():
    args = build_parser().parse_args(["robustness", "--models", "m", "--out", "o", "--sweep"])
    assert args.sweep == "static" and args.perturb is None
    args = build_parser().parse_args(["robustness", "--models", "m", "--out", "o", "--sweep", "over-time"])
    assert args.sweep == "over-time"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["robustness", "--models", "m", "--out", "o", "--sweep", "sideways"])


def test_the_over_time_sweeps_name_their_points_and_read_them_back():
    names = sweep_perturbations("over-time")
    assert names[:6] == ["light-ramp=0.4:50", "light-ramp=0.6:50", "light-ramp=0.8:50", "light-ramp=1.25:50",
                         "light-ramp=1.5:50", "light-ramp=2:50"]
    assert "camera-knock=4:0:40" in names and "camera-knock=0:0.5:40" in names and len(names) == 6 + 4 + 4
    by_kind = {s.kind: s for s in SWEEPS}
    assert by_kind["knock-shift"].value_of("camera-knock=4:0:40") == 4.0
    assert by_kind["knock-shift"].value_of("camera-knock=0:0.5:40") is None
    assert by_kind["knock-tilt"].value_of("camera-knock=0:0.5:40") == 0.5
    assert by_kind["light-ramp"].value_of("light-ramp=1.25:50") == 1.25
    assert by_kind["light"].value_of("light-ramp=1.25:50") is None and by_kind["light"].value_of("light=0.4") == 0.4
    with pytest.raises(ValueError, match="unknown sweep family 'sideways'"):
        sweep_perturbations("sideways")


def test_a_combination_is_recalibrated_and_avoids_its_cells_in_the_suite(tmp_path):
    """The robot never starts here (the opener refuses), so no sim runs: each group is recorded
    with the starts it would have run, under the combination's exact name."""
    opened, calibrated = [], []

    def opener(spec, calibration):
        opened.append((spec, calibration))
        raise RuntimeError("no sim in this test")

    def calibrate(spec, folder):
        calibrated.append((spec, folder))
        folder.mkdir(parents=True)

    infos = [PerturbationInfo.from_summary(get_perturbation(n).summary()) for n in COMBINATIONS]
    config = RobustnessConfig(models=tmp_path / "models", out=tmp_path / "rb", perturbations=infos,
                              tasks=("movetopos",), modes=("sequence",), sample=0, driver="sim+kinematic",
                              progress=False)
    results = Robustness(config, opener, calibrate, policy_for=None).run()
    folder = tmp_path / "rb" / "calibration" / COMBINATIONS[0]
    assert calibrated == [(f"sim+kinematic+perturb={COMBINATIONS[0]}", folder)]
    assert (f"sim+kinematic+perturb={COMBINATIONS[0]}", folder) in opened
    groups = json.loads((tmp_path / "rb" / "results.json").read_text())["groups"]
    assert groups == results["groups"]
    assert set(groups) == {f"{n}/movetopos/sequence" for n in (BASELINE, *COMBINATIONS)}
    every = {tuple(s) for s in groups[f"{BASELINE}/movetopos/sequence"]["starts"]}
    avoided = {tuple(s) for s in groups[f"{COMBINATIONS[2]}/movetopos/sequence"]["starts"]}
    assert every - avoided == {(x, 4) for x in range(8)}  # the distractor's cell (7, 4) in the combination
    assert {tuple(s) for s in groups[f"{COMBINATIONS[1]}/movetopos/sequence"]["starts"]} == every
    assert every == {(c.x, c.y) for c in get_task("movetopos").starts}

    opened.clear()
    Robustness(config, opener, calibrate, policy_for=None).run()  # resumed: nothing runs again
    assert opened == [] and len(calibrated) == 1


def group(wins):
    """A finished group on ``STARTS``: ``wins`` its outcomes."""
    outcomes = [[x, y, bool(w)] for (x, y), w in zip(STARTS, wins)]
    return {"starts": STARTS, "outcomes": outcomes, "figures": {"success_rate": sum(wins) / len(wins)}}


def synthetic_results() -> dict:
    """movetopos sequence: light=1.2 (inside the goal's 0.6-1.5) keeps only 3 of 4; puck-size fails
    only outside 0.85-1.15. pushpull sequence: puck-size=1.1 not run yet. single: light as sequence."""
    groups = {f"{BASELINE}/{t}/{m}": group([1, 1, 1, 1])
              for t in ("movetopos", "pushpull") for m in ("sequence", "single")}
    light = {0.4: [1, 1, 0, 0], 0.6: [1, 1, 1, 1], 0.8: [1, 1, 1, 1], 1.2: [1, 1, 1, 0], 1.5: [1, 1, 1, 1],
             2: [1, 0, 0, 0]}
    for value, wins in light.items():
        for mode in ("sequence", "single"):
            groups[f"light={value:g}/movetopos/{mode}"] = group(wins)
    for value, wins in {0.8: [0, 0, 0, 0], 0.9: [1, 1, 1, 1], 1.1: [1, 1, 1, 1], 1.2: [1, 1, 0, 0]}.items():
        groups[f"puck-size={value:g}/movetopos/sequence"] = group(wins)
    groups["puck-size=0.9/pushpull/sequence"] = group([1, 1, 1, 1])
    groups["noise=8/movetopos/sequence"] = group([1, 1, 1, 0])
    groups[f"{COMBINATIONS[0]}/movetopos/sequence"] = group([1, 1, 0, 0])
    names = {key.split("/")[0] for key in groups}
    return {"perturbations": {n: {"description": n, "avoid_cells": []} for n in sorted(names)}, "groups": groups}


def test_the_goal_over_the_middle_of_the_range_is_missed_where_one_middle_value_fails():
    rows = {(r["sweep"].kind, r["task"], r["mode"]): r for r in sweep_rows(synthetic_results())}
    assert set(rows) == {("light", "movetopos", "sequence"), ("light", "movetopos", "single"),
                         ("puck-size", "movetopos", "sequence"), ("puck-size", "pushpull", "sequence"),
                         ("noise", "movetopos", "sequence")}
    light = rows[("light", "movetopos", "sequence")]
    assert list(light["points"]) == [0.4, 0.6, 0.8, 1.0, 1.2, 1.5, 2.0]  # the nominal 1.0: the baseline
    assert light["points"][1.2] == (0.75, 0.75) and light["goal_met"] is False
    assert rows[("puck-size", "movetopos", "sequence")]["goal_met"] is True  # 0.8 and 1.2 lie outside
    assert rows[("puck-size", "pushpull", "sequence")]["goal_met"] is None  # 1.1 not run yet
    assert rows[("light", "movetopos", "single")]["goal_met"] is False  # judged in both modes
    assert rows[("noise", "movetopos", "sequence")]["points"] == {0.0: (1.0, 1.0), 8.0: (0.75, 0.75)}

    light_sweep = next(s for s in SWEEPS if s.kind == "light")
    table = sweep_table(light_sweep, [r for r in rows.values() if r["sweep"] is light_sweep]).splitlines()
    assert table[0].startswith("| task | mode | 0.4 | 0.6 | 0.8 | 1 (none) | 1.2 | 1.5 | 2 | goal: >= 95%")
    assert "| movetopos | sequence | 50% (50%) | 100% (100%) | 100% (100%) | 100% (100%) | 75% (75%) | " \
           "100% (100%) | 25% (25%) | **missed** |" in table
    assert table[-1].endswith("| 25% (25%) | **missed** |") and "| single |" in table[-1]


def test_the_report_gets_the_sweep_tables_and_a_plot_with_a_line_per_task_and_mode(tmp_path):
    report = write_report(synthetic_results(), tmp_path).read_text()
    assert "## Severity sweeps" in report and "![success against severity](sweeps.png)" in report
    assert "| pushpull | sequence | - | 100% (100%) | 100% (100%) | - | - | n/a |" in report  # puck-size
    assert f"| {COMBINATIONS[0]} | movetopos | sequence | 4 | 50% | 50% | **missed** |" in report
    image = cv2.imread(str(tmp_path / "sweeps.png"))
    assert image is not None and image.shape == (LEGEND_H + 2 * PANEL[0], 3 * PANEL[1], 3)

    def panel(k):
        top, left = LEGEND_H + (k // 3) * PANEL[0], (k % 3) * PANEL[1]
        return image[top:top + PANEL[0], left:left + PANEL[1]]

    def has(region, colour):
        return bool(np.all(region == np.array(colour, np.uint8), axis=-1).any())

    # Series in order of first appearance: movetopos sequence, movetopos single, pushpull sequence.
    light, puck, noise, blur = panel(0), panel(1), panel(2), panel(3)
    assert has(light, COLOURS[0]) and has(light, COLOURS[1]) and not has(light, COLOURS[2])
    assert has(puck, COLOURS[0]) and has(puck, COLOURS[2]) and has(noise, COLOURS[0])
    assert not any(has(blur, c) for c in COLOURS[:3])  # not run: axes only
    assert (blur < 128).any() and len(np.unique(light.reshape(-1, 3), axis=0)) > 10  # drawn, not blank


def test_a_report_without_sweeps_has_no_sweep_section(tmp_path):
    results = {"perturbations": {BASELINE: {"description": "", "avoid_cells": []}},
               "groups": {f"{BASELINE}/movetopos/sequence": group([1, 1, 0, 1])}}
    assert "Severity sweeps" not in write_report(results, tmp_path).read_text()
    assert not (tmp_path / "sweeps.png").exists()


@pytest.mark.parametrize("name", ["light=1.50", "light=1.5"])
def test_a_sweep_point_is_found_however_its_number_is_written(name):
    results = {"groups": {f"{BASELINE}/movetopos/sequence": group([1, 1, 1, 1]),
                          f"{name}/movetopos/sequence": group([1, 1, 1, 0])}}
    (row,) = sweep_rows(results)
    assert row["points"][1.5] == (0.75, 0.75)
