"""The robustness suite's table: a row per group (perturbation, task, mode) of ``results.json``
(:mod:`lfp_baxter.lfp.evaluation.robustness`), its success set against the unperturbed group's on
the same starts, and whether it meets the suite's goal; as rows and as a docs-ready markdown table."""

from __future__ import annotations

from collections.abc import Collection

__all__ = ["BASELINE", "GOAL_RATIO", "markdown_table", "pct", "table_rows"]

BASELINE = "none"  # the unperturbed scene's group name
GOAL_RATIO = 0.98  # at least 98% of the unperturbed success rate on the same starts, in every mode


def table_rows(results: dict) -> list[dict]:
    """One row per group: success, ratio to the unperturbed group, goal met (sequence mode)."""
    groups = results["groups"]
    rows = []
    for key, entry in groups.items():
        name, task, mode = key.rsplit("/", 2)
        base = _baseline_success(groups.get(f"{BASELINE}/{task}/{mode}", {}), entry.get("starts"))
        success = entry.get("figures", {}).get("success_rate") if "skipped" not in entry else None
        ratio = None if success is None or not base else success / base
        rows.append({"perturbation": name, "task": task, "mode": mode, "starts": len(entry.get("starts", [])),
                     "success": success, "ratio": ratio,
                     "goal_met": None if ratio is None or name == BASELINE else ratio >= GOAL_RATIO,
                     "room": entry.get("figures", {}).get("room"),  # the drift record's (room_changes)
                     "note": entry.get("skipped") or (f"the robot could not start: {entry['error'].split(':')[0]}"
                                                      if "error" in entry else None)})
    return rows


def _baseline_success(baseline: dict, starts) -> float | None:
    """The unperturbed success rate over ``starts`` (a perturbation may leave some out)."""
    outcomes = {(x, y): ok for x, y, ok in baseline.get("outcomes", [])}
    if starts and outcomes and all(tuple(s) in outcomes for s in starts):
        return sum(outcomes[tuple(s)] for s in starts) / len(starts)
    return baseline.get("figures", {}).get("success_rate")


def pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f}%"


def markdown_table(results: dict, names: Collection[str] | None = None) -> str:
    """The table perturbation x task x mode, docs-ready; only the perturbations in ``names`` if given."""
    lines = [f"| perturbation | task | mode | starts | success | of unperturbed | goal (>= {GOAL_RATIO:.0%}) |",
             "|---|---|---|---|---|---|---|"]
    for row in table_rows(results):
        if names is not None and row["perturbation"] not in names:
            continue
        goal = {None: "-" if row["perturbation"] == BASELINE else "n/a",
                True: "met", False: "**missed**"}[row["goal_met"]]
        if row["note"]:
            goal = f"{goal} ({row['note']})"
        lines.append(f"| {row['perturbation']} | {row['task']} | {row['mode']} | {row['starts']} | "
                     f"{pct(row['success'])} | {pct(row['ratio'])} | {goal} |")
    return "\n".join(lines) + "\n"
