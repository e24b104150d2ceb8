"""The ``lfp`` command line: ``collect``, ``train``, ``evaluate``, ``reproduce``, ``calibrate``, ``bridge``,
``bridge-check`` and ``view``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lfp.room import DEFAULT_NORMALISATION, NORMALISATIONS


def _check_folder(path: Path | None, option: str) -> None:
    """Refuse a folder option that names a file (or lies under one), before any work is done."""
    if path is None:
        return
    for existing in (path, *path.parents):
        if existing.exists():
            if not existing.is_dir():
                where = f"{option} {path}" if existing == path else f"{option} {path}: {existing}"
                raise ValueError(f"{where} is a file, not a folder")
            return


def _cmd_collect(args: argparse.Namespace) -> int:
    _check_folder(args.out, "--out")  # before the driver starts, not at the first episode written
    from drivers.registry import open_driver
    from lfp.collect import collect
    from lfp.episodes import EpisodeStore
    from lfp.recording import LoopRecorder
    from lfp.tasks import all_episodes, get_episode

    tasks = _tasks(args.task)
    specs = [get_episode(name, tasks) for name in args.only] if args.only else list(all_episodes(tasks))
    if args.kind != "all":
        specs = [s for s in specs if s.kind == args.kind]
    store = EpisodeStore(args.out)
    rooms = randomised_rooms(args.room_seed, args.driver) if args.randomise_rooms else None
    if rooms is not None and args.calibration is not None:
        raise ValueError("--randomise-rooms calibrates in each room (its background differs); leave out --calibration")
    # The recording is opened first: a path that cannot be written fails before the run.
    with LoopRecorder.optional(args.record, f"lfp collect --out {args.out}") as recorder, \
            open_driver(args.driver, args.calibration) as driver:
        if recorder is not None:
            recorder.attach(driver)
        report = collect(driver, store, specs, progress=not args.no_progress, recorder=recorder, rooms=rooms)
    rooms_note = ""
    if report.room_connect_s:
        mean = sum(report.room_connect_s) / len(report.room_connect_s)
        rooms_note = f", {len(report.room_connect_s)} rooms (connecting took {mean:.1f} s each on average)"
    print(f"collect: {len(report.recorded)} episodes recorded, {len(report.skipped)} already complete, "
          f"{report.discarded_partials} partial episodes discarded{rooms_note}, {report.seconds:.1f} s -> {args.out}")
    return 0


def randomised_rooms(seed: int, driver: str):
    """``lfp collect --randomise-rooms``: each episode's room drawn in the sim
    (``drivers/mujoco_sim/rooms.py``), recorded through ``driver`` with that room as its perturbation."""
    from drivers.mujoco_sim.rooms import random_room, room_perturbation
    from drivers.registry import open_driver
    from lfp.collect import Rooms

    if not driver.startswith("sim") or "perturb=" in driver:
        raise ValueError(f"--randomise-rooms needs a sim driver without a perturbation, got {driver!r}")
    random_room(seed, "any")  # a bad seed fails before any driver starts
    return Rooms(room_for=lambda name: random_room(seed, name),
                 open_driver=lambda room: open_driver(f"{driver}+perturb={room_perturbation(room)}"))


def _tasks(given: list[str] | None):
    """The tasks ``--task`` names (names, or task files' paths; "all" or none: the paper's two);
    a bad task file fails here, naming its line."""
    from lfp.tasks import TASKS, get_task

    if not given or given == ["all"]:
        return list(TASKS.values())
    return [get_task(t) for t in given]


def _cmd_train(args: argparse.Namespace) -> int:
    _check_folder(args.out, "--out")
    import torch

    from lfp.episodes import EpisodeStore
    from lfp.sequences import (
        build_sequences,
        is_expert,
        load_views,
        predictor_episodes,
        predictors_for,
        training_room,
    )
    from lfp.train import TrainConfig, checkpoint_mismatch, train_predictor

    _check_device(args.device)
    torch.set_num_threads(args.threads)
    tasks = _tasks(args.task)  # task files are read first: an expert named after one is then known
    predictors = predictors_for(tasks) if args.predictors == ["all"] else tuple(args.predictors)
    # "actions": one action-conditional network on every primitive run (lfp/action_conditional.py).
    from lfp.action_conditional import CONDITIONAL, conditional_episode_names, train_conditional

    conditional, predictors = CONDITIONAL in predictors, tuple(p for p in predictors if p != CONDITIONAL)
    for name in predictors:
        predictor_episodes(name, "train")  # unknown names fail here, before any work
    model_config = _model_config(args)
    schedule = TrainConfig(max_epochs=args.epochs, samples_per_epoch=args.samples_per_epoch,
                           patience_epochs=args.patience, seed=args.seed, device=args.device,
                           drop_at_fraction=args.drop_at,
                           window_lengths=_window_lengths(args.window_lengths),
                           first_step_weight=args.first_step_weight, change_weight=args.change_weight,
                           learning_rate=args.learning_rate, learning_rate_after_drop=args.learning_rate / 10,
                           retrain_above_ratio=args.retrain_above_ratio, retrains=args.retrains)
    store = EpisodeStore(args.data)
    needed = {s.name for p in predictors for split in ("train", "val") for s in predictor_episodes(p, split)}
    needed |= {n for split in ("train", "val") for n in conditional_episode_names(split)} if conditional else set()
    missing = sorted(n for n in needed if not store.complete(n))
    if missing:
        raise ValueError(f"{len(missing)} episodes missing from {args.data}: {', '.join(missing)} "
                         f"(record them with: lfp collect --out {args.data})")
    # Every view is mapped into one room's light (lfp/room.py), which the models keep beside them.
    room = training_room(store, args.height, args.width, args.normalise)
    views = load_views(store, sorted(needed), args.height, args.width, room)
    args.out.mkdir(parents=True, exist_ok=True)
    if room is not None:
        room.save(args.out)
    summary = {}
    for name in predictors:
        human_arm = args.human_arm if is_expert(name) else "keep"
        train = build_sequences(views, name, "train", args.window, human_arm)
        # The policy sees arm-less images: an expert that trained on them is chosen on them too.
        val = build_sequences(views, name, "val", args.window, "keep" if human_arm == "keep" else "remove")
        checkpoint = args.out / f"{name}.safetensors"
        if checkpoint.exists() and not args.force:
            why = checkpoint_mismatch(checkpoint, model_config, schedule, train.sequences, val.sequences, human_arm)
            if why is None:
                from lfp.prednet import read_sidecar

                summary[name] = read_sidecar(checkpoint)["metadata"]["metrics"]
                print(f"train {name}: kept the existing checkpoint (use --force to retrain)", flush=True)
                continue
            print(f"train {name}: training again: {why}", flush=True)
        _, result = train_predictor(name, train.sequences, val.sequences, model_config, schedule,
                                    checkpoint, progress=not args.no_progress, human_arm=human_arm)
        summary[name] = result.summary()
        print(f"train {name}: val MSE {result.val_mse:.5f}, copy-last {result.copy_last_mse:.5f}, "
              f"ratio {result.ratio:.3f} (best epoch {result.best_epoch} of {result.epochs_run}, "
              f"{result.seconds:.0f} s)", flush=True)
    if conditional:
        summary[CONDITIONAL] = train_conditional(views, args.out, model_config, schedule, args.window, args.force,
                                                 progress=not args.no_progress)
    _merge_training_summary(args.out / "training.json", summary)
    return 0


def _model_config(args: argparse.Namespace):
    from lfp.prednet import PredNetConfig

    try:
        stack = tuple(int(v) for v in args.stack.split(","))
    except ValueError:
        raise ValueError(f"--stack must be comma-separated integers, got {args.stack!r}") from None
    return PredNetConfig(channels=3, height=args.height, width=args.width, stack_sizes=stack, r_stack_sizes=stack,
                         coordinate_channels=args.coordinates, top_dilation=args.top_dilation)


def _check_device(device: str) -> None:
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device}: no CUDA device is available here")
    if not (device == "cpu" or device.startswith("cuda")):
        raise ValueError(f"--device must be cpu or cuda[:N], got {device!r}")


def _window_lengths(text: str) -> tuple[int, ...]:
    if text in ("", "none"):
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--window-lengths must be comma-separated integers or 'none', got {text!r}") from None


def _merge_training_summary(path: Path, summary: dict) -> None:
    """Add this run's predictors to training.json (several ``lfp train`` may share one folder)."""
    import json

    from core.atomic_files import write_json_atomic

    try:
        merged = json.loads(path.read_text())
    except (OSError, ValueError):
        merged = {}
    merged.update(summary)
    write_json_atomic(path, merged)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    _check_folder(args.out, "--out")
    import torch

    from drivers.registry import open_driver
    from core.atomic_files import write_json_atomic
    from lfp.evaluate import evaluate, summarise
    from lfp.fleet import CheckpointPolicy, Fleet, FleetError
    from lfp.recording import LoopRecorder
    _check_device(args.device)
    torch.set_num_threads(args.threads)
    tasks = _tasks(args.task)
    modes = ["sequence", "single"] if args.mode == "both" else [args.mode]
    specs = args.driver or ["sim"]
    if len(specs) > 1 and args.record is not None:
        raise ValueError("--record follows one robot; give one --driver with it")
    # The experts may be built otherwise than the action predictors; the policy checks that all
    # of them see the same view. Every checkpoint is read now: a missing one fails before any robot starts.
    policies = {mode: CheckpointPolicy(args.models, mode, args.metric, args.device, args.action_predictor,
                                       args.horizon, None if args.recovery == "none" else args.recovery,
                                       args.normalise)
                for mode in modes}
    for task in tasks:
        policies[modes[0]].load(task.name)
    args.out.mkdir(parents=True, exist_ok=True)
    plan = [(task, mode) for task in tasks for mode in modes]

    def starts(task):
        return task.starts[:: max(1, len(task.starts) // args.sample)] if args.sample else task.starts

    def fresh_log(task, mode):
        log = args.out / f"trajectories-{task.name}-{mode}.jsonl"
        log.unlink(missing_ok=True)  # one file per evaluation, not appended across runs
        return log

    results, robots = [], None
    if len(specs) == 1:
        with LoopRecorder.optional(args.record, f"lfp evaluate {' '.join(t.name for t in tasks)} {'/'.join(modes)} "
                                                f"({args.metric})",
                                   (args.metric,)) as recorder, open_driver(specs[0], args.calibration) as driver:
            if recorder is not None:
                recorder.attach(driver)
            for task, mode in plan:
                results += evaluate(driver, policies[mode](driver, task), task, starts(task), args.max_steps,
                                    fresh_log(task, mode), progress=not args.no_progress, recorder=recorder)
    else:  # a fleet: every evaluation's starts spread over the robots (lfp/fleet.py)
        try:
            with Fleet.open(specs, args.calibration, args.threads, progress=not args.no_progress) as fleet:
                for task, mode in plan:
                    results += fleet.evaluate(policies[mode], task, starts(task), args.max_steps, fresh_log(task, mode),
                                              progress=not args.no_progress)
                robots = fleet.report()
        except FleetError as error:  # every robot left, or one hit a bug; the logs keep what finished
            print(f"lfp evaluate: error: {error}", file=sys.stderr)
            return 1
    summary = summarise(results)
    from lfp.report import success_heatmap, write_png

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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    _check_folder(args.out, "--out")
    _check_folder(args.data, "--data")
    import dataclasses

    from lfp.reproduce import FULL, QUICK, reproduce
    from lfp.workers import WorkerError

    config = QUICK if args.quick else FULL
    changes = {k: v for k, v in (("jobs", args.jobs), ("device", args.device), ("seed", args.seed),
                                 ("recovery", args.recovery)) if v is not None}
    if args.device is not None:
        _check_device(args.device)
    config = dataclasses.replace(config, **changes).with_drivers(args.driver or [])
    if args.task:
        config = config.with_tasks([t.source or t.name for t in _tasks(args.task)])
    if args.epochs is not None:
        config = config.with_schedule(max_epochs=args.epochs)
    rooms = None
    if args.randomise_rooms:
        config = dataclasses.replace(config, room_seed=args.room_seed)
        rooms = randomised_rooms(args.room_seed, config.driver)
    command = " ".join(["lfp", *sys.argv[1:]]) if sys.argv[0].endswith("lfp") else "lfp reproduce"
    try:
        metrics = reproduce(args.out, config, data=args.data, command=command, record=args.record, rooms=rooms)
    except WorkerError as error:  # a worker failed; its log says why
        print(f"lfp reproduce: error: {error}", file=sys.stderr)
        return 1
    for task, figures in metrics["tasks"].items():
        print(f"reproduce {task}: success {figures['sequence']['success_rate']:.3f} (sequence), "
              f"{figures['single']['success_rate']:.3f} (single image)")
    print(f"reproduce: {metrics['timing_s']['total'] / 60:.1f} min; report in {args.out / 'report.md'}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    # The composition root may reach the hardware side; it does so only here, lazily.
    from calibration.command import run_calibrate

    _check_folder(args.out, "--out")  # a file there would be replaced by the calibration folder
    from drivers.registry import open_driver

    return run_calibrate(args, open_driver)


def _cmd_bridge(args: argparse.Namespace) -> int:
    import json
    from contextlib import nullcontext

    from drivers.zenoh_remote.serve_sim import sim_bridge

    if args.backend != "sim":
        raise ValueError(f"unknown bridge backend {args.backend!r}; this build serves 'sim' (the real Baxter's "
                         "bridge speaks ROS: see docs/zenoh_protocol.md)")
    recording = None
    if args.record is not None:  # opened first: a path that cannot be written fails before serving
        from core.recording import RecordingFile, RobotRecorder, bridge_blueprint

        recording = RecordingFile(args.record, application_id="lfp-bridge", name=f"lfp bridge {args.robot_id}",
                                  blueprint=bridge_blueprint())
    with recording or nullcontext():
        bridge = sim_bridge(args.robot_id, args.port, realtime_factor=args.realtime_factor, config=args.zenoh_config,
                            recorder=RobotRecorder(recording) if recording is not None else None)
        try:
            with bridge:
                listen = str(args.zenoh_config) if args.zenoh_config else f"tcp/127.0.0.1:{args.port}"
                print(json.dumps({"bridge": "sim", "robot_id": args.robot_id, "listen": listen}), flush=True)
                bridge.serve_forever()
        finally:
            bridge.hardware.close()
    return 0


def _cmd_bridge_check(args: argparse.Namespace) -> int:
    import time

    from drivers.zenoh_remote.conformance import (
        CHECK_NAMES,
        GRIPPER_CHECKS,
        MOTION_CHECKS,
        Settings,
        format_row,
        parse_bridge_url,
        run_conformance,
        table_header,
    )

    parse_bridge_url(args.url)  # a bad URL fails here (exit 2), before anything is loaded
    if not args.connect_timeout > 0:
        raise ValueError(f"--connect-timeout must be a positive number of seconds, got {args.connect_timeout}")
    start = time.monotonic()
    print(f"bridge-check {args.url}" + (" (--no-motion: the arm is not moved)" if args.no_motion else "")
          + (" (--no-gripper: the gripper is not moved)" if args.no_gripper and not args.no_motion else ""), flush=True)
    print(table_header(), flush=True)
    results = run_conformance(args.url, motion=not args.no_motion, gripper=not args.no_gripper,
                              settings=Settings(connect_timeout_s=args.connect_timeout),
                              progress=lambda result: print(format_row(result), flush=True))
    failed = [r.name for r in results if not r.passed]
    skipped = [n for n in CHECK_NAMES if (args.no_motion and n in MOTION_CHECKS)
               or (args.no_gripper and n in GRIPPER_CHECKS)]
    skip_flags = " ".join(flag for flag, given in (("--no-motion", args.no_motion), ("--no-gripper", args.no_gripper))
                          if given)
    seconds = time.monotonic() - start
    if args.json is not None:
        from core.atomic_files import write_json_atomic

        write_json_atomic(args.json, {"url": args.url, "passed": not failed, "seconds": round(seconds, 2),
                                      "skipped": skipped, "checks": [r.to_dict() for r in results]})
    print(f"bridge-check: {len(results) - len(failed)} of {len(results)} checks passed"
          + (f", FAILED: {', '.join(failed)}" if failed else "")
          + (f"; skipped ({skip_flags}): {', '.join(skipped)}" if skipped else "") + f" ({seconds:.1f} s)", flush=True)
    return 1 if failed else 0


RECORD_HELP = ("write a Rerun recording of the loop to FILE.rrd (camera frames, arm removal, predictions, "
               "scores, actions, the arm in 3D); open it with lfp view FILE.rrd")


def _cmd_view(args: argparse.Namespace) -> int:
    import os
    import shutil
    import subprocess

    from core.recording import summarise_recording

    if not args.recording.is_file():
        raise ValueError(f"no recording at {args.recording}")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not args.summary and has_display and Path(viewer).exists():
        return subprocess.run([viewer, str(args.recording)], check=False).returncode
    summary = summarise_recording(args.recording)
    for entity, entry in summary.items():
        kind = "static" if entry["static"] else ", ".join(entry["timelines"])
        print(f"{entity:60s} {entry['rows']:8d} rows  {kind}")
    if not args.summary:
        print(f"lfp view: no display here; copy {args.recording} to a machine with one and run "
              f"`rerun {args.recording.name}` (pip install rerun-sdk==0.41.0)", file=sys.stderr)
    return 0


TASK_HELP = ("a task: movetopos, pushpull, the name of a file under tasks/ (e.g. centre) or a task file's path "
             "(format: lfp/task_files.py); given several times, each; default: the paper's two")


def _cmd_robustness(args: argparse.Namespace) -> int:
    # The composition root: the perturbations live with the sim; the suite gets plain data.
    _check_folder(args.out, "--out")
    import torch

    from drivers.mujoco_sim.perturbations import PERTURBATIONS, get_perturbation
    from drivers.registry import open_driver
    from lfp.fleet import CheckpointPolicy
    from lfp.robustness import PerturbationInfo, Robustness, RobustnessConfig, write_report
    from lfp.robustness_sweeps import sweep_perturbations

    _check_device(args.device)
    torch.set_num_threads(args.threads)
    # --sweep alone runs the sweeps; with --perturb, both; neither: the suite's named scenes.
    named = args.perturb or ([] if args.sweep else list(PERTURBATIONS))
    chosen = named + (sweep_perturbations() if args.sweep else [])
    names = [n for n in dict.fromkeys(chosen) if n != "none"]
    infos = [PerturbationInfo.from_summary(get_perturbation(n).summary()) for n in names]  # unknown: named here

    def calibrate(spec: str, folder: Path) -> None:
        if main(["calibrate", "--driver", spec, "--out", str(folder)]) != 0:
            raise RuntimeError(f"lfp calibrate --driver {spec} failed")

    config = RobustnessConfig(models=args.models, out=args.out, perturbations=infos,
                              tasks=args.task, modes=args.mode, sample=args.sample, metric=args.metric,
                              max_steps=args.max_steps, driver=args.driver, normalise=args.normalise,
                              sleeve_models=args.sleeve_models,
                              progress=not args.no_progress, device=args.device)
    results = Robustness(config, open_driver, calibrate,
                         lambda models, mode: CheckpointPolicy(models, mode, args.metric, args.device,
                                                               normalise=args.normalise)).run()
    print(f"robustness: {len(results['groups'])} groups in {args.out / 'results.json'}; "
          f"table in {write_report(results, args.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from lfp.sequences import HUMAN_ARM_OPTIONS

    parser = argparse.ArgumentParser(prog="lfp", description="Learning from Prediction on a Baxter")
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="record human demonstrations and robot primitive runs")
    c.add_argument("--out", type=Path, required=True, help="data folder (episodes are added or resumed)")
    c.add_argument("--driver", default="sim", help="robot backend: sim (default), sim+kinematic, or "
                   "zenoh://HOST:PORT/ROBOT_ID for --kind primitive (demonstrations need the sim's human)")
    c.add_argument("--calibration", type=Path, help="camera calibration folder (lfp calibrate); default: "
                   "the sim calibrates its camera when it starts")
    c.add_argument("--kind", choices=("all", "demonstration", "primitive"), default="all")
    c.add_argument("--task", action="append", metavar="TASK", help="record this task's demonstrations: " + TASK_HELP)
    c.add_argument("--only", nargs="+", metavar="EPISODE", help="record only these episodes (by name)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--record", type=Path, metavar="FILE.rrd", help=RECORD_HELP)
    c.add_argument("--randomise-rooms", action="store_true",
                   help="record each episode in a random room of its own (light level, colour and direction, 1-3 "
                        "lights, the table's colour and speckle, camera noise, blur and JPEG, the puck's shade and "
                        "size: drivers/mujoco_sim/rooms.py), kept in its manifest; the sim only")
    c.add_argument("--room-seed", type=int, default=0, metavar="N",
                   help="with --randomise-rooms: the seed each episode's room is drawn from, with its name (default 0)")
    c.set_defaults(func=_cmd_collect)

    t = sub.add_parser("train", help="train the expert and action predictors on collected episodes")
    t.add_argument("--data", type=Path, required=True, help="folder written by lfp collect")
    t.add_argument("--out", type=Path, required=True, help="folder for checkpoints and loss curves")
    t.add_argument("--predictors", nargs="+", default=["all"],
                   help="experts (by task name) and actions: movetopos pushpull up down left right (default: the "
                        "expert of each --task and the four actions), or actions: one action-conditional network "
                        "on every primitive run, in place of the four")
    t.add_argument("--task", action="append", metavar="TASK", help="train this task's expert: " + TASK_HELP)
    t.add_argument("--height", type=int, default=36, help="model image height (the grid's 9 rows)")
    t.add_argument("--width", type=int, default=60, help="model image width (the grid's 15 columns)")
    t.add_argument("--stack", default="3,16,32", help="PredNet stack sizes, comma separated")
    t.add_argument("--window", type=int, default=5, help="frames per training window (nt)")
    t.add_argument("--window-lengths", default="none",
                   help="train on sequences of these lengths in turn, cut from the windows (e.g. 2,3,5); "
                        "none: the whole windows (the paper)")
    t.add_argument("--epochs", type=int, default=500)
    t.add_argument("--samples-per-epoch", type=int, default=64)
    t.add_argument("--patience", type=int, default=60, help="early stopping: epochs without improvement")
    t.add_argument("--learning-rate", type=float, default=1e-3,
                   help="Adam's learning rate (default 1e-3, the reference's); a tenth of it after the drop")
    t.add_argument("--drop-at", type=float, default=0.5,
                   help="fraction of the epochs after which the learning rate drops 1e-3 -> 1e-4 (KITTI: 0.5)")
    t.add_argument("--coordinates", action="store_true",
                   help="add x, y coordinate maps to every ConvLSTM input (CoordConv): position becomes learnable")
    t.add_argument("--top-dilation", type=int, default=1, help="dilation of the top layer's gate convolutions")
    t.add_argument("--human-arm", choices=HUMAN_ARM_OPTIONS, default="keep",
                   help="the experts' training frames: keep (the paper's, arm in view), remove (the frames with "
                        "the hand withdrawn, as the robot's images look), both")
    t.add_argument("--first-step-weight", type=float, default=1.0,
                   help="loss weight of the first prediction (t = 1, the single-image read-out) against each "
                        "later one (default 1: uniform, the paper's)")
    t.add_argument("--change-weight", type=float, default=0.0,
                   help="extra loss weight of the pixels that changed since the previous frame (default 0: the "
                        "uniform L_0 loss of the reference PredNet)")
    t.add_argument("--retrain-above-ratio", type=float, default=0.0,
                   help="a predictor whose validation / copy-last ratio ends above this is trained again from "
                        "another initialisation (seed + 1000 k), up to --retrains times, the best kept (default 0: "
                        "never)")
    t.add_argument("--retrains", type=int, default=0, help="at most this many extra runs (--retrain-above-ratio)")
    t.add_argument("--normalise", choices=NORMALISATIONS, default=DEFAULT_NORMALISATION,
                   help="map every view into one room's light by the background of the room it was recorded in "
                        "(lfp/room.py; the room is stored as OUT/room.npz): flat-field (default), gain-offset or none")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    t.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    t.add_argument("--force", action="store_true", help="retrain even where a fitting checkpoint exists")
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(func=_cmd_train)

    e = sub.add_parser("evaluate", help="run the policy from every start of a task and score it")
    e.add_argument("--models", type=Path, required=True, help="folder written by lfp train")
    e.add_argument("--out", type=Path, required=True, help="folder for trajectories (JSON lines) and summary.json")
    e.add_argument("--task", action="append", metavar="TASK", help="evaluate this task: " + TASK_HELP)
    e.add_argument("--mode", choices=("both", "sequence", "single"), default="both")
    e.add_argument("--horizon", type=int, choices=(1, 2), default=1,
                   help="1: Algorithm 1 (default); 2: also compare P with every pair of actions and perform the best "
                        "plan whole (for a human who moves diagonally or two cells at once)")
    e.add_argument("--recovery", choices=("none", "runner-up", "untried", "reset-expert"), default="untried",
                   help="when the puck is seen again in a cell it was in (a blocked move, a loop), do something else "
                        "once: the runner-up action, the best action not yet tried from that cell (the default), or "
                        "the expert read afresh from the current image; none: Algorithm 1 as the paper has it "
                        "(lfp/recovery.py)")
    e.add_argument("--metric", default="mse-minus-change",
                   help="mse (the paper's), mse-minus-change or mse-minus-local-change (lfp/policy.py)")
    e.add_argument("--normalise", choices=NORMALISATIONS, default=None,
                   help="map the robot's views into the light of the room the models learnt in, by the background its "
                        "calibration measured (lfp/room.py): flat-field, gain-offset or none; default: as the "
                        "models' room.npz says (none without one)")
    e.add_argument("--action-predictor", choices=("four", "conditional"), default="four",
                   help="four: the four action networks (up, down, left, right.safetensors); conditional: the one "
                        "action-conditional network (actions.safetensors, lfp train --predictors actions)")
    e.add_argument("--driver", action="append", metavar="SPEC",
                   help="robot backend: sim (default: real arm motion, arm removal), sim+kinematic, sim+robot-hidden "
                        "(the renderer hides the robot: the oracle), zenoh://HOST:PORT/ROBOT_ID; given several times, "
                        "a fleet: the starts spread over the robots (a robot that faults hands its starts to the others)")
    e.add_argument("--calibration", type=Path, help="camera calibration folder (lfp calibrate); default: "
                   "the sim calibrates its camera when it starts")
    e.add_argument("--sample", type=int, default=0, help="evaluate about this many evenly spread starts (0: all)")
    e.add_argument("--max-steps", type=int, default=50)
    e.add_argument("--threads", type=int, default=2)
    e.add_argument("--device", default="cpu", help="cpu (default) or cuda: where the networks run")
    e.add_argument("--no-progress", action="store_true")
    e.add_argument("--record", type=Path, metavar="FILE.rrd", help=RECORD_HELP)
    e.set_defaults(func=_cmd_evaluate)

    r = sub.add_parser("reproduce", help="the paper's experiment end to end: collect, train, evaluate, report")
    r.add_argument("--out", type=Path, required=True, help="folder for data, models, evaluation and report.md")
    r.add_argument("--quick", action="store_true", help="a smoke run of a few minutes (small networks, few starts)")
    r.add_argument("--data", type=Path, help="episodes folder to use and complete (default: OUT/data)")
    r.add_argument("--driver", action="append", metavar="SPEC",
                   help="robot backend (default: sim, real arm motion); given several times, every evaluation "
                        "spreads over those robots (collection, strips and prediction check stay on the first sim "
                        "given, else sim: demonstrations need the sim's human)")
    r.add_argument("--task", action="append", metavar="TASK",
                   help="reproduce on this task (its demonstrations, its expert, its evaluation): " + TASK_HELP)
    r.add_argument("--recovery", choices=("none", "runner-up", "untried", "reset-expert"),
                   help="what every evaluation does when the puck is seen again in a cell it was in (default: untried; "
                        "none: Algorithm 1 as the paper has it)")
    r.add_argument("--jobs", type=int, help="worker processes for training and evaluation (default 2)")
    r.add_argument("--epochs", type=int, help="override the training epochs of every predictor")
    r.add_argument("--seed", type=int, help="seed of every predictor's training (default 0)")
    r.add_argument("--device", help="cpu (default; every published figure) or cuda, for training and evaluation")
    r.add_argument("--record", type=Path, metavar="FILE.rrd",
                   help=RECORD_HELP + "; the collection and every evaluation run, one recording each, in one file")
    r.add_argument("--randomise-rooms", action="store_true",
                   help="record every demonstration and primitive in a random room of its own (as lfp collect "
                        "--randomise-rooms); the evaluation stays in the driver's room")
    r.add_argument("--room-seed", type=int, default=0, metavar="N",
                   help="with --randomise-rooms: the seed each episode's room is drawn from (default 0)")
    r.set_defaults(func=_cmd_reproduce)

    k = sub.add_parser("calibrate", help="the overhead camera's pose (and intrinsics) from the empty grid")
    k.add_argument("--out", type=Path, required=True, help="calibration folder to write (replaced whole)")
    k.add_argument("--driver", default="sim", help="robot backend whose camera to calibrate (default: sim)")
    k.add_argument("--workspace", type=Path, help="workspace config with the grid's geometry "
                   "(default: robots/workspace.toml)")
    source = k.add_mutually_exclusive_group()
    source.add_argument("--camera-info", type=Path, help="known intrinsics, a ROS camera_info YAML")
    source.add_argument("--intrinsics-images", type=Path,
                        help="folder of >= 3 images of the whole grid from different tilts: calibrate K and D first")
    k.add_argument("--max-rms", type=float, default=0.5,
                   help="refuse a pose that fits the grid worse than this many pixels RMS (default 0.5)")
    k.set_defaults(func=_cmd_calibrate)

    rb = sub.add_parser("robustness", help="the evaluation under one change of the simulated scene at a time")
    rb.add_argument("--models", type=Path, required=True, help="folder written by lfp train")
    rb.add_argument("--out", type=Path, required=True, help="folder for results.json, robustness.md, pictures (resumed)")
    rb.add_argument("--perturb", nargs="+", metavar="NAME", help="perturbations to run (default: all; "
                    "the names of drivers/mujoco_sim/perturbations.py, or parametric KIND=VALUE such as light=0.4, "
                    "several in one joined by ',': light=0.6,noise=8); the unperturbed baseline always runs")
    rb.add_argument("--sweep", action="store_true", help="run the severity sweeps (light, puck size, noise, blur, "
                    "camera moved and turned, each at several strengths) and three combinations "
                    "(lfp/robustness_sweeps.py); with --perturb, those too; the report adds a table per sweep "
                    "and OUT/sweeps.png")
    rb.add_argument("--task", nargs="+", choices=("movetopos", "pushpull"), default=["movetopos", "pushpull"])
    rb.add_argument("--mode", nargs="+", choices=("sequence", "single"), default=["sequence", "single"])
    rb.add_argument("--sample", type=int, default=12, help="about this many evenly spread starts (0: all)")
    rb.add_argument("--metric", default="mse-minus-change")
    rb.add_argument("--normalise", choices=NORMALISATIONS, default=None,
                    help="map the robot's views into the light of the room the models learnt in, by the background its "
                        "calibration measured (lfp/room.py): flat-field, gain-offset or none; default: as the "
                        "models' room.npz says (none without one)")
    rb.add_argument("--driver", default="sim", help="base sim driver spec (a perturbation adds +perturb=NAME)")
    rb.add_argument("--sleeve-models", type=Path, help="experts retrained on demonstrations recorded with "
                    "sim+perturb=sleeve-colour, with the action predictors (sleeve-colour is skipped without)")
    rb.add_argument("--max-steps", type=int, default=50)
    rb.add_argument("--threads", type=int, default=1)
    rb.add_argument("--device", default="cpu")
    rb.add_argument("--no-progress", action="store_true")
    rb.set_defaults(func=_cmd_robustness)

    b = sub.add_parser("bridge", help="serve a robot over Zenoh (the simulation: the stand-in for the Baxter's bridge)")
    b.add_argument("--backend", default="sim", help="what to serve: sim (the MuJoCo simulation)")
    b.add_argument("--robot-id", default="baxter", help="namespace of every key: lfp/<robot-id>/...")
    b.add_argument("--port", type=int, default=7447, help="listen on tcp/127.0.0.1:PORT (loopback only)")
    b.add_argument("--zenoh-config", type=Path, help="a whole Zenoh JSON5 config instead (TLS, access control: "
                   "docs/zenoh_protocol.md); --port is then ignored")
    b.add_argument("--realtime-factor", type=float, default=0.0,
                   help="pace trajectories at this many x real time (default 0: as fast as the sim runs)")
    b.add_argument("--record", type=Path, metavar="FILE.rrd",
                   help="write a Rerun recording of what the bridge serves: frames, motions, resets, refusals")
    b.set_defaults(func=_cmd_bridge)

    bc = sub.add_parser("bridge-check", help="conformance checks a bridge must pass (a real Baxter's too): "
                        "a pass/fail table; exit 1 if any failed")
    bc.add_argument("url", metavar="zenoh://HOST:PORT/ROBOT_ID",
                    help="the bridge, as for --driver (optionally ?config=FILE: a whole Zenoh JSON5 config)")
    bc.add_argument("--no-motion", action="store_true",
                    help="skip the checks that move the arm (watchdog, stop, pick_place: 0.05 rad of the wrist roll)")
    bc.add_argument("--no-gripper", action="store_true",
                    help="skip the checks that close and open the gripper (the two pick_place runs)")
    bc.add_argument("--json", type=Path, metavar="FILE", help="also write the results to FILE (JSON)")
    bc.add_argument("--connect-timeout", type=float, default=5.0,
                    help="seconds to wait for the bridge's liveliness token and first joint state (default 5)")
    bc.set_defaults(func=_cmd_bridge_check)

    v = sub.add_parser("view", help="open a Rerun recording in the viewer (or summarise it where there is none)")
    v.add_argument("recording", type=Path, metavar="FILE.rrd")
    v.add_argument("--summary", action="store_true", help="print the entities and rows instead of opening a viewer")
    v.set_defaults(func=_cmd_view)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError) as error:  # RecordingError is a ValueError
        print(f"lfp {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
