"""Severity sweeps for the robustness suite: one kind of change at several strengths.

``lfp robustness --sweep`` adds the perturbations :func:`sweep_perturbations` names to the run
(parametric ``KIND=VALUE`` points and a few combinations, the syntax of
``drivers/mujoco_sim/perturbations.py``); they are ordinary groups of ``results.json``, so a
sweep resumes like the rest. The report gets, per sweep, the success at every strength with its
ratio to the unperturbed success on the same starts (the nominal strength is the baseline group
``none``), the goal over the middle of the range, and ``OUT/sweeps.png``: success against
strength, a panel per sweep, a line per (task, mode).

Any group named ``KIND=NUMBER`` of a sweep's kind is a point of it, run with ``--sweep`` or not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_bytes_atomic
from lfp_baxter.lfp.evaluation.robustness_table import BASELINE, markdown_table, pct, table_rows

GOAL_RATIO = 0.95  # over the middle of a sweep's range
GOAL_MODES = ("sequence", "single")  # judged in both modes, as the suite's own goal


@dataclass(frozen=True)
class Sweep:
    kind: str  # what is swept, the panel's title (the perturbation's kind: ``light`` for ``light=F``)
    label: str  # the x axis
    values: tuple[float, ...]
    nominal: float  # the unperturbed scene's value: the baseline group
    middle: tuple[float, float] | None = None  # the goal's range, ends included
    # The perturbation of one strength, ``{}`` where it goes; None: ``KIND={}``.
    template: str | None = None
    family: str = "static"  # "over-time": the room changes during the run (SWEEP_FAMILIES)

    def name(self, value: float) -> str:
        return (self.template or f"{self.kind}={{}}").format(f"{value:g}")

    def value_of(self, perturbation: str) -> float | None:
        """The strength a group's perturbation name gives this sweep, or None if not one of its points."""
        head, _, tail = (self.template or f"{self.kind}={{}}").partition("{}")
        if not (perturbation.startswith(head) and perturbation.endswith(tail)) or len(perturbation) <= len(head + tail):
            return None
        text = perturbation[len(head): len(perturbation) - len(tail)]
        if "," in text or ":" in text:
            return None
        try:
            return float(text)
        except ValueError:
            return None


SWEEPS = (
    Sweep("light", "every light, x nominal", (0.4, 0.6, 0.8, 1.2, 1.5, 2.0), 1.0, (0.6, 1.5)),
    Sweep("puck-size", "puck diameter, x nominal", (0.8, 0.9, 1.1, 1.2), 1.0, (0.85, 1.15)),
    Sweep("noise", "image noise sigma, grey levels", (4, 8, 16), 0.0),
    Sweep("blur", "image blur sigma, px", (1, 2, 3), 0.0),
    Sweep("camera-shift", "camera moved, m (recalibrated)", (0.01, 0.03, 0.06), 0.0),
    Sweep("camera-tilt", "camera turned, degrees (recalibrated)", (1, 3, 6), 0.0),
    # The room changing while the robot works, after it calibrated (drivers/mujoco_sim's changes
    # over time, counted in the robot's frames): it must follow, or say once what it cannot.
    Sweep("light-ramp", "light after a ramp over 50 frames, x calibration's", (0.4, 0.6, 0.8, 1.25, 1.5, 2.0), 1.0,
          (0.6, 1.5), "light-ramp={}:50", "over-time"),
    Sweep("knock-shift", "camera knocked at frame 40: image shift, px", (1, 2, 4, 8), 0.0, (2, 4),
          "camera-knock={}:0:40", "over-time"),
    Sweep("knock-tilt", "camera knocked at frame 40: turned, degrees", (0.5, 1, 2, 4), 0.0, (1, 2),
          "camera-knock=0:{}:40", "over-time"),
)
SWEEP_FAMILIES = ("static", "over-time")
COMBINATIONS = ("light=0.6,noise=8,camera-moved", "table-texture,puck-size=0.9,blur=1.5",
                "light-side,distractor,table-colour")


def sweep_perturbations(family: str = "static") -> list[str]:
    """What ``--sweep FAMILY`` runs: every point of the family's sweeps; the static family then
    the combinations."""
    if family not in SWEEP_FAMILIES:
        raise ValueError(f"unknown sweep family {family!r}: choose from {', '.join(SWEEP_FAMILIES)}")
    points = [s.name(v) for s in SWEEPS if s.family == family for v in s.values]
    return points + (list(COMBINATIONS) if family == "static" else [])


