"""``lfp bridge --backend so101``: an SO-101 over its Feetech servo bus (``--serial``,
``--calibration``), or the sim-backed stand-in (``--stand-in``; docs/so101.md). Read by
``lfp_baxter.drivers.registry``; the vendor's SDK is imported only when the hardware is made."""

from __future__ import annotations

import argparse
from pathlib import Path

from lfp_baxter.drivers.hardware import Hardware

__all__ = ["HELP", "ROBOT", "add_arguments", "check", "hardware"]

HELP = "an SO-101 over its Feetech servo bus: --serial and --calibration, or --stand-in (docs/so101.md)"
ROBOT = "so101"


def add_arguments(group: argparse._ArgumentGroup) -> None:
    bus = group.add_mutually_exclusive_group()
    bus.add_argument("--serial", metavar="PATH", help="the servo bus's port: /dev/ttyACM0 (or /dev/ttyUSB0)")
    bus.add_argument("--stand-in", action="store_true",
                     help="start the sim-backed stand-in in this process and serve it (its pty, calibration and "
                          "camera, with the sim's puck reset and empty table): tests and bring-up without an arm")
    group.add_argument("--calibration", type=Path, metavar="FILE",
                       help="the servos' calibration (python -m lfp_baxter.drivers.so101.calibrate; --stand-in: its own)")


def check(args: argparse.Namespace) -> None:
    from lfp_baxter.drivers.so101.serve import check_bus_options

    check_bus_options(args.serial, args.calibration, args.stand_in)


def hardware(args: argparse.Namespace) -> Hardware:
    from lfp_baxter.drivers.so101.serve import so101_hardware

    return so101_hardware(args.serial, args.calibration, args.camera, stand_in=args.stand_in)
