"""``python -m lfp_baxter.drivers.so101.stand_in``: a stand-in SO-101 servo bus until Ctrl-C.

Prints the pty's path (give it where /dev/ttyACM0 would go); ``--link PATH`` makes a symbolic
link to it as well (a stable name; removed at exit).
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lfp_baxter.drivers.so101.stand_in", description=__doc__.split("\n")[0])
    parser.add_argument("--ids", type=_ids, default=list(SO101_SERVO_IDS.values()),
                        help="the servos on the bus (default: the SO-101's, 1-6)")
    parser.add_argument("--link", help="also make this path a symbolic link to the pty")
    args = parser.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with start_stand_in(args.ids) as stand_in:
        if args.link:
            if os.path.lexists(args.link):
                if not os.path.islink(args.link):
                    print(f"stand-in: --link {args.link} exists and is not a symbolic link", file=sys.stderr)
                    return 2
                os.unlink(args.link)
            os.symlink(stand_in.port, args.link)
        print(f"stand-in: servos {args.ids} on {stand_in.port}" + (f" (linked as {args.link})" if args.link else ""),
              flush=True)
        try:
            stop.wait()
        finally:
            if args.link and os.path.islink(args.link):
                os.unlink(args.link)
    print("stand-in: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
