"""Where a robot's bridge is and how long the client waits for it: ``ZenohLink``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import zenoh

from lfp_baxter.core.driver_spec import ZenohSpec, parse_driver_spec
from lfp_baxter.drivers.zenoh_remote.wire.keys import check_robot_id
from lfp_baxter.drivers.zenoh_remote.wire.keys import zenoh_config as default_zenoh_config

__all__ = ["ZenohLink"]


@dataclass(frozen=True)
class ZenohLink:
    """Where the bridge is and how long to wait for it."""

    robot_id: str = "baxter"
    endpoint: str = "tcp/127.0.0.1:7447"  # where the bridge listens (loopback by default)
    zenoh_config_file: Path | None = None  # a whole Zenoh JSON5 config instead (TLS, access control)
    connect_timeout_s: float = 5.0
    query_timeout_s: float = 1.0  # trajectory / camera / stop replies (docs/zenoh_protocol.md §6)
    slow_query_timeout_s: float = 10.0  # gripper and simulation queries
    result_margin_s: float = 5.0  # a trajectory's result may come this long after its duration
    max_frame_age_s: float = 0.5
    # A frame younger than this on the robot's clock is the camera's latest (30 fps): while no
    # command was sent since, looking again gives the same frame instead of fetching it again.
    frame_period_s: float = 1.0 / 30.0
    max_state_age_s: float = 0.5
    heartbeat_period_s: float = 0.1
    operator_timeout_s: float = 120.0  # recover(): how long the robot's operator may take to clear a fault
    # recover(): how long a fault that passes by itself may take (a topic that dropped for 30 s, with
    # margin), and a bridge gone meanwhile (a link cut, a restart)
    transient_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        check_robot_id(self.robot_id)

    def zenoh_config(self) -> zenoh.Config:
        if self.zenoh_config_file is not None:
            return zenoh.Config.from_file(str(self.zenoh_config_file))
        host, _, port = self.endpoint.removeprefix("tcp/").rpartition(":")
        try:
            return zenoh.Config.from_json5(json.dumps(default_zenoh_config("client", int(port), host=host)))
        except ValueError as error:
            raise ValueError(f"bad Zenoh endpoint {self.endpoint!r} (expected tcp/HOST:PORT): {error}") from None

    @classmethod
    def from_spec(cls, spec: ZenohSpec | str, **options) -> ZenohLink:
        """The link to the bridge ``spec`` names (a ZenohSpec or a ``zenoh://`` string), ``options``
        as the fields'. ValueError for a spec that is not a Zenoh one."""
        spec = parse_driver_spec(spec)
        if not isinstance(spec, ZenohSpec):
            raise ValueError(f"not a Zenoh bridge: {spec.text!r} (expected zenoh://HOST:PORT[/ROBOT_ID][?config=FILE])")
        return cls(robot_id=spec.robot_id, endpoint=spec.endpoint, zenoh_config_file=spec.config_file, **options)
