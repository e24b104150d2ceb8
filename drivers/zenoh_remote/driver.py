"""The Zenoh-remote Baxter behind the driver interface: ``GridArmDriver`` over ``ZenohHardware``.

Everything but execution stays on this side, as in the simulation: mink IK and ruckig planning,
the camera calibration and arm removal, the closed loop. The bridge next to the robot
(docs/zenoh_protocol.md) executes, answers camera queries and streams joint states. A failure
moves the driver to ERROR; ``reconnect()`` (or ``recover()``) brings it back once a bridge
answers again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path

from core.driver_spec import ZenohSpec
from core.errors import NotConnectedError
from drivers.base import Lifecycle
from drivers.grid_arm_driver import GridArmConfig, GridArmDriver
from drivers.zenoh_remote.hardware import ZenohHardware, ZenohLink
from drivers.zenoh_remote.keys import check_robot_id

__all__ = ["ZenohConfig", "ZenohDriver"]


@dataclass(frozen=True)
class ZenohConfig(GridArmConfig):
    robot_id: str = "baxter"
    endpoint: str = "tcp/127.0.0.1:7447"  # where the bridge listens (loopback by default)
    zenoh_config_file: Path | None = None  # a whole Zenoh JSON5 config instead (TLS, access control)
    connect_timeout_s: float = 5.0
    query_timeout_s: float = 1.0
    slow_query_timeout_s: float = 10.0
    result_margin_s: float = 5.0
    max_frame_age_s: float = 0.5
    frame_period_s: float = 1.0 / 30.0
    max_state_age_s: float = 0.5
    heartbeat_period_s: float = 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        check_robot_id(self.robot_id)

    @classmethod
    def from_spec(cls, spec: ZenohSpec, **options) -> ZenohConfig:
        return cls(robot_id=spec.robot_id, endpoint=spec.endpoint, zenoh_config_file=spec.config_file, **options)

    def link(self) -> ZenohLink:
        return ZenohLink(**{f.name: getattr(self, f.name) for f in fields(ZenohLink)})


class ZenohDriver(GridArmDriver):
    def __init__(self, config: ZenohConfig | None = None) -> None:
        config = config or ZenohConfig()
        super().__init__(ZenohHardware(config.link()), config)

    def reconnect(self, timeout_s: float | None = None) -> None:
        """Back to ACTIVE from ERROR once a bridge answers again (e.g. after it restarted)."""
        if self.state is not Lifecycle.ERROR:
            raise NotConnectedError(f"reconnect() is for a driver in error, this one is {self.state.value}")
        self.hardware.wait_for_bridge(self.config.connect_timeout_s if timeout_s is None else timeout_s,
                                      since=time.monotonic())
        self._state, self._error = Lifecycle.ACTIVE, None
