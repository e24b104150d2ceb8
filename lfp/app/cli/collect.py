"""``lfp collect``: record the human's demonstrations and the robot's primitive runs."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from lfp_baxter.core.output_folder import OutputLayout, check_output_folder, json_has_keys, mark_output_folder
from lfp_baxter.lfp.app.cli.common import RECORD_HELP, TASK_HELP, tasks

__all__ = ["DEMONSTRATORS", "add_parser", "demonstrations_from_camera", "randomised_rooms", "run"]

DEMONSTRATORS = ("auto", "sim", "camera")


def add_parser(sub) -> None:
    c = sub.add_parser("collect", help="record human demonstrations and robot primitive runs")
    c.add_argument("--out", type=Path, required=True, help="data folder (episodes are added or resumed)")
    c.add_argument("--driver", default="sim", help="robot backend: sim (default), sim+kinematic, or "
                   "zenoh://HOST:PORT/ROBOT_ID (a robot without the sim's human: its demonstrations are watched from "
                   "its camera, a person moving the puck; docs/demonstrations.md)")
    c.add_argument("--calibration", type=Path, help="camera calibration folder (lfp calibrate); default: "
                   "the sim calibrates its camera when it starts")
    c.add_argument("--kind", choices=("all", "demonstration", "primitive"), default="all")
    c.add_argument("--task", action="append", metavar="TASK", help="record this task's demonstrations: " + TASK_HELP)
    c.add_argument("--only", nargs="+", metavar="EPISODE", help="record only these episodes (by name)")
    c.add_argument("--demonstrator", choices=DEMONSTRATORS, default="auto",
                   help="who demonstrates: sim (the simulation's human, told each move), camera (a person at the "
                        "table, watched from the camera stream alone: lfp/datasets/camera_demonstrations.py), auto (default: "
                        "the sim's human where the driver has one, else the camera)")
    c.add_argument("--watch-timeout", type=float, metavar="S",
                   help="--demonstrator camera: give up when nothing is seen to record for S seconds (default: wait)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--record", type=Path, metavar="FILE.rrd", help=RECORD_HELP)
    c.add_argument("--randomise-rooms", action="store_true",
                   help="record each episode in a random room of its own (light level, colour and direction, 1-3 "
                        "lights, the table's colour and speckle, camera noise, blur and JPEG, the puck's shade and "
                        "size: drivers/mujoco_sim/rooms.py), kept in its manifest; the sim only")
    c.add_argument("--room-seed", type=int, default=0, metavar="N",
                   help="with --randomise-rooms: the seed each episode's room is drawn from, with its name (default 0)")
    c.set_defaults(func=run)


def collect_output(episodes) -> OutputLayout:
    """What lfp collect writes in its folder: a folder per episode of ``episodes`` (names), each
    recorded in a hidden partial folder first (lfp/datasets/episodes.py); an episode folder is its
    own when its manifest names it."""
    from lfp_baxter.core.atomic_files import PARTIAL_PREFIX
    from lfp_baxter.lfp.datasets.episodes import MANIFEST

    return OutputLayout("lfp collect", (*episodes, f"{PARTIAL_PREFIX}*"),
                        lambda path: path.name.startswith(PARTIAL_PREFIX)
                        or json_has_keys(path / MANIFEST, "name", "frames"))


def run(args: argparse.Namespace) -> int:
    from lfp_baxter.lfp.app.backends import open_driver
    from lfp_baxter.lfp.datasets.collect import CollectError, collect
    from lfp_baxter.lfp.datasets.episodes import EpisodeStore
    from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder
    from lfp_baxter.lfp.tasks.catalogue import all_episodes, get_episode

    chosen = tasks(args.task)
    specs = [get_episode(name, chosen) for name in args.only] if args.only else list(all_episodes(chosen))
    if args.kind != "all":
        specs = [s for s in specs if s.kind == args.kind]
    output = collect_output(s.name for s in specs)
    check_output_folder(args.out, output)  # before the driver starts, not at the first episode written
    store = EpisodeStore(args.out)
    rooms = randomised_rooms(args.room_seed, args.driver) if args.randomise_rooms else None
    if rooms is not None and args.calibration is not None:
        raise ValueError("--randomise-rooms calibrates in each room (its background differs); leave out --calibration")
    if args.watch_timeout is not None and not args.watch_timeout > 0:
        raise ValueError(f"--watch-timeout must be a positive number of seconds, got {args.watch_timeout}")
    # The recording is opened first: a path that cannot be written fails before the run (and
    # before the folder is made and marked).
    with LoopRecorder.optional(args.record, f"lfp collect --out {args.out}") as recorder, \
            open_driver(args.driver, args.calibration) as driver:
        mark_output_folder(args.out, output)
        if recorder is not None:
            recorder.attach(driver)
        camera = None
        if any(s.kind == "demonstration" for s in specs) and demonstrations_from_camera(driver, args.demonstrator):
            from lfp_baxter.lfp.datasets.camera_demonstrations import CameraDemonstrations, WatchSettings

            camera = CameraDemonstrations(WatchSettings(timeout_s=args.watch_timeout))
        try:
            report = collect(driver, store, specs, progress=not args.no_progress, recorder=recorder, rooms=rooms,
                             camera=camera)
        except CollectError as error:
            print(f"lfp collect: error: {error}", file=sys.stderr)
            return 1
    rooms_note = ""
    if report.room_connect_s:
        mean = sum(report.room_connect_s) / len(report.room_connect_s)
        rooms_note = f", {len(report.room_connect_s)} rooms (connecting took {mean:.1f} s each on average)"
    print(f"collect: {len(report.recorded)} episodes recorded, {len(report.skipped)} already complete, "
          f"{report.discarded_partials} partial episodes discarded{rooms_note}, {report.seconds:.1f} s -> {args.out}")
    return 0


def demonstrations_from_camera(driver, demonstrator: str) -> bool:
    """Whether ``driver``'s demonstrations are watched from its camera (``--demonstrator``): by
    the simulation's human where asked for, or (auto) where the driver has one."""
    from lfp_baxter.core.errors import DriverError

    if demonstrator not in DEMONSTRATORS:
        raise ValueError(f"--demonstrator must be one of {', '.join(DEMONSTRATORS)}, got {demonstrator!r}")
    if demonstrator == "camera":
        return True
    try:
        driver.human_demonstrator()
    except DriverError as error:
        if demonstrator == "sim":
            raise ValueError(f"--demonstrator sim: {error} (a robot without the sim's human: --demonstrator camera)") from None
        return True
    return False


def randomised_rooms(seed: int, driver: str):
    """``lfp collect --randomise-rooms``: each episode's room drawn in the sim
    (``drivers/mujoco_sim/rooms.py``), recorded through ``driver`` with that room as its perturbation."""
    from lfp_baxter.core.driver_spec import SimSpec, parse_driver_spec
    from lfp_baxter.lfp.app.backends import open_driver, random_room, room_perturbation
    from lfp_baxter.lfp.datasets.collect import Rooms

    spec = parse_driver_spec(driver)
    if not isinstance(spec, SimSpec) or spec.perturbation is not None:
        raise ValueError(f"--randomise-rooms needs a sim driver without a perturbation, got {driver!r}")
    random_room(seed, "any")  # a bad seed fails before any driver starts
    return Rooms(room_for=lambda name: random_room(seed, name),
                 open_driver=lambda room: open_driver(replace(spec, perturbation=room_perturbation(room))))