# -- the figures -------------------------------------------------------------------------------
def sweep_rows(results: dict) -> list[dict]:
    """One row per (sweep, task, mode) with at least one point run: ``points`` maps each strength
    (the nominal one from the baseline) to (success, ratio to the baseline on the same starts)."""
    rows = table_rows(results)
    baseline = {(r["task"], r["mode"]): r for r in rows if r["perturbation"] == BASELINE}
    out = []
    for sweep in SWEEPS:
        points: dict[tuple[str, str], dict[float, tuple]] = {}
        rooms: dict[tuple[str, str], dict[float, dict]] = {}
        for r in rows:
            value = sweep.value_of(r["perturbation"])
            if value is not None:
                points.setdefault((r["task"], r["mode"]), {})[value] = (r["success"], r["ratio"])
                if r.get("room") is not None:
                    rooms.setdefault((r["task"], r["mode"]), {})[value] = r["room"]
        for (task, mode), found in points.items():
            base = baseline.get((task, mode))
            if base is not None:
                found[sweep.nominal] = (base["success"], 1.0 if base["success"] else None)
            out.append({"sweep": sweep, "task": task, "mode": mode, "points": dict(sorted(found.items())),
                        "rooms": rooms.get((task, mode), {}), "goal_met": middle_goal(sweep, mode, found)})
    return out


def middle_goal(sweep: Sweep, mode: str, points: dict[float, tuple]) -> bool | None:
    """Whether every strength in the middle of the range keeps >= 95% of the unperturbed success:
    False as soon as one does not; None without a goal (no middle, single mode) or while one of the
    planned middle points has no ratio yet."""
    if sweep.middle is None or mode not in GOAL_MODES:
        return None
    lo, hi = sweep.middle
    planned = {v for v in sweep.values if lo <= v <= hi}
    middle = {v: ratio for v, (_, ratio) in points.items() if lo <= v <= hi and v != sweep.nominal}
    if any(ratio is not None and ratio < GOAL_RATIO for ratio in middle.values()):
        return False
    return None if any(middle.get(v) is None for v in planned) else True


# -- the tables --------------------------------------------------------------------------------
def _goal_text(sweep: Sweep, mode: str, met: bool | None) -> str:
    if sweep.middle is None or mode not in GOAL_MODES:
        return "-"
    return {None: "n/a", True: "met", False: "**missed**"}[met]


def sweep_table(sweep: Sweep, rows: list[dict]) -> str:
    """One sweep's table: a column per strength, each cell success (of unperturbed)."""
    values = sorted({v for r in rows for v in r["points"]} | set(sweep.values) | {sweep.nominal})
    heads = [f"{v:g} (none)" if v == sweep.nominal else f"{v:g}" for v in values]
    goal = (f"goal: >= {GOAL_RATIO:.0%} of unperturbed over {sweep.middle[0]:g}-{sweep.middle[1]:g} "
            f"({', '.join(GOAL_MODES)})" if sweep.middle else "goal")
    lines = [f"| task | mode | {' | '.join(heads)} | {goal} |", "|---|---|" + "---|" * (len(values) + 1)]
    for r in rows:
        cells = [_cell(r["points"].get(v), r.get("rooms", {}).get(v)) for v in values]
        lines.append(f"| {r['task']} | {r['mode']} | {' | '.join(cells)} | "
                     f"{_goal_text(sweep, r['mode'], r['goal_met'])} |")
    return "\n".join(lines) + "\n"


def _cell(point: tuple | None, room: dict | None = None) -> str:
    """Success (of unperturbed); where the room changed during the run, the starts lost after the
    change and whether the robot stopped on a fault it named."""
    if point is None:
        return "-"
    success, ratio = point
    if success is None:
        return "-"
    text = f"{pct(success)} ({pct(ratio)})"
    if room is not None and room.get("change_at") is not None:
        text += f", lost {room['lost_after_change']}"
        if room.get("faults"):
            text += f", fault ({room.get('not_run', 0)} not run)"
    return text


def sweep_section(results: dict, out: Path) -> str:
    """The report's sweeps part (writing ``OUT/sweeps.png``), or "" when no sweep ran."""
    rows = sweep_rows(results)
    combinations = [n for n in results.get("perturbations", {}) if "," in n]
    if not rows and not combinations:
        return ""
    parts = ["\n## Severity sweeps\n"]
    if rows:
        write_sweep_plot(rows, out / "sweeps.png")
        parts.append("Success against strength, a panel per sweep (the nominal strength: the unperturbed "
                     "scene); each cell: success (of the unperturbed success on the same starts); where the room "
                     "changed during the run, the starts lost after the change, and a fault where the robot "
                     "stopped on a change it named (the starts it did not run count as failures).\n\n"
                     "![success against severity](sweeps.png)\n")
    for sweep in SWEEPS:
        mine = [r for r in rows if r["sweep"] is sweep]
        if mine:
            parts.append(f"### {sweep.kind}: {sweep.label}\n\n{sweep_table(sweep, mine)}")
    if combinations:
        parts.append(f"### Combinations\n\n{markdown_table(results, combinations)}")
    return "\n".join(parts)


# -- the plot ----------------------------------------------------------------------------------
PANEL = (300, 440)  # height, width of one sweep's panel
COLUMNS = 3
LEGEND_H = 34
# (task, mode) -> BGR; sequence solid and thick, single thin
GOAL_SHADE = (225, 245, 225)
COLOURS = [(200, 80, 30), (30, 30, 200), (40, 150, 40), (150, 40, 150), (0, 140, 220), (90, 90, 90)]


