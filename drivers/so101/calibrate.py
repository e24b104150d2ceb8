"""``python -m lfp_baxter.drivers.so101.calibrate --port /dev/ttyACM0 --out so101_calibration.json``:
record an SO-101's calibration with a person at the arm (docs/so101.md gives the procedure).

``--directions`` gives, shoulder_pan to gripper, +1 where the servo's ticks grow with the model's
joint angle and -1 where they fall; ``--pose`` the joints' angles (radians) at the known pose.
"""

from __future__ import annotations

import argparse
import sys

from lfp_baxter.drivers.so101.calibration import write_calibration
from lfp_baxter.drivers.so101.calibration_recording import record_calibration, until_enter
from lfp_baxter.drivers.so101.servo_bus import ServoBus
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS


def _numbers(kind):
    def parse(text: str) -> list:
        try:
            values = [kind(part) for part in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"a comma-separated list of {kind.__name__}, got {text!r}") from None
        if len(values) != len(SO101_SERVO_IDS):
            raise argparse.ArgumentTypeError(f"{len(SO101_SERVO_IDS)} values ({', '.join(SO101_SERVO_IDS)}), "
                                             f"got {len(values)}")
        return values
    return parse


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m lfp_baxter.drivers.so101.calibrate",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--port", required=True, help="the servo bus's serial port (/dev/ttyACM0)")
    parser.add_argument("--out", required=True, help="the calibration file to write (JSON)")
    parser.add_argument("--directions", type=_numbers(int), default=[1] * len(SO101_SERVO_IDS))
    parser.add_argument("--pose", type=_numbers(float), default=[0.0] * len(SO101_SERVO_IDS))
    parser.add_argument("--keep-offsets", action="store_true",
                        help="leave the servos' Homing_Offset as it is (default: center it at the pose)")
    args = parser.parse_args(argv)
    if any(d not in (1, -1) for d in args.directions):
        parser.error(f"--directions: each is 1 or -1, got {args.directions}")
    names = list(SO101_SERVO_IDS)

    def ready(instruction: str) -> None:
        print(f"calibrate: {instruction}, then press Enter", file=sys.stderr, flush=True)
        sys.stdin.readline()

    with ServoBus(args.port, SO101_SERVO_IDS) as bus:
        calibration = record_calibration(bus, dict(zip(names, args.directions)), ready, until_enter(),
                                         pose=dict(zip(names, args.pose)), center=not args.keep_offsets)
    write_calibration(args.out, calibration)
    for joint in calibration.joints:
        low, high = joint.range_radians
        print(f"calibrate: {joint.name:14s} servo {joint.servo_id}: zero {joint.zero_ticks:7.1f} ticks, "
              f"range {low:+.3f}..{high:+.3f} rad")
    print(f"calibrate: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
