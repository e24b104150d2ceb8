"""What the bridge streams and the client beats: ``joint_state``, ``status``, ``heartbeat`` (§5)."""

from __future__ import annotations

from dataclasses import dataclass

from lfp_baxter.core.types import JointState
from lfp_baxter.drivers.zenoh_remote.wire import fields as f
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.messages.codec import build, decoder, encode, require

MAX_STATE_JOINTS = 64
MAX_SEQ = 2**53 - 1  # exactly representable in every JSON implementation
STATES = ("idle", "executing", "holding", "fault")
# A fault passes by itself or needs a person at the robot: the words of
# lfp_baxter.drivers.hardware.FAULT_KINDS (the protocol imports no driver; a test holds them equal).
FAULT_KINDS = ("transient", "operator")
# The robot a status without ``robot`` speaks for: what every bridge before the field served.
ROBOT_UNSAID = "baxter"


@dataclass(frozen=True)
class Status:
    state: str  # "idle" | "executing" | "holding" | "fault"
    detail: str
    stamp: float
    # With state "fault": "transient" (passes by itself) or "operator" (needs a person); None
    # otherwise, and for the fault of an older bridge, which does not say (it reads as "operator").
    fault_kind: str | None = None
    # The robot of the catalogue the bridge serves (robots/<name>/); sent only for a robot other
    # than ROBOT_UNSAID, so a Baxter bridge's status is what it was before the field.
    robot: str = ROBOT_UNSAID

    @property
    def transient_fault(self) -> bool:
        """In a fault that the bridge says passes by itself."""
        return self.state == "fault" and self.fault_kind == "transient"


@dataclass(frozen=True)
class Heartbeat:
    client_id: str
    seq: int
    stamp: float  # client clock, s


def _parse_joint_state(h: dict, body: bytes) -> JointState:
    f.check_fields("joint_state", h, ("names", "position", "velocity", "stamp"))
    names = f.joint_names("joint_state.names", h["names"], MAX_STATE_JOINTS)
    position = f.numbers("joint_state.position", h["position"], len(names), "names")
    velocity = f.numbers("joint_state.velocity", h["velocity"], len(names), "names")
    return build(JointState, names=names, position=position, velocity=velocity,
                 stamp=f.stamp("joint_state.stamp", h["stamp"]))


def _parse_status(h: dict, body: bytes) -> Status:
    optional = tuple(key for key in ("fault_kind", "robot") if key in h)
    f.check_fields("status", h, ("state", "detail", "stamp", *optional))
    state = f.choice("status.state", h["state"], STATES)
    kind = None
    if "fault_kind" in h:  # an older bridge's status has none
        if state != "fault":
            raise ProtocolError(f"status.fault_kind is sent only with state 'fault', not {state!r}")
        kind = f.choice("status.fault_kind", h["fault_kind"], FAULT_KINDS)
    robot = ROBOT_UNSAID
    if "robot" in h:  # a bridge serving another robot than Baxter says which
        robot = f.text("status.robot", h["robot"], f.ID_PATTERN)
        if robot == ROBOT_UNSAID:
            raise ProtocolError(f"status.robot is sent only for a robot other than {ROBOT_UNSAID!r}")
    return Status(
        state=state,
        detail=f.text("status.detail", h["detail"]),
        stamp=f.stamp("status.stamp", h["stamp"]),
        fault_kind=kind,
        robot=robot,
    )


def _parse_heartbeat(h: dict, body: bytes) -> Heartbeat:
    f.check_fields("heartbeat", h, ("client_id", "seq", "stamp"))
    return Heartbeat(
        client_id=f.text("heartbeat.client_id", h["client_id"], f.ID_PATTERN),
        seq=f.integer("heartbeat.seq", h["seq"], 0, MAX_SEQ),
        stamp=f.stamp("heartbeat.stamp", h["stamp"]),
    )


decode_joint_state = decoder("joint_state", _parse_joint_state)
decode_status = decoder("status", _parse_status)
decode_heartbeat = decoder("heartbeat", _parse_heartbeat)


def encode_joint_state(state: JointState) -> bytes:
    require(state, JointState, "a JointState")
    return encode("joint_state", {
        "names": list(state.names),
        "position": f.finite_list("joint_state.position", state.position),
        "velocity": f.finite_list("joint_state.velocity", state.velocity),
        "stamp": float(state.stamp),
    })


def encode_status(status: Status) -> bytes:
    require(status, Status, "a Status")
    header = {"state": status.state, "detail": f.clip(status.detail), "stamp": float(status.stamp)}
    if status.fault_kind is not None:
        header["fault_kind"] = status.fault_kind
    if status.robot != ROBOT_UNSAID:
        header["robot"] = f.text("status.robot", status.robot, f.ID_PATTERN)
    return encode("status", header)


def encode_heartbeat(heartbeat: Heartbeat) -> bytes:
    require(heartbeat, Heartbeat, "a Heartbeat")
    return encode("heartbeat", {"client_id": heartbeat.client_id, "seq": heartbeat.seq,
                                "stamp": float(heartbeat.stamp)})
