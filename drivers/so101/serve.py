"""The SO-101 a bridge serves: ``Bridge(so101_hardware(...))`` is what ``lfp bridge --backend so101`` runs.

On a real arm: the servo bus at ``serial`` (``/dev/ttyACM0``), the calibration file ``lfp``'s
calibration procedure wrote (docs/so101.md), a camera spec (``usb:0``; ``drivers.cameras``).
With ``stand_in``: the sim-backed stand-in is started in this process (its pty is the port, its
calibration and its camera are used unless a file or a spec is given) and served with the sim's
``reset_puck`` and ``empty_scene``: bring-up and tests without an arm.
"""

from __future__ import annotations

import os
from pathlib import Path

from lfp_baxter.drivers.cameras.registry import open_camera
from lfp_baxter.drivers.so101.calibration import read_calibration
from lfp_baxter.drivers.so101.hardware import So101Hardware

__all__ = ["check_bus_options", "so101_hardware"]


def check_bus_options(serial: str | None, calibration: str | os.PathLike | None, stand_in: bool) -> None:
    """ValueError naming what is missing or wrong in the bus's options, before anything opens."""
    if stand_in:
        if serial is not None:
            raise ValueError("--stand-in starts its own servo bus: give it no --serial")
        return
    if serial is None:
        raise ValueError("the SO-101's bridge needs --serial PORT (the servo bus: /dev/ttyACM0) or --stand-in")
    if calibration is None:
        raise ValueError("the SO-101's bridge needs --calibration FILE (python -m lfp_baxter.drivers.so101.calibrate)")
    if not Path(serial).exists():
        raise ValueError(f"--serial {serial}: no such port (ls /dev/ttyACM* /dev/ttyUSB*)")


def so101_hardware(serial: str | None, calibration: str | os.PathLike | None, camera: str | None,
                   stand_in: bool = False) -> So101Hardware:
    """The SO-101's hardware (not opened): on the bus ``serial`` with ``calibration`` (a file), or
    on the sim-backed stand-in (``stand_in``; then ``serial`` must be None)."""
    check_bus_options(serial, calibration, stand_in)
    loaded = read_calibration(calibration) if calibration is not None else None
    opened = open_camera(camera) if camera is not None else None
    if stand_in:
        # MuJoCo only for the stand-in: the bridge on the arm's workstation installs without it.
        from lfp_baxter.drivers.so101.stand_in.sim_stand_in import So101StandInHardware, start_sim_stand_in

        return So101StandInHardware(start_sim_stand_in(), calibration=loaded, camera=opened)
    return So101Hardware(serial, loaded, opened)
