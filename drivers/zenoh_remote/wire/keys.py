"""Where everything is: the Zenoh key expressions of one robot, and the default Zenoh configuration.

Every key lies under ``lfp/<robot_id>/`` (docs/zenoh_protocol.md §2): robots sharing a network
never see each other's commands. Scouting is off by default (§1): nothing is discovered by accident.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from lfp_baxter.core.driver_spec import ROBOT_ID_PATTERN  # 1-64 letters, digits, '_' or '-': one key chunk
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, show


def check_robot_id(robot_id) -> str:
    """Return ``robot_id`` if it matches ROBOT_ID_PATTERN, else raise ProtocolError naming it."""
    if not isinstance(robot_id, str) or re.fullmatch(ROBOT_ID_PATTERN, robot_id) is None:
        raise ProtocolError(
            f"invalid robot id {show(robot_id)}: it must match {ROBOT_ID_PATTERN} "
            "(1-64 letters, digits, '_' or '-')"
        )
    return robot_id


@dataclass(frozen=True)
class Keys:
    """Every key expression of one robot, all under ``lfp/<robot_id>/``.

    Who declares what (P: publication, Q: queryable, L: liveliness token):
    bridge: alive (L), status (P), joint_states (P), trajectory_result (P), pick_place_result (P),
    camera, trajectory, pick_place, gripper, stop, sim_reset_puck, sim_empty_scene (Q; the last
    two only on simulation bridges);
    client: heartbeat (P).
    """

    robot_id: str

    def __post_init__(self) -> None:
        check_robot_id(self.robot_id)

    @property
    def prefix(self) -> str:
        return f"lfp/{self.robot_id}"

    @property
    def all(self) -> str:
        """Matches every key of this robot (for access control rules)."""
        return f"{self.prefix}/**"

    @property
    def alive(self) -> str:
        return f"{self.prefix}/bridge/alive"

    @property
    def status(self) -> str:
        return f"{self.prefix}/bridge/status"

    @property
    def joint_states(self) -> str:
        return f"{self.prefix}/arm/joint_states"

    @property
    def camera(self) -> str:
        return f"{self.prefix}/camera/overhead"

    @property
    def trajectory(self) -> str:
        return f"{self.prefix}/arm/trajectory"

    @property
    def trajectory_result(self) -> str:
        return f"{self.prefix}/arm/trajectory/result"

    @property
    def pick_place(self) -> str:
        return f"{self.prefix}/arm/pick_place"

    @property
    def pick_place_result(self) -> str:
        return f"{self.prefix}/arm/pick_place/result"

    @property
    def gripper(self) -> str:
        return f"{self.prefix}/arm/gripper"

    @property
    def stop(self) -> str:
        return f"{self.prefix}/arm/stop"

    @property
    def heartbeat(self) -> str:
        return f"{self.prefix}/client/heartbeat"

    @property
    def sim_reset_puck(self) -> str:
        return f"{self.prefix}/sim/reset_puck"

    @property
    def sim_empty_scene(self) -> str:
        return f"{self.prefix}/sim/empty_scene"

    def as_dict(self) -> dict[str, str]:
        """Name -> key expression, for every key of the protocol."""
        return {name: getattr(self, name) for name in KEY_NAMES}


KEY_NAMES = (
    "alive", "status", "joint_states", "camera", "trajectory", "trajectory_result", "pick_place",
    "pick_place_result", "gripper", "stop", "heartbeat", "sim_reset_puck", "sim_empty_scene",
)


def zenoh_config(role: str, port: int, host: str = "127.0.0.1") -> dict:
    """The default Zenoh configuration, as a dict for ``zenoh.Config.from_json5(json.dumps(...))``.

    Peer mode, loopback TCP only, no multicast or gossip scouting: the bridge (``role="bridge"``)
    listens on tcp/<host>:<port>, the client (``role="client"``) connects there.
    """
    if role not in ("bridge", "client"):
        raise ValueError(f"role must be 'bridge' or 'client', got {role!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port must be an int in 1..65535, got {port!r}")
    endpoint = [f"tcp/{host}:{port}"]
    return {
        "mode": "peer",
        "listen": {"endpoints": endpoint if role == "bridge" else []},
        # Zenoh retries a lost link at 1 s, 2 s, then every 4 s by default: a link back after 3 s was
        # found ~7 s later, past the client's connect timeout. A retry every 0.25-0.5 s instead.
        "connect": {"endpoints": endpoint if role == "client" else [],
                    "retry": {"period_init_ms": 250, "period_max_ms": 500, "period_increase_factor": 1.5}},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }

