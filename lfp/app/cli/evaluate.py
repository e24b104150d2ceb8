"""``lfp evaluate`` (the policy from every start of a task, scored; over one robot or a fleet) and
``lfp robustness`` (that evaluation under one change of the simulated scene at a time)."""

from __future__ import annotations

import argparse
import sys
from contextlib import ExitStack
from pathlib import Path

from lfp_baxter.core.output_folder import OutputLayout, check_output_folder, json_has_keys, mark_output_folder
from lfp_baxter.lfp.app.cli.common import (RECORD_HELP, TASK_HELP, add_threads_option, check_device, non_negative_int,
                                           positive_int, tasks)
from lfp_baxter.lfp.experimental.options import ACTION_PREDICTOR_KINDS, POLICY_CHOICES, ExperimentalOptions
from lfp_baxter.lfp.policy.config import PolicyConfig, add_policy_options
from lfp_baxter.lfp.evaluation.robustness_sweeps import SWEEP_FAMILIES
from lfp_baxter.lfp.runtime.executors import EXECUTORS

__all__ = ["EVALUATE_OUTPUT", "ROBUSTNESS_OUTPUT", "add_evaluate_parser", "add_robustness_parser", "run_evaluate",
           "run_robustness"]

_SPEC_KEYS = ("version", "task", "mode", "starts")  # an evaluation's spec (lfp/evaluation/resume.py)


def _evaluation_file(path: Path) -> bool:
    """Whether ``path`` is what lfp evaluate writes, by its content: a log's spec, the log or
    heatmap of an evaluation whose spec is beside it, the summary."""
    if path.name == "summary.json":
        return json_has_keys(path, "metric", "tasks")
    if path.name.endswith(".spec.json"):
        return json_has_keys(path, *_SPEC_KEYS)
    key = path.name.removeprefix("trajectories-").removeprefix("heatmap-").rsplit(".", 1)[0]
    return path.is_file() and json_has_keys(path.with_name(f"trajectories-{key}.spec.json"), *_SPEC_KEYS)


EVALUATE_OUTPUT = OutputLayout("lfp evaluate", ("trajectories-*.jsonl", "trajectories-*.spec.json", "heatmap-*.png",
                                                "summary.json"), _evaluation_file)
ROBUSTNESS_OUTPUT = OutputLayout(
    "lfp robustness", ("results.json", "robustness.md", "pictures", "calibration", "trajectories", "sweeps.png"),
    # a folder from before the mark: its results.json is the suite's (lfp/evaluation/robustness.py)
    lambda path: json_has_keys(path.parent / "results.json", "groups", "perturbations"))


def add_evaluate_parser(sub, experimental: bool = False) -> None:
    """``experimental``: the choices only an ablation uses too (lfp_baxter.lfp.experimental.options)."""
    e = sub.add_parser("evaluate", help="run the policy from every start of a task and score it")
    e.add_argument("--models", type=Path, required=True, help="folder written by lfp train")
    e.add_argument("--out", type=Path, required=True,
                   help="folder for trajectories (JSON lines) and summary.json; a rerun keeps the starts a stopped run "
                        "finished with the same models, task and options (lfp/evaluation/resume.py)")
    e.add_argument("--task", action="append", metavar="TASK", help="evaluate this task: " + TASK_HELP)
    e.add_argument("--mode", choices=("both", "sequence", "single"), default="both")
    add_policy_options(e, choices=POLICY_CHOICES if experimental else None)
    if experimental:
        e.add_argument("--action-predictor", choices=ACTION_PREDICTOR_KINDS, default="four",
                       help="four: the four action networks (up, down, left, right.safetensors); conditional: the one "
                            "action-conditional network (actions.safetensors, train --predictors actions)")
    e.add_argument("--driver", action="append", metavar="SPEC",
                   help="robot backend: sim (default: real arm motion, arm removal), sim+kinematic, sim+robot-hidden "
                        "(the renderer hides the robot: the oracle), zenoh://HOST:PORT/ROBOT_ID; given several times, "
                        "a fleet: the starts spread over the robots (a robot that faults hands its starts to the others)")
    e.add_argument("--calibration", type=Path, help="camera calibration folder (lfp calibrate); default: "
                   "the sim calibrates its camera when it starts")
    e.add_argument("--sample", type=non_negative_int, default=0,
                   help="evaluate about this many evenly spread starts (0: all)")
    e.add_argument("--max-steps", type=positive_int, default=50, help="a start fails after this many actions (default 50)")
    add_threads_option(e)
    e.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N: where the networks run")
    e.add_argument("--no-progress", action="store_true", help="no progress bar (as -q)")
    e.add_argument("--record", type=Path, metavar="FILE.rrd", help=RECORD_HELP)
    add_executor_options(e)
    e.set_defaults(func=run_evaluate)


