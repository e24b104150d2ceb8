"""What a reproduction run shows: metrics.json, report.md, success heatmaps, prediction strips.

Everything here is pure presentation of results already computed (:mod:`lfp_baxter.lfp.evaluation.evaluate`'s figures,
the predictors' training summaries, recorded decisions); nothing runs a robot or a network.
The paper's own figures (Tow et al. 2017, Tables I and II, as ``docs/protocol.md`` reads
them) live here, once, so the report can put ours beside them.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.core.atomic_files import write_bytes_atomic, write_text_atomic
from lfp_baxter.core.grid import GRID, Action
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult
from lfp_baxter.lfp.tasks.catalogue import get_task

#: Tow et al. (2017): Table I (success in %, no deviation in %, extra steps) and Table II (in %).
PAPER_FIGURES: dict[str, dict] = {
    "movetopos": {"sequence_success": 100.0, "single_success": 10.4, "no_deviation": 62.7,
                  "extra_steps": {"median": 1, "max": 1, "min": 1},
                  "correct_single_image_action": 94.0,
                  "first_state": {"success_correct": 94.0, "success_incorrect": 6.0,
                                  "failure_correct": 0.0, "failure_incorrect": 0.0}},
    "pushpull": {"sequence_success": 74.1, "single_success": 37.5, "no_deviation": 96.4,
                 "extra_steps": {"median": 6, "max": 28, "min": 5},
                 "correct_single_image_action": 71.4,
                 "first_state": {"success_correct": 96.4, "success_incorrect": 3.6,
                                 "failure_correct": 0.0, "failure_incorrect": 100.0}},
}

#: The project's goals, as fractions: success (sequence, single), the no-deviation share, the
#: correct first single-image action, and P nearest the expert's true outcome.
GOALS: dict[str, dict[str, float]] = {
    "movetopos": {"sequence": 1.0, "single": 0.95, "no_deviation": 0.98, "first_action": 0.98, "expert_nearest": 0.98},
    "pushpull": {"sequence": 0.98, "single": 0.95, "no_deviation": 0.98, "first_action": 0.98, "expert_nearest": 0.98},
}
RATIO_GOAL = 0.2


def write_atomically(path: Path, text: str | bytes) -> None:
    """Write ``path`` whole or not at all (:mod:`lfp_baxter.core.atomic_files`)."""
    if isinstance(text, str):
        write_text_atomic(path, text)
    else:
        write_bytes_atomic(path, text)


def write_png(path: Path, image_rgb: np.ndarray) -> None:
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(image_rgb[..., ::-1]))
    if not ok:
        raise ValueError(f"could not encode {path} as PNG")
    write_atomically(path, encoded.tobytes())


# --------------------------------------------------------------------------------------------
# metrics.json


def task_metrics(by_mode: Mapping[str, dict]) -> dict:
    """One task's figures in metrics.json's shape, from :func:`lfp_baxter.lfp.evaluation.evaluate.summarise`'s ``{mode: figures}``.

    The Table II figures (single-image mode only) move up to the task, beside the two modes.
    """
    table_ii = ("correct_single_image_action_rate", "first_state")
    out: dict = {}
    for mode in ("sequence", "single"):
        if mode in by_mode:
            out[mode] = {k: v for k, v in by_mode[mode].items() if k not in table_ii}
    single = by_mode.get("single", {})
    for key in table_ii:
        out[key] = single.get(key)
    return out


def metrics_document(summary: Mapping[str, Mapping[str, dict]], predictors: Mapping[str, dict],
                     timing_s: Mapping[str, float], config: Mapping) -> dict:
    """metrics.json: ``tasks``, ``predictors`` (val MSE, copy-last MSE, ratio), ``timing_s``, ``config``."""
    return {
        "tasks": {task: task_metrics(by_mode) for task, by_mode in summary.items()},
        "predictors": {name: {"val_mse": m["val_mse"], "copy_last_mse": m["copy_last_mse"], "ratio": m["ratio"]}
                       for name, m in predictors.items()},
        "timing_s": dict(timing_s),
        "config": dict(config),
    }


def driver_modes(description: Mapping) -> dict:
    """The motion ("arm" / "kinematic") and robot-image mode ("removed" / "hidden") a driver's
    ``describe()`` gives; None for what it does not say."""
    images = str(description.get("robot_in_images") or "")
    return {"motion": description.get("motion"),
            "robot_images": next((mode for mode in ("removed", "hidden") if images.startswith(mode)), None)}


# --------------------------------------------------------------------------------------------
# Heatmaps


_SUCCESS, _FAILURE, _UNUSED, _GOAL = (60, 170, 75), (205, 55, 45), (200, 200, 200), (235, 190, 40)


def success_heatmap(task: str, results: Iterable[TrajectoryResult], cell_px: int = 40) -> np.ndarray:
    """An RGB picture of the 15 x 9 grid as the camera sees it (y up): green where the trajectory
    from that start succeeded, red where it failed, gold at goals, grey elsewhere; each tried
    cell is labelled with its steps taken minus the ground-truth length ("0" = the expert's path)."""
    goals = get_task(task).goals
    by_start = {r.start: r for r in results if r.task == task}
    top = 28
    image = np.full((top + GRID.rows * cell_px + 1, GRID.columns * cell_px + 1, 3), 255, np.uint8)
    for cell in GRID.cells():
        x0, y0 = cell.x * cell_px, top + (GRID.rows - 1 - cell.y) * cell_px
        result = by_start.get(cell)
        colour = _GOAL if cell in goals else _UNUSED if result is None else _SUCCESS if result.success else _FAILURE
        cv2.rectangle(image, (x0, y0), (x0 + cell_px, y0 + cell_px), colour, -1)
        cv2.rectangle(image, (x0, y0), (x0 + cell_px, y0 + cell_px), (255, 255, 255), 1)
        if result is not None:
            label = str(result.steps - result.ground_truth_length) if result.success else "x"
            cv2.putText(image, label, (x0 + 6, y0 + cell_px - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                        cv2.LINE_AA)
    tried = [r for r in by_start.values()]
    rate = sum(r.success for r in tried) / len(tried) if tried else 0.0
    modes = sorted({r.mode for r in tried})
    cv2.putText(image, f"{task} {'/'.join(modes)}: {sum(r.success for r in tried)}/{len(tried)} "
                f"succeeded ({100 * rate:.1f}%)", (6, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return image


# --------------------------------------------------------------------------------------------
# Prediction strips


@dataclass(frozen=True)
class StripStep:
    """One step of a recorded trajectory: what the policy saw, predicted and did."""

    state: np.ndarray  # s_t, 3 x H x W in [0, 1]
    expert_prediction: np.ndarray  # P
    chosen_prediction: np.ndarray  # Q(a) of the chosen action
    next_state: np.ndarray  # s_{t+1}, what actually followed
    action: Action


def _tile(frame: np.ndarray, scale: int) -> np.ndarray:
    rgb = (np.clip(frame.transpose(1, 2, 0), 0, 1) * 255).astype(np.uint8)
    return cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


def prediction_strip(title: str, steps: Sequence[StripStep], scale: int = 3, max_steps: int = 8) -> np.ndarray:
    """Rows: s_t, the expert's prediction P, the chosen action's prediction Q(a), the actual s_{t+1};
    one column per step (at most ``max_steps``), each headed by the chosen action."""
    if not steps:
        raise ValueError(f"{title}: no steps to draw")
    steps = list(steps)[:max_steps]
    rows = ("s_t", "P (expert)", "Q(chosen)", "s_t+1")
    label_w, head_h, gap = 90, 40, 4
    tile_h, tile_w = _tile(steps[0].state, scale).shape[:2]
    image = np.full((head_h + len(rows) * (tile_h + gap), label_w + len(steps) * (tile_w + gap), 3), 255, np.uint8)
    cv2.putText(image, title, (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for k, step in enumerate(steps):
        x = label_w + k * (tile_w + gap)
        cv2.putText(image, f"{k + 1}: {step.action.value}", (x + 2, head_h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
        for r, frame in enumerate((step.state, step.expert_prediction, step.chosen_prediction, step.next_state)):
            y = head_h + r * (tile_h + gap)
            image[y : y + tile_h, x : x + tile_w] = _tile(frame, scale)
    for r, name in enumerate(rows):
        cv2.putText(image, name, (4, head_h + r * (tile_h + gap) + tile_h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
    return image


# --------------------------------------------------------------------------------------------
# report.md


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}"


def _steps(extra: Mapping | None) -> str:
    return "n/a" if not extra else f"{extra['median']:g} / {extra['max']:g} / {extra['min']:g}"


def _met(value: float | None, goal: float | None) -> str:
    return "" if value is None or goal is None else " (met)" if value >= goal else f" (goal {100 * goal:.0f}: missed by {100 * (goal - value):.1f})"


def _by_metric(tasks: Mapping[str, dict] | Mapping[str, Mapping[str, dict]]) -> Mapping[str, Mapping[str, dict]]:
    """``{metric: {task: figures}}``; a bare ``{task: figures}`` is one unnamed metric's."""
    if tasks and all(isinstance(v, Mapping) and {"sequence", "single"} & set(v) for v in tasks.values()):
        return {"ours": tasks}
    return tasks


def _columns(by_metric: Mapping[str, Mapping[str, dict]]) -> list[tuple[str, str | None]]:
    """(task, metric) per column, the paper's first (metric None) for each of the paper's tasks
    (a task of one's own has no paper column)."""
    task_names = list(dict.fromkeys(t for tasks in by_metric.values() for t in tasks))
    return [(t, m) for t in task_names for m in (None, *by_metric)
            if (m is None and t in PAPER_FIGURES) or (m is not None and t in by_metric[m])]


def _goal(task: str, key: str) -> float | None:
    """The project's goal for ``task`` (the paper's tasks only)."""
    return GOALS.get(task, {}).get(key)


def _header(first: str, columns, by_metric) -> list[str]:
    names = [f"{t} paper" if m is None else f"{t} {m if m == 'ours' else f'`{m}`'}" for t, m in columns]
    return [f"| {first} | " + " | ".join(names) + " |", "|---|" + "---|" * len(columns)]


def table_i(tasks: Mapping) -> str:
    """Table I: the paper's figures beside ours, per task, under each difference metric
    (``{metric: {task: figures}}``, or one metric's ``{task: figures}``)."""
    by_metric = _by_metric(tasks)
    columns = _columns(by_metric)
    rows = [
        ("success %, sequence", lambda t, m: _pct(m["sequence"]["success_rate"]) + _met(m["sequence"]["success_rate"], _goal(t, "sequence")),
         lambda p: f"{p['sequence_success']:.1f}"),
        ("success %, single image", lambda t, m: _pct(m["single"]["success_rate"]) + _met(m["single"]["success_rate"], _goal(t, "single")),
         lambda p: f"{p['single_success']:.1f}"),
        ("no deviation % (sequence, of successes)",
         lambda t, m: _pct(m["sequence"]["no_deviation_rate"]) + _met(m["sequence"]["no_deviation_rate"], _goal(t, "no_deviation")),
         lambda p: f"{p['no_deviation']:.1f}"),
        ("no deviation % (single, of successes)", lambda t, m: _pct(m["single"]["no_deviation_rate"]), lambda p: "-"),
        ("extra steps median / max / min (sequence)", lambda t, m: _steps(m["sequence"]["extra_steps"]),
         lambda p: _steps(p["extra_steps"])),
        ("extra steps median / max / min (single)", lambda t, m: _steps(m["single"]["extra_steps"]), lambda p: "-"),
    ]
    lines = _header("figure", columns, by_metric)
    for name, ours, paper in rows:
        cells = [paper(PAPER_FIGURES[t]) if m is None else ours(t, by_metric[m][t]) for t, m in columns]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_ii(tasks: Mapping) -> str:
    """Table II (single image), laid out as :func:`table_i`."""
    by_metric = _by_metric(tasks)
    columns = _columns(by_metric)
    rows = [("correct first action %", "correct_single_image_action_rate", "correct_single_image_action", None)]
    rows += [(f"{'successful' if k.startswith('success') else 'failed'}: first action "
              f"{'correct' if k.endswith('_correct') else 'incorrect'} %", "first_state", "first_state", k)
             for k in ("success_correct", "success_incorrect", "failure_correct", "failure_incorrect")]
    lines = _header("figure (single image)", columns, by_metric)
    for name, ours_key, paper_key, sub in rows:
        cells = []
        for t, m in columns:
            if m is None:
                paper = PAPER_FIGURES[t][paper_key] if sub is None else PAPER_FIGURES[t][paper_key][sub]
                cells.append(f"{paper:.1f}")
            else:
                figures = by_metric[m][t]
                ours = figures.get(ours_key) if sub is None else (figures.get(ours_key) or {}).get(sub)
                goal = _goal(t, "first_action") if sub is None else None
                cells.append(_pct(ours) + ("" if goal is None else _met(ours, goal)))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def predictors_table(predictors: Mapping[str, dict]) -> str:
    lines = ["| predictor | val MSE | copy-last MSE | ratio | goal <= 0.2 |", "|---|---|---|---|---|"]
    for name, m in predictors.items():
        verdict = "met" if m["ratio"] <= RATIO_GOAL else f"missed by {m['ratio'] - RATIO_GOAL:.3f}"
        lines.append(f"| {name} | {m['val_mse']:.5f} | {m['copy_last_mse']:.5f} | {m['ratio']:.3f} | {verdict} |")
    return "\n".join(lines)


def prediction_check_table(check: Mapping[str, Mapping]) -> str:
    metrics = sorted({m for figures in check.values() for m in figures["first_action_correct"]})
    lines = ["| task | P nearest the expert's true outcome % | Q(a) nearest its own true outcome % | "
             + " | ".join(f"first action right, `{m}` %" for m in metrics) + " |",
             "|---|---|---|" + "---|" * len(metrics)]
    for task, figures in check.items():
        goals = GOALS.get(task, {})
        lines.append(f"| {task} | {_pct(figures['expert_nearest_true_outcome'])}"
                     f"{_met(figures['expert_nearest_true_outcome'], goals.get('expert_nearest'))} | "
                     f"{_pct(figures['actions_nearest_own_outcome'])} | "
                     + " | ".join(_pct(figures["first_action_correct"][m])
                                  + _met(figures["first_action_correct"][m], goals.get("first_action"))
                                  for m in metrics) + " |")
    rows = sorted({y for figures in check.values() for y in figures.get("expert_nearest_true_outcome_by_row", {})},
                  key=int)
    if rows:
        lines += ["", "P nearest the expert's true outcome, % of each row's starts (row 0 at the bottom):", "",
                  "| task | " + " | ".join(f"row {y}" for y in rows) + " |", "|---|" + "---|" * len(rows)]
        for task, figures in check.items():
            by_row = figures.get("expert_nearest_true_outcome_by_row", {})
            lines.append(f"| {task} | " + " | ".join(_pct(by_row[y]) if y in by_row else "-" for y in rows) + " |")
    return "\n".join(lines)


def _seen_against_true_line(seen: Mapping | None, run: Mapping | None) -> list[str]:
    """One line: how many cells the camera saw differ from the sim's true cells (none expected)."""
    modes = "" if not run else (f" Motion: `{run.get('motion')}`; robot in the images: "
                                f"`{run.get('robot_images')}`; views normalised to the training room: "
                                f"`{run.get('normalisation', 'none')}`.")
    if seen is None:
        return [modes.strip()] if modes else []
    if seen.get("mismatches") is None:
        return [f"Cells seen against true cells: no truth to compare with (not a simulation).{modes}"]
    return [f"Cells seen against true cells: {seen['mismatches']} of {seen['compared']} differ "
            f"(metrics.json `cells_seen_vs_true`).{modes}"]


def report_markdown(metrics: Mapping, images: Mapping[str, Sequence[str]], command: str,
                    comparison: Mapping[str, Mapping] | None = None, notes: Sequence[str] = (),
                    check: Mapping[str, Mapping] | None = None) -> str:
    """report.md from a metrics document; ``images``: section name -> relative PNG paths;
    ``comparison``: other metric name -> its metrics document's ``tasks`` (same runs, other metric);
    ``check``: the per-prediction check against the simulator's true images."""
    cfg = metrics["config"]
    timing = metrics["timing_s"]
    by_metric = {cfg.get("metric", "ours"): metrics["tasks"], **(comparison or {})}
    parts = [
        "# Learning from Prediction: reproduction in simulation",
        "",
        f"Command: `{command}`. Driver: `{cfg.get('driver')}`; difference metric: `{cfg.get('metric')}`; "
        f"{cfg.get('starts_per_task') or 'all'} starts per task; at most {cfg.get('max_steps')} steps; "
        f"recovery: `{cfg.get('recovery', 'none')}` (lfp/policy/loop_breaking.py).",
        *_seen_against_true_line(metrics.get("cells_seen_vs_true"), metrics.get("run")),
        "Rates are % of trajectories (no-deviation and extra steps: of the successful ones), as "
        "the repository's `docs/protocol.md` defines them; the paper's figures are Tow et al. (2017), Tables I and II.",
        "",
        "## Table I",
        "",
        f"Each of our columns is a full evaluation from every start{'' if not cfg.get('starts_per_task') else ' of the sample'} "
        "with the same networks and driver; the metric that compared P with each Q(a) names it.",
        "",
        table_i(by_metric),
        "",
        "## Table II",
        "",
        table_ii(by_metric),
    ]
    if check:
        parts += ["", "## Each prediction on its own (single image, every start, against the simulator's true images)",
                  "", prediction_check_table(check)]
    parts += ["", "## Predictors (validation MSE against copying the last frame)", "",
              predictors_table(metrics["predictors"]), "",
              "## Timing", "", "| stage | seconds |", "|---|---|"]
    parts += [f"| {stage} | {seconds:.0f} |" for stage, seconds in timing.items()]
    if "train_and_evaluate" in timing:
        parts += ["", "Training and evaluation overlap: a task's evaluations start as soon as its expert and the "
                      "action predictors are trained (`train`: until the last predictor was trained; `evaluate`: "
                      "from the first evaluation's start to the last one's end)."]
    total = timing.get("total")
    if total is not None:
        verdict = "met" if total <= 1800 else f"missed by {(total - 1800) / 60:.1f} min"
        parts += ["", f"Whole run: {total / 60:.1f} min (goal <= 30 min: {verdict})."]
    if notes:
        parts += ["", "## Notes", ""] + [f"- {note}" for note in notes]
    parts += ["", "## Configuration", "", "```json", json.dumps(cfg, indent=2), "```"]
    for section, paths in images.items():
        parts += ["", f"## {section}", ""] + [f"![{Path(p).stem}]({p})" for p in paths]
    return "\n".join(parts) + "\n"
