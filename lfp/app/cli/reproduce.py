"""``lfp reproduce``: the paper's experiment end to end (:mod:`lfp_baxter.lfp.app.reproduce`), with the recipe
``--quick`` or the full one (``lfp/data/recipes/``) and the options that change it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lfp_baxter.core.output_folder import OutputLayout, check_output_folder, json_has_keys, mark_output_folder
from lfp_baxter.lfp.app.cli.common import RECORD_HELP, TASK_HELP, check_device, check_folder, positive_int, tasks
from lfp_baxter.lfp.policy.config import add_policy_options
from lfp_baxter.lfp.runtime.executors import EXECUTORS

__all__ = ["add_parser", "reproduce_output", "run"]


def reproduce_output(data_inside: bool) -> OutputLayout:
    """What lfp reproduce writes in its folder (lfp/app/reproduce/): the data (unless ``--data`` puts it
    elsewhere), models, evaluations, recordings' parts, metrics, report and pictures; a folder from
    before the mark is its own when its metrics.json is a reproduction's."""
    return OutputLayout("lfp reproduce", (*(("data",) if data_inside else ()), "models", "evaluation", "recordings",
                                          "metrics.json", "report.md", "heatmap-*.png", "strip-*.png"),
                        lambda path: json_has_keys(path.parent / "metrics.json", "tasks", "timing_s"))


def add_parser(sub) -> None:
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
    add_policy_options(r, only=("recovery",), unset="the recipe's (lfp/data/recipes/)")
    r.add_argument("--jobs", type=positive_int, help="worker processes for training and evaluation (default 2); with "
                   "--executor ray, the jobs at a time over the cluster's nodes")
    r.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="where the trainings and evaluations run: local, worker processes of this machine (default); "
                        "ray, tasks of the Ray cluster at RAY_ADDRESS, else of a one-node instance started here "
                        "(every node must see the same paths: the Python environment, the working directory, --out)")
    r.add_argument("--epochs", type=positive_int, help="override the training epochs of every predictor")
    r.add_argument("--seed", type=int, help="seed of every predictor's training (default 0)")
    r.add_argument("--device", help="cpu (default; every published figure), cuda or cuda:N, for training and evaluation")
    r.add_argument("--record", type=Path, metavar="FILE.rrd",
                   help=RECORD_HELP + "; the collection and every evaluation run, one recording each, in one file")
    r.add_argument("--randomise-rooms", action="store_true",
                   help="record every demonstration and primitive in a random room of its own (as lfp collect "
                        "--randomise-rooms); the evaluation stays in the driver's room")
    r.add_argument("--room-seed", type=int, default=0, metavar="N",
                   help="with --randomise-rooms: the seed each episode's room is drawn from (default 0)")
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    output = reproduce_output(data_inside=args.data is None)
    check_output_folder(args.out, output)
    check_folder(args.data, "--data")
    from lfp_baxter.lfp.runtime.job_graph import WorkerError

    if args.executor == "ray":  # joined (or started) before any work: a cluster not there fails at once
        from lfp_baxter.lfp.runtime.executors.ray_jobs import join

        join()
    import dataclasses

    from lfp_baxter.lfp.app.cli.collect import randomised_rooms
    from lfp_baxter.lfp.app.reproduce import FULL, QUICK, reproduce

    config = QUICK if args.quick else FULL
    changes = {k: v for k, v in (("jobs", args.jobs), ("device", args.device), ("seed", args.seed),
                                 ("recovery", args.recovery)) if v is not None}
    if args.device is not None:
        check_device(args.device)
    config = dataclasses.replace(config, **changes).with_drivers(args.driver or [])
    if args.task:
        config = config.with_tasks([t.source or t.name for t in tasks(args.task)])
    if args.epochs is not None:
        config = config.with_schedule(max_epochs=args.epochs)
    rooms = None
    if args.randomise_rooms:
        config = dataclasses.replace(config, room_seed=args.room_seed)
        rooms = randomised_rooms(args.room_seed, config.driver)
    command = " ".join(["lfp", *sys.argv[1:]]) if sys.argv[0].endswith("lfp") else "lfp reproduce"
    mark_output_folder(args.out, output)
    try:
        metrics = reproduce(args.out, config, data=args.data, command=command, record=args.record, rooms=rooms,
                            executor=args.executor)
    except WorkerError as error:  # a worker failed; its log says why
        print(f"lfp reproduce: error: {error}", file=sys.stderr)
        return 1
    for task, figures in metrics["tasks"].items():
        print(f"reproduce {task}: success {figures['sequence']['success_rate']:.3f} (sequence), "
              f"{figures['single']['success_rate']:.3f} (single image)")
    print(f"reproduce: {metrics['timing_s']['total'] / 60:.1f} min; report in {args.out / 'report.md'}")
    return 0
