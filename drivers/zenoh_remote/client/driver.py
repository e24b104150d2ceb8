"""The Zenoh-remote Baxter behind the driver interface: ``GridArmDriver`` over ``ZenohHardware``.

Everything but execution stays on this side, as in the simulation: mink IK and ruckig planning,
the camera calibration and arm removal, the closed loop. The bridge next to the robot
(docs/zenoh_protocol.md) executes, answers camera queries and streams joint states. A failure
moves the driver to ERROR; ``reconnect()`` (or ``recover()``) brings it back once a bridge
answers again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from lfp_baxter.core.driver_spec import ZenohSpec
from lfp_baxter.core.errors import NotConnectedError
from lfp_baxter.drivers.driver_interface import Lifecycle
from lfp_baxter.drivers.grid_arm.driver import GridArmConfig, GridArmDriver
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink

__all__ = ["ZenohConfig", "ZenohDriver"]


@dataclass(frozen=True)
class ZenohConfig(GridArmConfig):
    link: ZenohLink = field(default_factory=ZenohLink)  # where the bridge is, how long to wait for it

    @classmethod
    def from_spec(cls, spec: ZenohSpec, **options) -> ZenohConfig:
        return cls(link=ZenohLink.from_spec(spec), **options)


class ZenohDriver(GridArmDriver):
    def __init__(self, config: ZenohConfig | None = None) -> None:
        config = config or ZenohConfig()
        super().__init__(ZenohHardware(config.link), config)

    def reconnect(self, timeout_s: float | None = None) -> None:
        """Back to ACTIVE from ERROR once a bridge answers again (e.g. after it restarted)."""
        if self.state is not Lifecycle.ERROR:
            raise NotConnectedError(f"reconnect() is for a driver in error, this one is {self.state.value}")
        self.hardware.wait_for_bridge(self.config.link.connect_timeout_s if timeout_s is None else timeout_s,
                                      since=time.monotonic())
        self._state, self._error = Lifecycle.ACTIVE, None
