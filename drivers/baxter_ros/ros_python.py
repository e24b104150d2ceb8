"""Where ROS 1's Python packages come from: Debian's ``python3-rospy`` family.

``launch_scripts/setup.sh`` installs them with apt and links ROS's own packages (and only those)
into ``.venv/ros-debian``, which a ``.pth`` file puts on the venv's path after its own
site-packages: the venv's numpy, yaml, ... still win. ``import_ros`` gives a clear error when
that has not been done, instead of an ImportError deep inside a node.
"""

from __future__ import annotations

import logging
import shutil
import sys
from pathlib import Path

#: ROS's own Python packages that setup.sh links into the venv (Debian's python3-<name> packages).
ROS_MODULES = ("rospy", "rosgraph", "rosmaster", "roslib", "rospkg", "catkin_pkg", "catkin", "genpy", "genmsg",
               "actionlib", "actionlib_msgs", "std_msgs", "sensor_msgs", "trajectory_msgs", "geometry_msgs",
               "rosgraph_msgs", "roscpp")

__all__ = ["ROS_MODULES", "RosMissing", "import_ros", "init_node", "link_ros_modules", "rosmaster_command"]


class RosMissing(ImportError):
    """ROS 1's Python packages are not installed where this interpreter can see them."""


def import_ros():
    """``rospy``, or ``RosMissing`` saying how to install it."""
    try:
        import rospy  # the point of this function: ROS is the ros extra's, absent elsewhere
    except ImportError as error:
        raise RosMissing(
            f"ROS 1 is not available to {sys.executable} ({error}). Install it with "
            "launch_scripts/setup.sh (Debian: apt-get install python3-rospy python3-rosmaster python3-actionlib "
            "python3-sensor-msgs python3-trajectory-msgs; the venv sees them through .venv/ros-debian)") from None
    return rospy


def init_node(rospy, name: str, **options) -> None:
    """``rospy.init_node(name, **options)``, this process's logging left as it was.

    rospy configures Python's logging from /etc/ros/python_logging.conf, whose root logger
    writes to a file under ~/.ros/log only: every warning of the bridge and the stand-in would
    leave the terminal (and ``lfp -v``'s INFO lines with them). The root's handlers and level
    from before are put back beside ROS's file."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    rospy.init_node(name, **options)
    for handler in handlers:
        if handler not in root.handlers:
            root.addHandler(handler)
    root.setLevel(level)


def rosmaster_command() -> list[str]:
    """The command that starts a ROS master (Debian's ``rosmaster`` script); RosMissing if absent."""
    path = shutil.which("rosmaster")
    if path is None:
        raise RosMissing("rosmaster is not installed (Debian: apt-get install python3-rosmaster; "
                         "launch_scripts/setup.sh does it)")
    return [path, "--core"]


def link_ros_modules(folder: str, dist_packages: str = "/usr/lib/python3/dist-packages") -> None:
    """Link ``ROS_MODULES`` from Debian's ``dist_packages`` into ``folder`` (setup.sh's step)."""
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    missing = [name for name in ROS_MODULES if not (Path(dist_packages) / name).exists()]
    if missing:
        raise SystemExit(f"ROS modules missing from {dist_packages}: {', '.join(missing)} "
                         "(apt-get install python3-rospy python3-rosmaster python3-actionlib ...)")
    for name in ROS_MODULES:
        link = target / name
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(Path(dist_packages) / name)


if __name__ == "__main__":  # python -m lfp_baxter.drivers.baxter_ros.ros_python FOLDER
    link_ros_modules(sys.argv[1])
