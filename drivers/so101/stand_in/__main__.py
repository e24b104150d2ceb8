"""``python -m lfp_baxter.drivers.so101.stand_in``: a stand-in SO-101 servo bus until Ctrl-C.

Prints the pty's path (give it where /dev/ttyACM0 would go); ``--link PATH`` makes a symbolic
link to it as well (a stable name; removed at exit). ``--sim``: the servos are the MuJoCo SO-101's
(``sim_stand_in``), the stand-in's calibration written to ``--calibration-out`` for
``lfp bridge --backend so101 --serial PTY --calibration FILE`` in another process (whose camera is
then its own ``--camera``: the sim's frames stay in this process; ``--stand-in`` has both in one).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

from lfp_baxter.drivers.so101.stand_in.server import start_stand_in
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS


def _ids(text: str) -> list[int]:
    try:
        ids = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--ids: a comma-separated list of servo ids, got {text!r}") from None
    if not ids or any(not 0 <= i <= 252 for i in ids):
        raise argparse.ArgumentTypeError(f"--ids: servo ids are 0..252, got {text!r}")
    return ids


def _started(args):
    if not args.sim:
        return start_stand_in(args.ids)
    from lfp_baxter.drivers.so101.stand_in.sim_stand_in import start_sim_stand_in  # MuJoCo: only with --sim

    return start_sim_stand_in()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lfp_baxter.drivers.so101.stand_in", description=__doc__.split("\n")[0])
    parser.add_argument("--ids", type=_ids, default=list(SO101_SERVO_IDS.values()),
                        help="the servos on the bus (default: the SO-101's, 1-6)")
    parser.add_argument("--link", help="also make this path a symbolic link to the pty")
    parser.add_argument("--sim", action="store_true", help="the servos are the MuJoCo SO-101's (servos 1-6 only)")
    parser.add_argument("--calibration-out", metavar="FILE", help="--sim: write the stand-in's calibration here")
    args = parser.parse_args(argv)
    if args.calibration_out and not args.sim:
        parser.error("--calibration-out is for --sim")
    if args.sim and args.ids != list(SO101_SERVO_IDS.values()):
        parser.error("--sim plays the SO-101's six servos: give it no --ids")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with _started(args) as stand_in:
        if args.link:
            if os.path.lexists(args.link):
                if not os.path.islink(args.link):
                    print(f"stand-in: --link {args.link} exists and is not a symbolic link", file=sys.stderr)
                    return 2
                os.unlink(args.link)
            os.symlink(stand_in.port, args.link)
        print(f"stand-in: servos {args.ids} on {stand_in.port}" + (f" (linked as {args.link})" if args.link else "")
              + (" moved by the MuJoCo SO-101" if args.sim else ""), flush=True)
        if args.calibration_out:
            print(f"stand-in: its calibration in {stand_in.write_calibration(args.calibration_out)}", flush=True)
        try:
            stop.wait()
        finally:
            if args.link and os.path.islink(args.link):
                os.unlink(args.link)
    print("stand-in: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