def add_executor_options(parser, fleet: bool = True) -> None:
    """``--executor`` and what the Ray executor takes (docs/cluster.md)."""
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local: this machine's processes (the default); ray: the starts as tasks on actors of "
                             "the Ray cluster RAY_ADDRESS names, or of a one-node Ray instance started here "
                             "(pip install 'lfp-baxter[ray]'; docs/cluster.md)")
    parser.add_argument("--actors", type=int, default=None,
                        help="--executor ray with one sim driver: this many sim actors (default: the cluster's "
                             "CPUs // --threads)")
    if not fleet:
        return
    parser.add_argument("--robot-resource", action="append", metavar="NAME",
                        help="--executor ray with several --driver: the Ray custom resource each robot's actor needs, "
                             "one per --driver in order (default: a zenoh:// robot's id; a sim: none)")


def add_robustness_parser(sub, experimental: bool = False) -> None:
    rb = sub.add_parser("robustness", help="the evaluation under one change of the simulated scene at a time")
    rb.add_argument("--models", type=Path, required=True, help="folder written by lfp train")
    rb.add_argument("--out", type=Path, required=True, help="folder for results.json, robustness.md, pictures (resumed)")
    rb.add_argument("--perturb", nargs="+", metavar="NAME", help="perturbations to run (default: all; "
                    "the names of drivers/mujoco_sim/perturbations.py, or parametric KIND=VALUE such as light=0.4, "
                    "several in one joined by ',': light=0.6,noise=8); the unperturbed baseline always runs")
    rb.add_argument("--sweep", nargs="?", const="static", choices=SWEEP_FAMILIES, metavar="FAMILY",
                    help="run the severity sweeps (lfp/evaluation/robustness_sweeps.py): 'static' (the default: light, "
                    "puck size, noise, blur, camera moved and turned, each at several strengths, and three "
                    "combinations) or 'over-time' (the room changing while the robot works: a light ramp, the camera "
                    "knocked); with --perturb, those too; the report adds a table per sweep and OUT/sweeps.png")
    rb.add_argument("--task", action="extend", nargs="+", metavar="TASK",
                    help="run the groups of these tasks: " + TASK_HELP)
    rb.add_argument("--mode", nargs="+", choices=("sequence", "single"), default=["sequence", "single"])
    rb.add_argument("--sample", type=non_negative_int, default=12,
                    help="about this many evenly spread starts (default 12; 0: all)")
    add_policy_options(rb, choices=POLICY_CHOICES if experimental else None)
    rb.add_argument("--driver", default="sim", help="base sim driver spec (a perturbation adds +perturb=NAME)")
    rb.add_argument("--sleeve-models", type=Path, help="experts retrained on demonstrations recorded with "
                    "sim+perturb=sleeve-colour, with the action predictors (sleeve-colour is skipped without)")
    rb.add_argument("--max-steps", type=positive_int, default=50, help="a start fails after this many actions (default 50)")
    add_threads_option(rb)
    rb.add_argument("--device", default="cpu", help="cpu (default), cuda or cuda:N: where the networks run")
    rb.add_argument("--no-progress", action="store_true", help="no progress lines (as -q)")
    add_executor_options(rb, fleet=False)
    rb.set_defaults(func=run_robustness)


