"""The messages of docs/zenoh_protocol.md §5: a typed object per kind, its encoder and its decoder.

``encode_<kind>`` turns plain data (``lfp_baxter.core.types``, the dataclasses here) into bytes and
``decode_<kind>`` back, validating every field by the rules of §4 (``fields``); :func:`parse`
decodes a message of any kind. Everything a decoder refuses raises :class:`ProtocolError`
saying what is wrong, and nothing an encoder returns is refused on the other side.

By concern: ``states`` (joint_state, status, heartbeat), ``commands`` (trajectory, pick_place,
gripper, stop and their replies), ``results`` (trajectory_result, pick_place_result),
``frames`` (the camera's frame, the simulation's empty scene and reset_puck), over ``codec``
(the one table of parsers). This package re-exports their public names.
"""

from lfp_baxter.drivers.zenoh_remote.wire.messages.codec import encode, missing_kinds, parse
from lfp_baxter.drivers.zenoh_remote.wire.messages.states import (
    MAX_STATE_JOINTS, MAX_SEQ, STATES, FAULT_KINDS, ROBOT_UNSAID, Status, Heartbeat, decode_joint_state, decode_status,
    decode_heartbeat, encode_joint_state, encode_status, encode_heartbeat,
)
from lfp_baxter.drivers.zenoh_remote.wire.messages.commands import (
    MAX_TRAJECTORY_JOINTS, MAX_TRAJECTORY_POINTS, SEGMENTS, GRIPPER_AFTER_SEGMENT, TRAJECTORY_DTYPE,
    TrajectoryCommand, TrajectoryReply, Reply, Stop, PickPlaceCommand, PickPlaceReply, decode_trajectory,
    decode_trajectory_reply, decode_gripper, decode_stop, decode_reply, decode_trajectory_answer, new_request_id,
    encode_trajectory, encode_trajectory_reply, encode_gripper, encode_stop, encode_reply, decode_pick_place,
    decode_pick_place_reply, decode_pick_place_answer, encode_pick_place, encode_pick_place_reply,
)
from lfp_baxter.drivers.zenoh_remote.wire.messages.results import (
    OUTCOMES, TrajectoryExecutionResult, PickPlaceResult, decode_trajectory_result, encode_trajectory_result,
    decode_pick_place_result, encode_pick_place_result,
)
from lfp_baxter.drivers.zenoh_remote.wire.messages.frames import (
    MAX_IMAGE_SIDE, MAX_CELL_COORDINATE, ENCODINGS, FrameRequest, ResetPuck, EmptySceneRequest, Frame, decode_frame_request,
    decode_frame, decode_reset_puck, decode_empty_scene_request, decode_empty_scene, decode_frame_answer,
    decode_empty_scene_answer, encode_frame_request, encode_frame, encode_reset_puck, encode_empty_scene_request,
    encode_empty_scene,
)

assert not missing_kinds(), f"no parser for {sorted(missing_kinds())}"

__all__ = [  # what ``protocol`` re-exports
    "MAX_STATE_JOINTS", "MAX_TRAJECTORY_JOINTS", "MAX_TRAJECTORY_POINTS", "MAX_IMAGE_SIDE", "MAX_CELL_COORDINATE",
    "MAX_SEQ", "OUTCOMES", "SEGMENTS", "GRIPPER_AFTER_SEGMENT", "STATES", "FAULT_KINDS", "ROBOT_UNSAID", "ENCODINGS", "TRAJECTORY_DTYPE",
    "encode",
    "TrajectoryCommand", "TrajectoryReply", "TrajectoryExecutionResult", "Reply", "Stop", "Status", "Heartbeat",
    "FrameRequest", "ResetPuck", "EmptySceneRequest", "PickPlaceCommand", "PickPlaceReply", "PickPlaceResult", "Frame", "parse",
    "decode_joint_state", "decode_trajectory", "decode_trajectory_reply", "decode_trajectory_result",
    "decode_gripper", "decode_stop", "decode_reply", "decode_frame_request", "decode_frame", "decode_status",
    "decode_heartbeat", "decode_reset_puck", "decode_empty_scene_request", "decode_empty_scene",
    "decode_trajectory_answer", "decode_frame_answer", "decode_empty_scene_answer", "encode_joint_state",
    "new_request_id", "encode_trajectory", "encode_trajectory_reply", "encode_trajectory_result", "encode_gripper",
    "encode_stop", "encode_reply", "encode_frame_request", "encode_frame", "encode_status", "encode_heartbeat",
    "encode_reset_puck", "encode_empty_scene_request", "encode_empty_scene", "decode_pick_place",
    "decode_pick_place_reply", "decode_pick_place_result", "decode_pick_place_answer", "encode_pick_place",
    "encode_pick_place_reply", "encode_pick_place_result",
]
