"""Serve the MuJoCo simulation over Zenoh: ``Bridge(MujocoHardware(...))``, what ``lfp bridge`` runs.

    python -m lfp_baxter.drivers.zenoh_remote.bridge.serve_sim [--robot-id baxter] [--port 7447] [--realtime-factor 1]

From the command line the simulation runs in real time by default (``--realtime-factor 1``), as a
robot does and as ``lfp bridge-check`` demands (its clock_realtime check); ``--realtime-factor 0``
runs trajectories as fast as the CPU can (tests, benchmarks). ``sim_bridge`` keeps 0 as its
default: code that builds a bridge itself says how it wants it paced.

The bridge serves the simulated hardware only (physics and the camera); a client's driver plans,
removes the arm and closes every grid action through the camera, as it would with a real Baxter.
"""

from __future__ import annotations

import argparse
import logging
import os

from lfp_baxter.drivers.zenoh_remote.bridge.sim_backend import served_sim_hardware
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE
from lfp_baxter.robots.description import DEFAULT_ROBOT

__all__ = ["main", "sim_bridge"]


def sim_bridge(robot_id: str = "baxter", port: int = 7447, perturbation: str | None = None,
               realtime_factor: float = 0.0, check_every_s: float = 0.01, watchdog_s: float = 0.3,
               config: dict | str | os.PathLike | None = None, recorder=None, camera: str | None = None,
               envelope: str | os.PathLike | None = DEFAULT_ENVELOPE_FILE, robot: str = DEFAULT_ROBOT) -> Bridge:
    """A bridge (not started) over a new simulated ``robot`` of the catalogue (Baxter by default)
    in the nominal world, or in the world ``perturbation`` names. The hardware opens when the bridge starts; close it after the bridge
    (``bridge.hardware.close()``). ``check_every_s``: the simulated time between two looks at
    stop and the watchdog while a trajectory runs; ``camera``: a camera spec served instead of the
    render (both: ``served_sim_hardware``). ``envelope``: the safety envelope's file (§8.9; None: none)."""
    hardware = served_sim_hardware(robot, perturbation, realtime_factor, check_every_s, camera)
    return Bridge(hardware, robot_id=robot_id, port=port, config=config, watchdog_s=watchdog_s,
                  recorder=recorder, envelope=envelope)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Serve the MuJoCo simulation over Zenoh (as `lfp bridge`).")
    parser.add_argument("--robot-id", default="baxter")
    parser.add_argument("--port", type=int, default=7447)
    parser.add_argument("--realtime-factor", type=float, default=1.0,
                        help="simulated time per wall time while executing (default 1: real time, as a robot; "
                             "0: as fast as possible)")
    parser.add_argument("--watchdog", type=float, default=0.3, help="heartbeat watchdog, s")
    parser.add_argument("--perturb", default=None, help="a change of the simulated world (lfp perturbations)")
    parser.add_argument("--robot", default=DEFAULT_ROBOT, help="the robot of the catalogue simulated (robots/NAME/)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    bridge = sim_bridge(args.robot_id, args.port, args.perturb, args.realtime_factor, watchdog_s=args.watchdog,
                        robot=args.robot)
    try:
        bridge.serve_forever()
    finally:
        bridge.hardware.close()


if __name__ == "__main__":
    main()
