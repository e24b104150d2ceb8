"""Baxter's ROS messages as this stack's types, and back: camera images and joint trajectories.

One place for both sides of the topics: the bridge's hardware (``hardware``) reads images and
sends trajectory goals; the stand-in (``stand_in.node``) sends images and reads trajectory goals.
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.types import JointTrajectory

__all__ = ["image_to_rgb", "rgb_to_image", "ros_trajectory_to_core", "trajectory_goal"]


def image_to_rgb(msg) -> np.ndarray:
    """A sensor_msgs/Image as H x W x 3 uint8 RGB (rgb8 or bgr8; a padded ``step`` unpadded)."""
    if msg.encoding not in ("rgb8", "bgr8"):
        raise DriverError(f"the camera sends {msg.encoding!r} images; rgb8 or bgr8 is needed")
    row = msg.width * 3
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise DriverError(f"a {msg.width}x{msg.height} image with step {msg.step} and {len(msg.data)} bytes is malformed")
    rows = np.frombuffer(msg.data, dtype=np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    image = rows[:, :row].reshape(msg.height, msg.width, 3)
    return np.ascontiguousarray(image[:, :, ::-1] if msg.encoding == "bgr8" else image)


def rgb_to_image(image_class, image: np.ndarray, stamp, frame_id: str):
    """H x W x 3 uint8 RGB as an ``image_class`` (sensor_msgs/Image) message, rgb8, unpadded."""
    msg = image_class(height=image.shape[0], width=image.shape[1], encoding="rgb8", is_bigendian=0,
                      step=image.shape[1] * 3, data=np.ascontiguousarray(image, dtype=np.uint8).tobytes())
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    return msg


def trajectory_goal(goal_class, trajectory: JointTrajectory):
    """``trajectory`` as a ``goal_class`` (control_msgs/FollowJointTrajectoryGoal), to start now."""
    # ROS's Python packages exist only where the ros extra is; this module is imported without them.
    import rospy
    from trajectory_msgs.msg import JointTrajectory as RosTrajectory, JointTrajectoryPoint

    goal = goal_class()
    ros = RosTrajectory(joint_names=list(trajectory.joint_names))
    for i, t in enumerate(trajectory.times):
        ros.points.append(JointTrajectoryPoint(
            positions=trajectory.positions[i].tolist(), velocities=trajectory.velocities[i].tolist(),
            accelerations=trajectory.accelerations[i].tolist(), time_from_start=rospy.Duration.from_sec(float(t))))
    goal.trajectory = ros  # header stamp 0: start now
    return goal


def ros_trajectory_to_core(trajectory, joint_names: tuple[str, ...]) -> JointTrajectory:
    """A trajectory_msgs/JointTrajectory as the stack's JointTrajectory, in ``joint_names``' order;
    ValueError naming what is wrong."""
    names = tuple(trajectory.joint_names)
    if sorted(names) != sorted(joint_names):
        raise ValueError(f"the goal's joints {names} are not the limb's {joint_names}")
    order = [names.index(name) for name in joint_names]
    points = trajectory.points
    if len(points) < 2:
        raise ValueError(f"a trajectory needs at least 2 points, got {len(points)}")
    n = len(names)

    def column(field):
        rows = [getattr(p, field) for p in points]
        if any(len(row) != n for row in rows):
            raise ValueError(f"every point needs {n} {field}")
        return np.array(rows, dtype=float)[:, order]

    times = np.array([p.time_from_start.to_sec() for p in points])
    return JointTrajectory(joint_names, times - times[0], column("positions"), column("velocities"),
                           column("accelerations"))
