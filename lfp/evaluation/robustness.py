"""The robustness suite: the evaluation again under one change of the scene at a time.

``lfp robustness`` runs the unperturbed baseline and then each named perturbation of the
simulated world (``drivers/mujoco_sim/perturbations.py``: light, table, puck, a distractor, image
noise and blur, the human's sleeve, the camera moved) for every (task, mode), on the same starts.
Each (perturbation, task, mode) is a *group*; a finished group's summary is kept in
``results.json`` (written atomically after every group), so a rerun goes on where it stopped.
The learning side never imports the simulation: the command's composition root (``lfp_baxter.lfp.app.cli``)
hands in how to open a driver, how to calibrate one, and what each perturbation needs, as
plain data.

What each perturbation needs beyond its changed world:
* ``recalibrate`` (camera-moved): ``lfp calibrate`` through the perturbed driver, once, into
  ``OUT/calibration/NAME``; its groups evaluate with that calibration.
* ``demonstrations`` (sleeve-colour): the sleeve is only ever seen in the human's demonstrations,
  so its groups evaluate the experts retrained on demonstrations recorded with it
  (``--sleeve-models``: a folder with those experts and the unchanged action predictors) in the
  unperturbed world; without that folder its groups are skipped, saying why.
* ``avoid_cells`` (distractor): the starts whose expert path crosses those cells are left out.
* ``over_time`` (a light ramp, the camera knocked, ...: the room changes while the robot works,
  counted in its own frames): each group runs on a driver of its own, calibrated in the room as
  it was, so that every group meets the change at the same point; no picture is drawn. A group
  that stops on a change the robot cannot follow (``RoomChangedError``) counts the starts it did
  not run as failures and says so (``figures.not_run``); the drift record's figures
  (:mod:`lfp_baxter.lfp.evaluation.room_changes`) are in ``figures.room``.

A group's figures are :func:`lfp_baxter.lfp.evaluation.evaluate.summarise`'s; every failure keeps its first wrong
decision (the cell, the action the expert's rule wanted, the one chosen, the scores) so the
report can say which prediction went wrong. Each group also keeps how it ran (``run``: the
policy's recovery, the driver's motion and robot-image mode) and how many cells the camera saw
differ from the sim's truth (``cells_seen_vs_true``).

The report (:func:`write_report`) gathers the table (:mod:`lfp_baxter.lfp.evaluation.robustness_table`), the
scenes' pictures (:mod:`lfp_baxter.lfp.evaluation.robustness_pictures`) and the severity sweeps
(:mod:`lfp_baxter.lfp.evaluation.robustness_sweeps`).
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lfp_baxter.core.atomic_files import write_json_atomic, write_text_atomic
from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.lfp.evaluation.evaluate import cell_mismatches, evaluate, summarise
from lfp_baxter.lfp.evaluation.report import driver_modes
from lfp_baxter.lfp.evaluation.robustness_pictures import write_picture
from lfp_baxter.lfp.evaluation.robustness_sweeps import sweep_section
from lfp_baxter.lfp.evaluation.robustness_table import BASELINE, markdown_table
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.tasks.catalogue import get_task

RESULTS_VERSION = 3  # 2: the views' normalisation is part of the setup; 3: every policy option (PolicyConfig) is


@dataclass(frozen=True)
class PerturbationInfo:
    """What the learning side knows of a perturbation (from ``Perturbation.summary()``)."""

    name: str
    description: str
    avoid_cells: tuple[Cell, ...] = ()
    recalibrate: bool = False
    demonstrations: bool = False
    over_time: bool = False  # the room changes during the run (counted in the robot's frames or sim time)

    @classmethod
    def from_summary(cls, summary: dict) -> PerturbationInfo:
        return cls(summary["name"], summary["description"], tuple(Cell(x, y) for x, y in summary["avoid_cells"]),
                   bool(summary["recalibrate"]), bool(summary["demonstrations"]), bool(summary.get("changes_over_time")))


BASELINE_INFO = PerturbationInfo(BASELINE, "the nominal scene")


def file_name(perturbation: str) -> str:
    """The perturbation's name as a file or folder name (results stay keyed by the name itself):
    ``=``, ``,`` and ``.`` are kept (``light=0.6,noise=8``); anything else but letters, digits and
    ``-`` becomes ``_`` (``tint=1:0.9:0.8``'s colons: not allowed in Windows names, a scheme in links)."""
    return re.sub(r"[^A-Za-z0-9._=,-]", "_", perturbation)


@dataclass
class RobustnessConfig:
    models: Path
    out: Path
    perturbations: Sequence[PerturbationInfo]  # the baseline is added first
    tasks: Sequence[str] = ("movetopos", "pushpull")  # names or task files' paths (lfp_baxter.lfp.tasks.catalogue.get_task)
    modes: Sequence[str] = ("sequence", "single")
    sample: int = 0
    policy: PolicyConfig = field(default_factory=PolicyConfig)  # every option of it is part of the setup
    max_steps: int = 50
    driver: str = "sim"  # the base driver spec; a perturbation adds +perturb=NAME
    sleeve_models: Path | None = None
    progress: bool = True
    pictures: bool = True
    device: str = "cpu"
    picture_cell: Cell = field(default_factory=lambda: Cell(3, 2))


def sampled_starts(task, sample: int, avoid: Sequence[Cell] = ()) -> list[Cell]:
    """``lfp evaluate --sample``'s starts (every len // sample-th), less those whose expert path
    crosses a cell in ``avoid``."""
    starts = task.starts[:: max(1, len(task.starts) // sample)] if sample else task.starts
    return [s for s in starts if not set(task.expert_path(s)) & set(avoid)]


def _first_wrong_decision(task, result) -> dict | None:
    """The first step that did not take the puck where the expert's path goes next, with the
    action chosen and its scores (the expert path: a name the task rewrite keeps)."""
    for step, cell in enumerate(result.visited[:-1]):
        if not GRID.contains(cell) or task.is_goal(cell):
            return None
        try:
            path = task.expert_path(cell)
        except Exception:  # noqa: BLE001 - no expert path from here: nothing to compare with
            return None
        if len(path) > 1 and result.visited[step + 1] != path[1]:
            scores = result.scores[step] if step < len(result.scores) else {}
            return {"step": step, "cell": cell.as_list(), "expert_next": path[1].as_list(),
                    "chosen": result.actions[step].value if step < len(result.actions) else None,
                    "reached": result.visited[step + 1].as_list(), "scores": scores.get(result.metric, scores)}
    return None


def _failure(task, result) -> dict:
    return {"start": result.start.as_list(), "visited": [c.as_list() for c in result.visited],
            "actions": [a.value for a in result.actions], "error": result.error,
            "first_wrong_decision": _first_wrong_decision(task, result)}


class Robustness:
    """Runs the groups and keeps ``results.json``; see the module docstring."""

    def __init__(self, config: RobustnessConfig, open_driver: Callable, calibrate: Callable[[str, Path], None],
                 policy_for: Callable[[Path, str], Callable], run_starts: Callable | None = None) -> None:
        """``open_driver(spec, calibration_dir)``: a configured driver (context manager).
        ``calibrate(spec, folder)``: ``lfp calibrate --driver spec --out folder``.
        ``policy_for(models, mode)``: a callable ``(driver, task) -> Policy`` (the one of
        ``config.policy``).
        ``run_starts(spec, calibration_dir, make_policy, task, starts, max_steps, log)``: where a
        group's starts run (``--executor ray``: :class:`lfp_baxter.lfp.runtime.executors.ray_evaluation.ScenePools`);
        None: :func:`lfp_baxter.lfp.evaluation.evaluate.evaluate` through the scene's driver here."""
        self.config, self.open_driver, self.calibrate, self.policy_for = config, open_driver, calibrate, policy_for
        self.run_starts = run_starts
        self.path = config.out / "results.json"
        self.results = self._load()

    # -- bookkeeping ---------------------------------------------------------------------------
    def _setup(self) -> dict:
        c = self.config
        return {"version": RESULTS_VERSION, "models": str(c.models), "sample": c.sample, "max_steps": c.max_steps,
                "driver": c.driver, "policy": c.policy.spec()}

    def _load(self) -> dict:
        setup = self._setup()
        try:
            results = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {"setup": setup, "perturbations": {}, "groups": {}}
        if results.get("setup") != setup:
            raise ValueError(f"{self.path} holds results of another setup ({results.get('setup')}); "
                             f"this run is {setup}: give another --out")
        return results

    def _save(self) -> None:
        self.config.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.path, self.results)

    @staticmethod
    def key(perturbation: str, task: str, mode: str) -> str:
        return f"{perturbation}/{task}/{mode}"

    def _finished(self, key: str) -> bool:
        """A group ran (or the robot could not start for it); a skipped one runs when it can."""
        entry = self.results["groups"].get(key)
        return entry is not None and "skipped" not in entry

    def _say(self, text: str) -> None:
        if self.config.progress:
            print(f"robustness: {text}", file=sys.stderr, flush=True)

    # -- running -------------------------------------------------------------------------------
    def run(self) -> dict:
        c = self.config
        infos = [BASELINE_INFO, *[p for p in c.perturbations if p.name != BASELINE]]
        groups = [(p, get_task(t), m) for p in infos for t in c.tasks for m in c.modes]
        for p in infos:
            self.results["perturbations"][p.name] = {"description": p.description,
                                                     "avoid_cells": [x.as_list() for x in p.avoid_cells]}
        done = sum(self._finished(self.key(p.name, t.name, m)) for p, t, m in groups)
        self._say(f"{len(groups)} groups ({len(infos)} scenes x {len(c.tasks)} tasks x {len(c.modes)} modes), "
                  f"{done} kept from {self.path}")
        for p in infos:
            todo = [(t, m) for q, t, m in groups if q is p and not self._finished(self.key(p.name, t.name, m))]
            picture = c.out / "pictures" / f"{file_name(p.name)}.png"
            could_not_start = any("error" in self.results["groups"].get(self.key(p.name, t.name, m), {})
                                  for t in map(get_task, c.tasks) for m in c.modes)
            if p.over_time:  # a change over time runs on each group's own frames: a driver of its own each
                for group in todo:
                    self._run_scene(p, [group], None)
            elif todo or (c.pictures and not picture.exists() and not could_not_start):
                self._run_scene(p, todo, picture)
        self._save()
        return self.results

    def _scene(self, p: PerturbationInfo) -> tuple[str, Path | None, Path]:
        """(driver spec, calibration folder or None, models) for a perturbation's groups."""
        c = self.config
        if p.demonstrations:  # the world the robot acts in is the nominal one; its experts are not
            return c.driver, None, c.sleeve_models
        spec = c.driver if p.name == BASELINE else f"{c.driver}+perturb={p.name}"
        calibration = None
        if p.recalibrate:
            calibration = c.out / "calibration" / file_name(p.name)
            if not (calibration / "camera_pose.yaml").exists() and not calibration.exists():
                self._say(f"{p.name}: lfp calibrate --driver {spec} --out {calibration}")
                self.calibrate(spec, calibration)
        return spec, calibration, c.models

    def _record(self, key: str, entry: dict) -> None:
        self.results["groups"][key] = entry
        self._save()

    def _run_scene(self, p: PerturbationInfo, todo, picture: Path) -> None:
        c = self.config
        if p.demonstrations and c.sleeve_models is None:
            for task, mode in todo:
                self._record(self.key(p.name, task.name, mode), {
                    "skipped": "needs experts retrained on demonstrations recorded with the perturbation "
                               "(--sleeve-models; docs/results/robustness.md says how)"})
            return
        try:
            spec, calibration, models = self._scene(p)
            driver_context = self.open_driver(spec, calibration)
            driver = driver_context.__enter__()
        except Exception as error:  # noqa: BLE001 - e.g. the calibration cannot find the grid: every group fails
            reason = f"{type(error).__name__}: {error}"
            self._say(f"{p.name}: the robot could not start: {reason}")
            for task, mode in todo:
                starts = sampled_starts(task, c.sample, p.avoid_cells)  # each a failure: the robot never started
                self._record(self.key(p.name, task.name, mode), {
                    "error": reason, "starts": [s.as_list() for s in starts],
                    "figures": {"trajectories": len(starts), "success_rate": 0.0}})
            return
        try:
            if c.pictures and picture is not None and not picture.exists():
                task = get_task(c.tasks[0])
                write_picture(driver, p.demonstrations, picture, c.picture_cell, self.policy_for(models, "sequence")(driver, task), task.name)
            for task, mode in todo:
                starts = sampled_starts(task, c.sample, p.avoid_cells)
                key = self.key(p.name, task.name, mode)
                self._say(f"{key}: {len(starts)} starts")
                log = c.out / "trajectories" / f"{file_name(p.name)}-{task.name}-{mode}.jsonl"
                log.unlink(missing_ok=True)
                t0 = time.monotonic()
                policy = self.policy_for(models, mode)(driver, task)  # built here too: it describes the run
                if self.run_starts is None:
                    results = evaluate(driver, policy, task, starts, c.max_steps, log, progress=c.progress)
                else:
                    results = self.run_starts(spec, calibration, self.policy_for(models, mode), task, starts,
                                              c.max_steps, log)
                figures = summarise(results)[task.name][mode]
                not_run = starts[len(results):]  # the robot stopped on a change it could not follow
                if not_run:  # those count against it: the success is over every start it was given
                    figures = {**figures, "trajectories": len(starts), "not_run": len(not_run),
                               "success_rate": sum(r.success for r in results) / len(starts)}
                    figures["room"] = {**figures.get("room", {}), "not_run": len(not_run)}
                seen = cell_mismatches(results)
                self._record(key, {
                    "driver": spec, "calibration": None if calibration is None else str(calibration),
                    "run": {"recovery": getattr(policy, "recovery", None) or "none", **driver_modes(driver.describe()),
                            "normalisation": getattr(getattr(policy, "room", None), "method", "none")},
                    "cells_seen_vs_true": {"mismatches": seen["mismatches"], "compared": seen["compared"]},
                    "models": str(models), "starts": [s.as_list() for s in starts], "figures": figures,
                    "outcomes": [[r.start.x, r.start.y, bool(r.success)] for r in results]
                                + [[s.x, s.y, False] for s in not_run],
                    "failures": [_failure(task, r) for r in results if not r.success],
                    "wall_s": round(time.monotonic() - t0, 1)})
                self._say(f"{key}: success {figures['success_rate']:.3f} over {len(starts)} starts")
        finally:
            driver_context.__exit__(None, None, None)


# -- the report --------------------------------------------------------------------------------
def write_report(results: dict, out: Path) -> Path:
    """``OUT/robustness.md``: the table and the pictures; then, where severity sweeps ran, their
    tables and ``OUT/sweeps.png`` (``lfp/evaluation/robustness_sweeps.py``)."""
    pictures = "\n".join(f"**{name}** ({info['description']})\n\n![{name}](pictures/{file_name(name)}.png)\n"
                         for name, info in results["perturbations"].items()
                         if (out / "pictures" / f"{file_name(name)}.png").exists())
    path = out / "robustness.md"
    write_text_atomic(path, f"# Robustness\n\n{markdown_table(results)}\n{pictures}{sweep_section(results, out)}")
    return path
