"""The commands that face a robot's hardware side (through :mod:`lfp_baxter.lfp.app.backends`): ``lfp calibrate``
(the overhead camera from the empty grid), ``lfp bridge`` (a robot served over Zenoh: a backend of
``lfp_baxter.drivers.registry``), ``lfp baxter-sim`` (the simulation as a Baxter on a ROS master)
and ``lfp bridge-check`` (the conformance checks a bridge must pass)."""

from __future__ import annotations

import argparse
from pathlib import Path

from lfp_baxter.lfp.app.cli.common import check_folder, tcp_port

__all__ = ["add_baxter_sim_parser", "add_bridge_check_parser", "add_bridge_parser", "add_calibrate_parser",
           "run_bridge", "run_bridge_check", "run_calibrate"]


def add_calibrate_parser(sub) -> None:
    k = sub.add_parser("calibrate", help="the overhead camera's pose (and intrinsics) from the empty grid")
    k.add_argument("--out", type=Path, required=True, help="calibration folder to write (replaced whole)")
    k.add_argument("--driver", default="sim", help="robot backend whose camera to calibrate (default: sim)")
    k.add_argument("--workspace", type=Path, help="workspace config with the grid's geometry "
                   "(default: the driver's robot's own, robots/workspace.toml for Baxter)")
    source = k.add_mutually_exclusive_group()
    source.add_argument("--camera-info", type=Path, help="known intrinsics, a ROS camera_info YAML")
    source.add_argument("--intrinsics-images", type=Path,
                        help="folder of >= 3 images of the whole grid from different tilts: calibrate K and D first")
    k.add_argument("--max-rms", type=float, default=0.5,
                   help="refuse a pose that fits the grid worse than this many pixels RMS (default 0.5)")
    k.set_defaults(func=run_calibrate)


def add_bridge_parser(sub) -> None:
    from lfp_baxter.lfp.app.backends import add_bridge_arguments

    b = sub.add_parser("bridge", help="serve a robot over Zenoh (the simulation: the stand-in for the Baxter's bridge)")
    add_bridge_arguments(b)  # --backend, --robot, --camera and each backend's own options
    b.add_argument("--robot-id", default="baxter", help="namespace of every key: lfp/<robot-id>/...")
    b.add_argument("--port", type=tcp_port, default=7447, help="listen on tcp/127.0.0.1:PORT (loopback only)")
    b.add_argument("--zenoh-config", type=Path, help="a whole Zenoh JSON5 config instead (TLS, access control: "
                   "docs/zenoh_protocol.md); --port is then ignored")
    b.add_argument("--record", type=Path, metavar="FILE.rrd",
                   help="write a Rerun recording of what the bridge serves: frames, motions, resets, refusals")
    envelope = b.add_mutually_exclusive_group()
    envelope.add_argument("--envelope", type=Path, metavar="FILE.toml",
                          help="the safety envelope every trajectory is held to before it moves: the lab's table "
                               "margins and the gripper's box (default robots/safety_envelope.toml; docs/hardware.md)")
    envelope.add_argument("--no-envelope", action="store_true",
                          help="serve without a safety envelope (for a robot without a collision model: its commands "
                               "held to its joint limits and the protocol's other checks only; docs/hardware.md)")
    b.set_defaults(func=run_bridge)


def add_baxter_sim_parser(sub) -> None:
    from lfp_baxter.lfp.app.backends import baxter_sim_arguments, run_baxter_sim

    s = sub.add_parser("baxter-sim", help="the MuJoCo simulation as a Baxter on a ROS master (ROS_MASTER_URI): "
                       "Baxter's topics and trajectory action, for `lfp bridge --backend baxter`")
    baxter_sim_arguments(s)
    s.set_defaults(func=run_baxter_sim)


