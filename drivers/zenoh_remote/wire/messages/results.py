"""How a command ended, published once per command: ``trajectory_result``, ``pick_place_result`` (§5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfp_baxter.drivers.zenoh_remote.wire import fields as f
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, show
from lfp_baxter.drivers.zenoh_remote.wire.messages.codec import decoder, encode, require
from lfp_baxter.drivers.zenoh_remote.wire.messages.commands import MAX_TRAJECTORY_JOINTS, SEGMENTS

OUTCOMES = ("succeeded", "aborted", "stopped")


@dataclass(frozen=True)
class TrajectoryExecutionResult:
    """How the execution of joint trajectory ``id`` ended (the ``trajectory_result`` message;
    not ``lfp.evaluation``'s result of a whole grid trajectory)."""

    id: str
    outcome: str  # "succeeded" | "aborted" | "stopped"
    error: str | None  # None exactly when outcome == "succeeded"
    joint_names: tuple[str, ...]
    final_position: np.ndarray | None  # rad, measured when execution ended; None: could not be (never when succeeded)
    stamp: float


@dataclass(frozen=True)
class PickPlaceResult:
    """Published when the execution of pick_place ``id`` ends."""

    id: str
    outcome: str  # "succeeded" | "aborted" | "stopped"
    error: str | None  # None exactly when outcome == "succeeded"
    segment: int  # 1-3: executing (or just finished, if it ended at the gripper event after it)
    closed_on_object: bool | None  # after the close: does the gripper hold something; None: not closed
    joint_names: tuple[str, ...]
    final_position: np.ndarray | None  # rad, measured when execution ended; None: could not be (never when succeeded)
    started: float  # bridge clock when execution began
    stamp: float  # ... and when it ended

    @property
    def duration(self) -> float:
        """How long the bridge executed, on its own clock."""
        return self.stamp - self.started


def _final_position(kind: str, succeeded: bool, value, names: tuple[str, ...]) -> np.ndarray | None:
    """Where the arm ended, measured; null when it could not be measured, never for a success."""
    if value is None:
        if succeeded:
            raise ProtocolError(f"{kind}.final_position is null, but a succeeded command says where the arm ended")
        return None
    return f.numbers(f"{kind}.final_position", value, len(names), "joint_names")


def _encoded_final_position(kind: str, final: np.ndarray | None):
    return None if final is None else f.finite_list(f"{kind}.final_position", final)


def _parse_trajectory_result(h: dict, body: bytes) -> TrajectoryExecutionResult:
    f.check_fields("trajectory_result", h, ("id", "outcome", "error", "joint_names", "final_position", "stamp"))
    outcome = f.choice("trajectory_result.outcome", h["outcome"], OUTCOMES)
    names = f.joint_names("trajectory_result.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    return TrajectoryExecutionResult(
        id=f.text("trajectory_result.id", h["id"], f.ID_PATTERN),
        outcome=outcome,
        error=f.error_text("trajectory_result", outcome == "succeeded", h["error"]),
        joint_names=names,
        final_position=_final_position("trajectory_result", outcome == "succeeded", h["final_position"], names),
        stamp=f.stamp("trajectory_result.stamp", h["stamp"]),
    )


def _parse_pick_place_result(h: dict, body: bytes) -> PickPlaceResult:
    kind = "pick_place_result"
    f.check_fields(kind, h, ("id", "outcome", "error", "segment", "closed_on_object", "joint_names",
                             "final_position", "started", "stamp"))
    outcome = f.choice(f"{kind}.outcome", h["outcome"], OUTCOMES)
    segment = f.integer(f"{kind}.segment", h["segment"], 1, len(SEGMENTS))
    closed = h["closed_on_object"]
    if closed is not None:
        f.boolean(f"{kind}.closed_on_object", closed)
    if outcome == "succeeded" and (segment != len(SEGMENTS) or closed is None):
        raise ProtocolError(f"{kind}: a succeeded pick_place ran all {len(SEGMENTS)} segments and closed the "
                            f"gripper, but segment = {segment} and closed_on_object = {show(closed)}")
    names = f.joint_names(f"{kind}.joint_names", h["joint_names"], MAX_TRAJECTORY_JOINTS)
    started, stamp = f.stamp(f"{kind}.started", h["started"]), f.stamp(f"{kind}.stamp", h["stamp"])
    if stamp < started:
        raise ProtocolError(f"{kind}.stamp = {stamp!r} is before started = {started!r}")
    return PickPlaceResult(
        id=f.text(f"{kind}.id", h["id"], f.ID_PATTERN),
        outcome=outcome,
        error=f.error_text(kind, outcome == "succeeded", h["error"]),
        segment=segment,
        closed_on_object=closed,
        joint_names=names,
        final_position=_final_position(kind, outcome == "succeeded", h["final_position"], names),
        started=started,
        stamp=stamp,
    )


decode_trajectory_result = decoder("trajectory_result", _parse_trajectory_result)
decode_pick_place_result = decoder("pick_place_result", _parse_pick_place_result)


def encode_trajectory_result(result: TrajectoryExecutionResult) -> bytes:
    require(result, TrajectoryExecutionResult, "a TrajectoryExecutionResult")
    return encode("trajectory_result", {
        "id": result.id,
        "outcome": result.outcome,
        "error": None if result.error is None else f.clip(result.error),
        "joint_names": list(result.joint_names),
        "final_position": _encoded_final_position("trajectory_result", result.final_position),
        "stamp": float(result.stamp),
    })


def encode_pick_place_result(result: PickPlaceResult) -> bytes:
    require(result, PickPlaceResult, "a PickPlaceResult")
    return encode("pick_place_result", {
        "id": result.id,
        "outcome": result.outcome,
        "error": None if result.error is None else f.clip(result.error),
        "segment": result.segment,
        "closed_on_object": result.closed_on_object,
        "joint_names": list(result.joint_names),
        "final_position": _encoded_final_position("pick_place_result", result.final_position),
        "started": float(result.started),
        "stamp": float(result.stamp),
    })
