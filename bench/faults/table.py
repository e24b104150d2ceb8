"""The suite's table for docs/hardware.md: one row per fault."""

from __future__ import annotations

__all__ = ["SECTION", "render"]

SECTION = "Faults the robot side recovers from"


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


def render(verdicts: list[dict], command: str, machine: str) -> str:
    """The section's body: how it was measured, the table, and the goals met or not."""
    rows = ["| fault | chain | landed in carry | recorded | went on | recovery s | to success s | starts lost / twice / not run |",
            "|---|---|---|---|---|---|---|---|"]
    for v in verdicts:
        landed = {True: "yes", False: "no", None: "no carry"}[v["landed"]["in_carry"]]
        recovery = ("— (none needed)" if not (v["failed"] or v["handed_back"]) else "—") if v["recovery_s"] is None \
            else f"{v['recovery_s']:.2f}"
        success = "—" if v["succeeded_s"] is None else f"{v['succeeded_s']:.2f}"
        went_on = "yes" if v["went_on"] else ("hung" if v["hung"] else f"no (exit {v['client_exit']})")
        # An evaluation that stopped (its robot did not recover in time) left its other starts to
        # a rerun, which resumes: not run, not lost.
        stopped = bool(v["client_exit"]) and not v["hung"]
        lost, not_run = (0, len(v["lost"])) if stopped else (len(v["lost"]), 0)
        rows.append(f"| {_cell(v['fault']['name'])} | {v['fault']['chain']} | {landed} | {_cell(v['recorded'])} | "
                    f"{went_on} | {recovery} | {success} | {lost} / {len(v['twice'])} / {not_run} |")
    passed = sum(v["passed"] for v in verdicts)
    return "\n".join([
        f"Measured with `{command}` on {machine}. Each fault lands while the arm carries the puck (see "
        "bench/faults/inject.py for how it is timed) during an `lfp evaluate` through the chain; *recovery s* is "
        "from the fault's end (topic restored, process up again, link restored) to the start of the bridge's next "
        "command that succeeded (0: one in flight through the fault succeeded), *to success s* to that command's "
        "success (it includes the command's own length, ~1.9 s for a pick-and-place at real time); *recorded* is "
        "what the evaluation's JSON lines say (a start *handed back* ran again from scratch and was scored once).", "",
        *rows, "",
        f"Goals (every fault ends in a run that went on with at most one failed start, with its reason; no start "
        f"lost or scored twice; recovery within 2 s): {passed} of {len(verdicts)} faults meet them.", "",
        *[f"* Not met: {v['fault']['chain']}, {v['fault']['name']}: " + _why_not(v) for v in verdicts if not v["passed"]]])


def _why_not(v: dict) -> str:
    if v["hung"]:
        return "the evaluation hung."
    if not v["went_on"]:
        return f"the evaluation stopped (exit {v['client_exit']}): {v['recorded'][:160]}."
    if v["recovery_s"] is not None and v["recovery_s"] > 2.0:
        return f"the next command came {v['recovery_s']:.1f} s after the fault's end."
    return v["recorded"][:200]
