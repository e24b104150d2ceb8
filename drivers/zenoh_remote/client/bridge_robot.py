"""Which robot a bridge serves, from its status (docs/zenoh_protocol.md §5 ``status.robot``),
looked up in this client's catalogue (robots/<name>/)."""

from __future__ import annotations

import functools

from lfp_baxter.core.errors import DriverError, NotConnectedError
from lfp_baxter.drivers.grid_arm.motion.limits import arm_joint_limits
from lfp_baxter.drivers.hardware import Hardware
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink
from lfp_baxter.robots.description import RobotDescription, load_robot, robot_names
from lfp_baxter.robots.robot_model import load_arm_model
from lfp_baxter.robots.viewer_urdf import viewer_urdf_path

__all__ = ["RobotNamedByBridge", "bridge_robot"]


def bridge_robot(bridge: BridgeLink, timeout_s: float) -> RobotDescription:
    """The robot named by the bridge's status (the first to come, at most ``timeout_s``);
    NotConnectedError when none comes, DriverError when this client's catalogue lacks it."""
    status = bridge.wait_until(bridge.latest_status, timeout_s)
    at = f" at {bridge.where}" if bridge.where else ""
    if status is None:
        raise NotConnectedError(f"no status from the bridge for robot id {bridge.robot_id!r}{at} within "
                                f"{timeout_s:.1f} s: it says which robot it serves there")
    name = status.message.robot
    if name not in robot_names():
        raise DriverError(f"the bridge for robot id {bridge.robot_id!r}{at} serves the robot {name!r}, which "
                          f"this client's catalogue (robots/) lacks (it holds: {', '.join(robot_names())}); "
                          "install a version of lfp-baxter that has it")
    return load_robot(name)


class RobotNamedByBridge(Hardware):
    """A ``Hardware`` whose robot a bridge names: ``learn_robot`` once the bridge is there, then
    its arm, limits and URDF are that robot's."""

    _robot: RobotDescription | None = None

    def learn_robot(self, bridge: BridgeLink, timeout_s: float) -> RobotDescription:
        self._robot = bridge_robot(bridge, timeout_s)
        self.__dict__.pop("limits", None)  # another robot's limits, if another bridge was there before
        return self._robot

    @property
    def robot(self) -> RobotDescription:
        if self._robot is None:
            raise NotConnectedError("the Zenoh hardware is not open: the bridge says which robot it serves then")
        return self._robot

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self.robot.arm_joints

    @functools.cached_property
    def limits(self):
        """The robot's own limits; the bridge holds every command to its robot's."""
        return arm_joint_limits(self.robot, load_arm_model(self.robot))

    def robot_urdf(self):
        return viewer_urdf_path(self.robot)
