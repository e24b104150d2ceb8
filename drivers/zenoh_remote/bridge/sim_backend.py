"""``lfp bridge --backend sim``: the MuJoCo simulation of any robot of the catalogue, served as a
robot's hardware (physics and the camera; the client plans, removes the arm and closes each grid
action through the camera, as with a real robot). Read by ``lfp_baxter.drivers.registry``; MuJoCo
is imported only when the hardware is made, so the bridge's install lists this backend without it."""

from __future__ import annotations

import argparse

from lfp_baxter.drivers.hardware import Hardware, check_positive
from lfp_baxter.robots.description import DEFAULT_ROBOT

__all__ = ["HELP", "ROBOT", "add_arguments", "check", "hardware", "served_sim_hardware"]

HELP = "the MuJoCo simulation (of --robot NAME, default baxter)"
ROBOT = None  # any robot of the catalogue


def add_arguments(group: argparse._ArgumentGroup) -> None:
    group.add_argument("--realtime-factor", type=float, default=1.0,
                       help="pace trajectories at this many x real time (default 1: real time, as a robot, which "
                            "lfp bridge-check demands; 0: as fast as the sim runs)")


def check(args: argparse.Namespace) -> None:
    check_positive("--realtime-factor", args.realtime_factor, allow_zero=True)


def hardware(args: argparse.Namespace) -> Hardware:
    return served_sim_hardware(robot=args.robot or DEFAULT_ROBOT, realtime_factor=args.realtime_factor,
                               camera=args.camera)


def served_sim_hardware(robot: str = DEFAULT_ROBOT, perturbation: str | None = None, realtime_factor: float = 0.0,
                        check_every_s: float = 0.01, camera: str | None = None) -> Hardware:
    """A new simulated ``robot`` in the nominal world (or the one ``perturbation`` names), not
    opened. ``check_every_s``: the simulated time between two looks at stop and the watchdog while
    a trajectory runs, which is also how often the joint states' stamp advances: 10 ms, so that
    states published at 50 Hz are each a new one. ``camera``: a camera spec
    (``lfp_baxter.drivers.cameras.registry``) whose frames are served instead of the render."""
    from lfp_baxter.drivers.cameras.camera_override import with_camera
    from lfp_baxter.drivers.mujoco_sim.driver import SimConfig, robot_workspace, sim_hardware
    from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation

    sim = SimConfig(perturbation=perturbation, robot=robot)
    simulated = sim_hardware(sim, robot_workspace(sim), get_perturbation(perturbation) if perturbation else None,
                             realtime_factor=check_positive("realtime_factor", realtime_factor, allow_zero=True),
                             check_every_s=check_every_s)
    return with_camera(simulated, camera)