def write_sweep_plot(rows: list[dict], path: Path) -> Path:
    """``path``: success (0-100%) against strength, one panel per sweep in ``SWEEPS``'s order of
    each family that ran (an empty one says so), one line per (task, mode), a shared legend on
    top; drawn with OpenCV."""
    import cv2  # here: the CLI that parses --sweep imports this module

    series = list(dict.fromkeys((r["task"], r["mode"]) for r in rows))
    colour = {s: COLOURS[i % len(COLOURS)] for i, s in enumerate(series)}
    families = {r["sweep"].family for r in rows}
    shown = [sweep for sweep in SWEEPS if sweep.family in families]
    n_rows = -(-len(shown) // COLUMNS)
    image = np.full((LEGEND_H + n_rows * PANEL[0], COLUMNS * PANEL[1], 3), 255, np.uint8)
    _draw_legend(image, series, colour)
    for k, sweep in enumerate(shown):
        top, left = LEGEND_H + (k // COLUMNS) * PANEL[0], (k % COLUMNS) * PANEL[1]
        image[top:top + PANEL[0], left:left + PANEL[1]] = _panel(
            sweep, [(r, colour[(r["task"], r["mode"])]) for r in rows if r["sweep"] is sweep])
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"could not encode {path} as PNG")
    return write_bytes_atomic(path, encoded.tobytes())


def _draw_legend(image: np.ndarray, series: list[tuple[str, str]], colour: dict) -> None:
    import cv2  # here: the CLI that parses --sweep imports this module

    x = 12
    for task, mode in series:
        c = colour[(task, mode)]
        cv2.line(image, (x, 18), (x + 24, 18), c, 3 if mode == "sequence" else 1, cv2.LINE_AA)
        label = f"{task} {mode}"
        cv2.putText(image, label, (x + 30, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
        x += 50 + cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)[0][0]
    cv2.rectangle(image, (x, 10), (x + 24, 26), GOAL_SHADE, -1)
    cv2.putText(image, f"goal's range: >= {GOAL_RATIO:.0%} of unperturbed ({', '.join(GOAL_MODES)})", (x + 30, 23),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)


def _panel(sweep: Sweep, lines: list[tuple[dict, tuple]]) -> np.ndarray:
    """One sweep's axes (y: 0-100%, x: its strengths, the goal's middle range shaded) and lines."""
    import cv2  # here: the CLI that parses --sweep imports this module

    h, w = PANEL
    panel = np.full((h, w, 3), 255, np.uint8)  # its own array: OpenCV draws into contiguous ones only
    left, right, top, bottom = 52, w - 16, 30, h - 48
    values = sorted({v for r, _ in lines for v in r["points"]} | set(sweep.values) | {sweep.nominal})
    low, high = values[0], values[-1] if values[-1] > values[0] else values[0] + 1

    def x_of(v: float) -> int:
        return int(round(left + (right - left) * (v - low) / (high - low)))

    def y_of(success: float) -> int:
        return int(round(bottom - (bottom - top) * success))

    font = cv2.FONT_HERSHEY_SIMPLEX
    if sweep.middle is not None:
        cv2.rectangle(panel, (x_of(sweep.middle[0]), top), (x_of(sweep.middle[1]), bottom), GOAL_SHADE, -1)
    for success in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = y_of(success)
        cv2.line(panel, (left, y), (right, y), (225, 225, 225), 1)
        cv2.putText(panel, f"{success * 100:.0f}", (left - 30, y + 4), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for v in values:
        x = x_of(v)
        cv2.line(panel, (x, bottom), (x, bottom + 4), (0, 0, 0), 1)
        text = f"{v:g}"
        width = cv2.getTextSize(text, font, 0.38, 1)[0][0]
        cv2.putText(panel, text, (x - width // 2, bottom + 17), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(panel, (left, top), (right, bottom), (0, 0, 0), 1)
    title_w = cv2.getTextSize(sweep.kind, font, 0.55, 1)[0][0]
    cv2.putText(panel, sweep.kind, ((left + right - title_w) // 2, top - 10), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(panel, "success %", (4, top - 10), font, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(panel, sweep.label, (left, h - 10), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    if not lines:
        cv2.putText(panel, "not run", (left + 20, (top + bottom) // 2), font, 0.6, (120, 120, 120), 1, cv2.LINE_AA)
    for r, c in lines:
        points = [(x_of(v), y_of(s)) for v, (s, _) in r["points"].items() if s is not None]
        thickness = 2 if r["mode"] == "sequence" else 1
        if len(points) > 1:
            cv2.polylines(panel, [np.array(points, np.int32)], False, c, thickness, cv2.LINE_AA)
        for p in points:
            cv2.circle(panel, p, 3, c, -1, cv2.LINE_AA)
    return panel