def run_evaluate(args: argparse.Namespace) -> int:
    check_output_folder(args.out, EVALUATE_OUTPUT)  # before anything runs: a file not its own is refused
    import torch

    from lfp_baxter.core.atomic_files import write_json_atomic
    from lfp_baxter.lfp.evaluation.evaluate import summarise
    from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy, FleetError
    from lfp_baxter.lfp.evaluation.resume import ResumableLog, evaluation_spec

    check_device(args.device)
    torch.set_num_threads(args.threads)
    chosen = tasks(args.task)
    modes = ["sequence", "single"] if args.mode == "both" else [args.mode]
    specs = args.driver or ["sim"]
    progress = not args.no_progress
    if (len(specs) > 1 or args.executor == "ray") and args.record is not None:
        raise ValueError("--record follows one robot in this process; give one --driver and --executor local with it")
    if args.executor == "local" and (args.actors is not None or args.robot_resource):
        raise ValueError("--actors and --robot-resource are for --executor ray")
    # The experts may be built otherwise than the action predictors; the policy checks that all
    # of them see the same view. Every checkpoint is read now: a missing one fails before any robot starts.
    networks = ExperimentalOptions(getattr(args, "action_predictor", "four")).action_networks()
    policies = {mode: CheckpointPolicy(args.models, mode, PolicyConfig.from_args(args), args.device, networks)
                for mode in modes}
    for task in chosen:
        policies[modes[0]].load(task.name)
    mark_output_folder(args.out, EVALUATE_OUTPUT)
    plan = [(task, mode) for task in chosen for mode in modes]

    def starts(task):
        return task.starts[:: max(1, len(task.starts) // args.sample)] if args.sample else task.starts

    # Each evaluation's log keeps the starts a stopped run finished, where its spec is this run's (lfp/evaluation/resume.py).
    logs = {(task.name, mode): ResumableLog.open(
        args.out / f"trajectories-{task.name}-{mode}.jsonl",
        evaluation_spec(policies[mode], task, starts(task), args.max_steps, specs, args.calibration),
        starts(task), progress) for task, mode in plan}
    results, robots = [], None
    try:
        with _open_executor(args, specs, chosen, modes, max(len(log.todo) for log in logs.values())) as executor:
            for task, mode in plan:
                log = logs[task.name, mode]
                ran = (executor.evaluate(policies[mode], task, log.todo, args.max_steps, log.path)
                       if log.todo else [])
                if len(ran) < len(log.todo):  # a change of its room it cannot follow, or a robot that cannot recover
                    print(f"lfp evaluate: error: {task.name} {mode}: the robot stopped: "
                          f"{ran[-1].error if ran else 'no trajectory ran'}; {len(log.todo) - len(ran)} starts not run "
                          f"({log.path} keeps those that ran: deal with the cause (calibrate again for a room that "
                          "changed), then the same command goes on)", file=sys.stderr)
                    return 1
                results += log.finish(ran)
            robots = executor.report()
    except FleetError as error:  # every robot left, or one hit a bug; the logs keep what finished
        print(f"lfp evaluate: error: {error}", file=sys.stderr)
        return 1
    summary = summarise(results)
    from lfp_baxter.lfp.evaluation.report import success_heatmap, write_png

    for task, mode in plan:  # success by start cell, one picture per evaluation
        write_png(args.out / f"heatmap-{task.name}-{mode}.png",
                  success_heatmap(task.name, [r for r in results if r.task == task.name and r.mode == mode]))
    write_json_atomic(args.out / "summary.json", {"metric": args.metric, "tasks": summary,
                                                  **({"robots": robots} if robots is not None else {})})
    for robot in robots or []:
        print(f"evaluate: {robot['name']} ran {robot['starts']} starts"
              + (f"; it left the fleet: {robot['dropped']}" if robot["dropped"] else ""))
    for name, by_mode in summary.items():
        for mode, figures in by_mode.items():
            print(f"evaluate {name} {mode}: success {figures['success_rate']:.3f} over "
                  f"{figures['trajectories']} starts, no deviation {figures['no_deviation_rate']}")
    return 0


def _open_executor(args: argparse.Namespace, specs: list[str], chosen, modes, largest: int):
    """Where the starts run: one driver here, a fleet of child processes, or Ray actors
    (lfp/runtime/executors); nothing is opened for a run whose every start is kept."""
    from lfp_baxter.lfp.app.backends import open_driver
    from lfp_baxter.lfp.runtime.executors.local import FleetEvaluator, LocalEvaluator

    progress = not args.no_progress
    if largest == 0:  # every start kept: a driver opened only when a start runs, so none
        return LocalEvaluator(specs[0], args.calibration, progress=progress, open_driver=open_driver)
    if args.executor == "ray":
        from lfp_baxter.lfp.runtime.executors.ray_evaluation import open_ray_fleet

        return FleetEvaluator(open_ray_fleet(specs, args.calibration, args.threads, args.actors, args.robot_resource,
                                             largest, progress=progress, open_driver=open_driver), progress)
    if len(specs) == 1:
        return LocalEvaluator(specs[0], args.calibration, args.record,
                              f"lfp evaluate {' '.join(t.name for t in chosen)} {'/'.join(modes)} ({args.metric})",
                              (args.metric,), progress, open_driver=open_driver)
    from lfp_baxter.lfp.runtime.fleet import Fleet  # a fleet: every evaluation's starts spread over the robots (lfp/runtime/fleet.py)

    return FleetEvaluator(Fleet.open(specs, args.calibration, args.threads, progress=progress, open_driver=open_driver),
                          progress)


def run_robustness(args: argparse.Namespace) -> int:
    # The perturbations live with the sim (lfp_baxter.lfp.app.backends); the suite gets plain data.
    check_output_folder(args.out, ROBUSTNESS_OUTPUT)
    import torch

    from lfp_baxter.lfp.app.backends import describe_perturbation, open_driver, perturbation_names
    from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
    from lfp_baxter.lfp.evaluation.robustness import PerturbationInfo, Robustness, RobustnessConfig, write_report
    from lfp_baxter.lfp.evaluation.robustness_sweeps import sweep_perturbations
    from lfp_baxter.lfp.tasks.catalogue import task_reference

    check_device(args.device)
    torch.set_num_threads(args.threads)
    # Task files are read now (a bad one fails, naming its line, before any robot starts); the suite
    # gets each task as another process finds it again: its name, or its file's path.
    chosen_tasks = [task_reference(t) for t in tasks(args.task)]
    # --sweep alone runs the sweeps; with --perturb, both; neither: the suite's named scenes.
    named = args.perturb or ([] if args.sweep else perturbation_names())
    chosen = named + (sweep_perturbations(args.sweep) if args.sweep else [])
    names = [n for n in dict.fromkeys(chosen) if n != "none"]
    infos = [PerturbationInfo.from_summary(describe_perturbation(n)) for n in names]  # unknown: named here

    def calibrate(spec: str, folder: Path) -> None:
        # lfp calibrate's own run, not lfp_baxter.lfp.app.cli.main: its errors (and a Ctrl-C) reach the suite as they are
        from lfp_baxter.lfp.app.cli.robot import add_calibrate_parser

        parser = argparse.ArgumentParser(prog="lfp")
        add_calibrate_parser(parser.add_subparsers(dest="command", required=True))
        calibration = parser.parse_args(["calibrate", "--driver", spec, "--out", str(folder)])
        if calibration.func(calibration) != 0:
            raise RuntimeError(f"lfp calibrate --driver {spec} failed")

    config = RobustnessConfig(models=args.models, out=args.out, perturbations=infos,
                              tasks=chosen_tasks, modes=args.mode, sample=args.sample, policy=PolicyConfig.from_args(args),
                              max_steps=args.max_steps, driver=args.driver, sleeve_models=args.sleeve_models,
                              progress=not args.no_progress, device=args.device)
    if args.executor == "local" and args.actors is not None:
        raise ValueError("--actors is for --executor ray")
    mark_output_folder(args.out, ROBUSTNESS_OUTPUT)
    with ExitStack() as stack:
        run_starts = None
        if args.executor == "ray":  # each scene's starts on a pool of sim actors (lfp/runtime/executors/ray_evaluation.py)
            from lfp_baxter.lfp.runtime.executors.ray_evaluation import ScenePools

            run_starts = stack.enter_context(ScenePools(args.threads, args.actors, progress=not args.no_progress,
                                                        open_driver=open_driver))
        results = Robustness(config, open_driver, calibrate,
                             lambda models, mode: CheckpointPolicy(models, mode, config.policy, args.device),
                             run_starts).run()
    print(f"robustness: {len(results['groups'])} groups in {args.out / 'results.json'}; "
          f"table in {write_report(results, args.out)}")
    return 0
