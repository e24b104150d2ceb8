"""``lfp baxter-sim``: the Baxter stand-in on the ROS master ``ROS_MASTER_URI`` names, until stopped.

``add_arguments`` and ``run`` are what ``lfp_baxter.lfp.app.backends`` calls; ``main`` runs it
alone (``python -m lfp_baxter.drivers.baxter_ros.stand_in.cli``). Prints ``baxter-sim: ready``
once the node is up: what a launcher waits for.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from lfp_baxter.drivers.baxter_ros.stand_in.console import start_console
from lfp_baxter.drivers.baxter_ros.stand_in.node import BaxterStandIn
from lfp_baxter.drivers.baxter_ros.stand_in.robot_state import DROPPABLE_TOPICS
from lfp_baxter.drivers.baxter_ros.topics import JOINT_STATE_RATE_HZ, BaxterTopics

__all__ = ["add_arguments", "main", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--realtime-factor", type=float, default=1.0,
                        help="simulated time per wall time while the arm moves (default 1, a real robot; "
                             "0: as fast as the CPU can)")
    parser.add_argument("--camera-topic", default=BaxterTopics.camera, help="where the overhead camera's images go")
    parser.add_argument("--camera-rate", type=float, default=30.0, help="camera frames per second at most")
    parser.add_argument("--joint-state-rate", type=float, default=JOINT_STATE_RATE_HZ)
    parser.add_argument("--gripper-calibrated", action="store_true",
                        help="start with the gripper calibrated (a real one needs its calibrate command)")
    parser.add_argument("--perturb", default=None, help="a change of the simulated world (lfp perturbations)")
    parser.add_argument("--console", action="store_true",
                        help="read faults and operator actions from stdin, one per line: estop, release_estop, reset, "
                             "enable, disable, error, drop:TOPIC, restore:TOPIC, drop_for:TOPIC:SECONDS, estop_in_carry:0.3, "
                             f"in_carry:0.3 FAULT, puck:X,Y, realtime:1 (TOPIC: {', '.join(DROPPABLE_TOPICS)})")


def run(args: argparse.Namespace) -> int:
    # The simulation here, not at the top: the CLI builds every command's parser with
    # add_arguments, and `lfp bridge` on a workstation without MuJoCo must not load it to do so.
    from lfp_baxter.drivers.mujoco_sim.driver import SimConfig, robot_workspace, sim_hardware
    from lfp_baxter.drivers.mujoco_sim.perturbations import get_perturbation

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    sim = SimConfig(perturbation=args.perturb)  # the stand-in plays a Baxter: the default robot
    hardware = sim_hardware(sim, robot_workspace(sim),
                            get_perturbation(args.perturb) if args.perturb else None,
                            realtime_factor=args.realtime_factor, check_every_s=0.01)
    hardware.open()
    stand_in = BaxterStandIn(hardware, BaxterTopics(camera=args.camera_topic),
                             joint_state_rate_hz=args.joint_state_rate, camera_rate_hz=args.camera_rate,
                             gripper_calibrated=args.gripper_calibrated)
    stand_in.start()
    print("baxter-sim: ready", flush=True)  # what a launcher waits for
    if args.console:
        start_console(stand_in)
    try:
        while not stand_in.is_shutdown():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stand_in.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="lfp baxter-sim", description=(
        "A Baxter on a ROS master, played by the MuJoCo simulation: Baxter's topics and trajectory action "
        "(ROS_MASTER_URI says which master)."))
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