def add_bridge_check_parser(sub) -> None:
    bc = sub.add_parser("bridge-check", help="conformance checks a bridge must pass (a real Baxter's too): "
                        "a pass/fail table; exit 1 if any failed")
    bc.add_argument("url", metavar="zenoh://HOST:PORT/ROBOT_ID",
                    help="the bridge, as for --driver (optionally ?config=FILE: a whole Zenoh JSON5 config)")
    bc.add_argument("--no-motion", action="store_true",
                    help="skip the checks that move the arm (watchdog, stop, tracking, camera latency, pick_place: "
                         "a few hundredths of a radian of the wrist roll)")
    bc.add_argument("--no-gripper", action="store_true",
                    help="skip the checks that close and open the gripper (gripper_moves and the pick_place runs)")
    bc.add_argument("--json", type=Path, metavar="FILE", help="also write the results to FILE (JSON)")
    bc.add_argument("--connect-timeout", type=float, default=5.0,
                    help="seconds to wait for the bridge's liveliness token and first joint state (default 5)")
    bc.set_defaults(func=run_bridge_check)


def run_calibrate(args: argparse.Namespace) -> int:
    from lfp_baxter.lfp.app.backends import calibrate

    check_folder(args.out, "--out")  # a file there would be replaced by the calibration folder
    return calibrate(args)


def run_bridge(args: argparse.Namespace) -> int:
    import json
    from contextlib import nullcontext

    from lfp_baxter.lfp.app.backends import check_bridge_arguments, serve_bridge

    # A foreign option, an unknown robot, a bad camera spec or an envelope that cannot be built for
    # the robot fails here (exit 2), before anything is opened.
    check_bridge_arguments(args)
    recording = None
    if args.record is not None:  # opened first: a path that cannot be written fails before serving
        from lfp_baxter.core.recording import RecordingFile, RobotRecorder, bridge_blueprint

        recording = RecordingFile(args.record, application_id="lfp-bridge", name=f"lfp bridge {args.robot_id}",
                                  blueprint=bridge_blueprint())

    def ready() -> None:
        listen = str(args.zenoh_config) if args.zenoh_config else f"tcp/127.0.0.1:{args.port}"
        print(json.dumps({"bridge": args.backend, "robot_id": args.robot_id, "listen": listen}), flush=True)

    with recording or nullcontext():
        recorder = RobotRecorder(recording) if recording is not None else None
        serve_bridge(args, recorder, ready)
    return 0


def run_bridge_check(args: argparse.Namespace) -> int:
    import time

    from lfp_baxter.lfp.app.backends import bridge_url_check, conformance_checks, conformance_table_header, run_bridge_conformance

    bridge_url_check(args.url)  # a bad URL fails here (exit 2), before anything is loaded
    if not args.connect_timeout > 0:
        raise ValueError(f"--connect-timeout must be a positive number of seconds, got {args.connect_timeout}")
    start = time.monotonic()
    print(f"bridge-check {args.url}" + (" (--no-motion: the arm is not moved)" if args.no_motion else "")
          + (" (--no-gripper: the gripper is not moved)" if args.no_gripper and not args.no_motion else ""), flush=True)
    print(conformance_table_header(), flush=True)
    results = run_bridge_conformance(args.url, motion=not args.no_motion, gripper=not args.no_gripper,
                                     connect_timeout_s=args.connect_timeout, on_row=lambda row: print(row, flush=True))
    failed = [r.name for r in results if not r.passed]
    not_applicable = [r.name for r in results if r.skipped]  # e.g. the envelope's, for a robot without one
    names, motion_checks, gripper_checks = conformance_checks()
    skipped = [n for n in names if (args.no_motion and n in motion_checks) or (args.no_gripper and n in gripper_checks)]
    skip_flags = " ".join(flag for flag, given in (("--no-motion", args.no_motion), ("--no-gripper", args.no_gripper))
                          if given)
    seconds = time.monotonic() - start
    if args.json is not None:
        from lfp_baxter.core.atomic_files import write_json_atomic

        write_json_atomic(args.json, {"url": args.url, "passed": not failed, "seconds": round(seconds, 2),
                                      "skipped": skipped, "not_applicable": not_applicable, "checks": [r.to_dict() for r in results]})
    print(f"bridge-check: {len(results) - len(failed) - len(not_applicable)} of {len(results)} checks passed"
          + (f", FAILED: {', '.join(failed)}" if failed else "")
          + (f"; not applicable to the bridge's robot: {', '.join(not_applicable)}" if not_applicable else "")
          + (f"; skipped ({skip_flags}): {', '.join(skipped)}" if skipped else "") + f" ({seconds:.1f} s)", flush=True)
    return 1 if failed else 0
