"""``lfp bridge --backend baxter``: a Baxter over ROS 1, on the master ``ROS_MASTER_URI`` names (a
real robot, or ``lfp baxter-sim``), with the stand-in's extras where the robot is the stand-in.
Read by ``lfp_baxter.drivers.registry``; rospy is imported only when the hardware is made."""

from __future__ import annotations

import argparse

from lfp_baxter.drivers.hardware import Hardware

__all__ = ["HELP", "ROBOT", "add_arguments", "check", "hardware"]

HELP = "a Baxter over ROS 1: the master ROS_MASTER_URI names, a real robot or `lfp baxter-sim`"
ROBOT = "baxter"


def add_arguments(group: argparse._ArgumentGroup) -> None:
    group.add_argument("--camera-topic", default=None,
                       help="the overhead camera's sensor_msgs/Image topic (default /overhead_camera/image_raw)")


def check(args: argparse.Namespace) -> None:
    if args.camera_topic is not None and args.camera is not None:
        raise ValueError("--camera-topic and --camera both name the camera: give one")


def hardware(args: argparse.Namespace) -> Hardware:
    from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosConfig
    from lfp_baxter.drivers.baxter_ros.stand_in.extras import BaxterWithStandInExtras
    from lfp_baxter.drivers.baxter_ros.topics import BaxterTopics
    from lfp_baxter.drivers.cameras.camera_override import with_camera

    topics = BaxterTopics(camera=args.camera_topic) if args.camera_topic else BaxterTopics()
    # The stand-in's extras (the puck reset, the empty table) where the robot is the stand-in; none on a Baxter.
    return with_camera(BaxterWithStandInExtras(BaxterRosConfig(topics=topics)), args.camera)
