"""Zenoh wire protocol v2: round trips, every refusal by name, fuzzing, the bridge's safety checks."""

from __future__ import annotations

import ast
import json
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits, plan_through_waypoints
from lfp_baxter.core.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire import safety
from lfp_baxter.drivers.zenoh_remote.wire import fields, framing, messages, protocol
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.keys import KEY_NAMES, Keys, zenoh_config
from lfp_baxter.core.grid import Cell

ROOT = Path(__file__).resolve().parents[3]
DOC = ROOT / "docs" / "zenoh_protocol.md"

from tests.support.arm_limits import LIMITS, NAMES  # noqa: E402
HOME = np.array([0.0, -0.55, 0.0, 1.28, 0.0, 0.26, 0.0])
RID = "0f8fad5b-d9cb-469f-a165-70867728950e"


def frame_bytes(header: dict | str | bytes, body: bytes = b"", magic: bytes = framing.MAGIC) -> bytes:
    """Frame a header by hand (no validation), as a foreign or broken sender might."""
    raw = header if isinstance(header, bytes) else (
        header if isinstance(header, str) else json.dumps(header)).encode()
    return magic + struct.pack(">I", len(raw)) + raw + body


def header_of(data: bytes) -> dict:
    (length,) = struct.unpack(">I", data[4:8])
    return json.loads(data[8:8 + length])


def body_of(data: bytes) -> bytes:
    (length,) = struct.unpack(">I", data[4:8])
    return data[8 + length:]


def with_header(data: bytes, **changes) -> bytes:
    header = header_of(data)
    for key, value in changes.items():
        if value is DELETE:
            header.pop(key, None)
        else:
            header[key] = value
    return frame_bytes(header, body_of(data))


DELETE = object()


def planned(waypoints=None) -> JointTrajectory:
    if waypoints is None:
        waypoints = [HOME, HOME + np.array([0.3, 0.1, -0.2, 0.2, 0.5, -0.1, 0.4])]
    return plan_through_waypoints(waypoints, LIMITS).trajectory


def simple_trajectory(n: int = 5, joints: tuple[str, ...] = ("a", "b")) -> JointTrajectory:
    times = np.linspace(0.0, 0.1 * (n - 1), n)
    positions = np.outer(np.linspace(0, 0.1, n), np.ones(len(joints)))
    return JointTrajectory(joints, times, positions, np.full((n, len(joints)), 0.25),
                           np.zeros((n, len(joints))))


def image(h: int, w: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def joint_state() -> JointState:
    return JointState(NAMES, HOME + 0.01, np.linspace(-0.2, 0.3, 7), 1712345678.125)


def valid_messages() -> dict[str, bytes]:
    """One small valid message of every kind."""
    return {
        "joint_state": messages.encode_joint_state(joint_state()),
        "trajectory": messages.encode_trajectory(RID, simple_trajectory()),
        "trajectory_reply": messages.encode_trajectory_reply(RID, False, "joint right_s0 over its limit"),
        "trajectory_result": messages.encode_trajectory_result(
            messages.TrajectoryExecutionResult(RID, "stopped", "heartbeat lost", NAMES, HOME, 12.0)),
        "gripper": messages.encode_gripper(GripperCommand(0.25)),
        "stop": messages.encode_stop("operator"),
        "reply": messages.encode_reply(True),
        "frame_request": messages.encode_frame_request(),
        "frame": messages.encode_frame(image(3, 4), 5.5),
        "status": messages.encode_status(messages.Status("executing", "trajectory 0f8f", 3.25)),
        "heartbeat": messages.encode_heartbeat(messages.Heartbeat("client-1", 42, 99.5)),
        "reset_puck": messages.encode_reset_puck(Cell(3, 7)),
        "empty_scene_request": messages.encode_empty_scene_request(),
        "empty_scene": messages.encode_empty_scene(EmptyScene(image(2, 3, 1), image(2, 3, 2), 8.0)),
        "pick_place": messages.encode_pick_place(RID, [simple_trajectory(3), simple_trajectory(4), simple_trajectory(2)]),
        "pick_place_reply": messages.encode_pick_place_reply(RID, True),
        "pick_place_result": messages.encode_pick_place_result(
            messages.PickPlaceResult(RID, "stopped", "stop requested", 2, True, NAMES, HOME, 10.0, 12.5)),
    }


def refused(data, decoder=messages.parse, **kwargs) -> str:
    with pytest.raises(ProtocolError) as info:
        decoder(data, **kwargs)
    return str(info.value)


# -- keys ------------------------------------------------------------------------------------------


def test_keys_are_all_under_the_robot_prefix_and_distinct():
    keys = Keys("baxter-1")
    table = keys.as_dict()
    assert set(table) == set(KEY_NAMES)
    assert len(set(table.values())) == len(table)
    assert all(k.startswith("lfp/baxter-1/") for k in table.values())
    assert table == {
        "alive": "lfp/baxter-1/bridge/alive",
        "status": "lfp/baxter-1/bridge/status",
        "joint_states": "lfp/baxter-1/arm/joint_states",
        "camera": "lfp/baxter-1/camera/overhead",
        "trajectory": "lfp/baxter-1/arm/trajectory",
        "trajectory_result": "lfp/baxter-1/arm/trajectory/result",
        "pick_place": "lfp/baxter-1/arm/pick_place",
        "pick_place_result": "lfp/baxter-1/arm/pick_place/result",
        "gripper": "lfp/baxter-1/arm/gripper",
        "stop": "lfp/baxter-1/arm/stop",
        "heartbeat": "lfp/baxter-1/client/heartbeat",
        "sim_reset_puck": "lfp/baxter-1/sim/reset_puck",
        "sim_empty_scene": "lfp/baxter-1/sim/empty_scene",
    }
    assert keys.all == "lfp/baxter-1/**"


@pytest.mark.parametrize("robot_id", ["", "a/b", "*", "**", "x" * 65, "bax ter", "b\u00e4xter", "a\n",
                                      "a$b", None, 7])
def test_invalid_robot_id_is_refused_by_name(robot_id):
    with pytest.raises(ProtocolError) as info:
        Keys(robot_id)
    assert repr(robot_id)[:40] in str(info.value)
    assert "robot id" in str(info.value)


def test_longest_robot_id_is_accepted():
    assert Keys("x" * 64).alive == f"lfp/{'x' * 64}/bridge/alive"


# -- round trips -----------------------------------------------------------------------------------


def test_joint_state_round_trip():
    state = joint_state()
    back = messages.decode_joint_state(messages.encode_joint_state(state))
    assert back.names == state.names and back.stamp == state.stamp
    np.testing.assert_array_equal(back.position, state.position)
    np.testing.assert_array_equal(back.velocity, state.velocity)


def test_planned_trajectory_round_trips_bit_for_bit():
    trajectory = planned()
    assert len(trajectory.times) > 100
    command = messages.decode_trajectory(messages.encode_trajectory(RID, trajectory))
    assert command.id == RID
    back = command.trajectory
    assert back.joint_names == trajectory.joint_names
    for name in ("times", "positions", "velocities", "accelerations"):
        np.testing.assert_array_equal(getattr(back, name), getattr(trajectory, name))


def test_largest_trajectory_round_trips():
    n, names = messages.MAX_TRAJECTORY_POINTS, tuple(f"j{i}" for i in range(messages.MAX_TRAJECTORY_JOINTS))
    trajectory = simple_trajectory(n, names)
    data = messages.encode_trajectory(messages.new_request_id(), trajectory)
    assert len(data) <= framing.max_message_bytes("trajectory")
    np.testing.assert_array_equal(messages.decode_trajectory(data).trajectory.positions, trajectory.positions)


@pytest.mark.parametrize("ok,error", [(True, None), (False, "trajectory starts 0.3 rad away")])
def test_trajectory_reply_round_trip(ok, error):
    assert messages.decode_trajectory_reply(messages.encode_trajectory_reply(RID, ok, error)) == messages.TrajectoryReply(RID, ok, error)


@pytest.mark.parametrize("outcome,error", [("succeeded", None), ("aborted", "tracking error 0.3 rad"),
                                           ("stopped", "stop requested: operator")])
def test_trajectory_result_round_trip(outcome, error):
    result = messages.TrajectoryExecutionResult(RID, outcome, error, NAMES, HOME + 0.123456789, 17.5)
    back = messages.decode_trajectory_result(messages.encode_trajectory_result(result))
    assert (back.id, back.outcome, back.error, back.joint_names, back.stamp) == (RID, outcome, error, NAMES, 17.5)
    np.testing.assert_array_equal(back.final_position, result.final_position)


@pytest.mark.parametrize("position", [0.0, 0.5, 1.0, 0.3333333333333333])
def test_gripper_round_trip(position):
    assert messages.decode_gripper(messages.encode_gripper(GripperCommand(position))) == GripperCommand(position)


def test_stop_reply_and_request_round_trips():
    assert messages.decode_stop(messages.encode_stop("operator pressed stop")) == messages.Stop("operator pressed stop")
    assert messages.decode_stop(messages.encode_stop()) == messages.Stop("")
    assert messages.decode_reply(messages.encode_reply(True)) == messages.Reply(True, None)
    assert messages.decode_reply(messages.encode_reply(False, "gripper timed out")) == messages.Reply(False, "gripper timed out")
    assert messages.decode_frame_request(messages.encode_frame_request()) == messages.FrameRequest()
    assert messages.decode_empty_scene_request(messages.encode_empty_scene_request()) == messages.EmptySceneRequest()


@pytest.mark.parametrize("h,w", [(1, 1), (3, 5), (480, 640)])
def test_frame_round_trip(h, w):
    original = image(h, w)
    frame = messages.decode_frame(messages.encode_frame(original, 1712345678.5))
    assert isinstance(frame, messages.Frame) and frame.stamp == 1712345678.5
    assert frame.image.dtype == np.uint8 and frame.image.shape == (h, w, 3)
    np.testing.assert_array_equal(frame.image, original)
    frame.image[0, 0] = 0  # the decoded image is the caller's to change
    _, stamp = frame  # unpacks as (image, stamp)
    assert stamp == 1712345678.5


def test_frame_of_a_non_contiguous_image_round_trips():
    original = image(6, 8)[::2, ::2]
    np.testing.assert_array_equal(messages.decode_frame(messages.encode_frame(original, 0.0)).image, original)


@pytest.mark.parametrize("state", messages.STATES)
def test_status_round_trip(state):
    status = messages.Status(state, f"detail of {state}", 123.25)
    assert messages.decode_status(messages.encode_status(status)) == status


@pytest.mark.parametrize("kind", messages.FAULT_KINDS)
def test_a_fault_status_says_its_kind_and_an_older_bridges_reads_as_the_operators(kind):
    status = messages.Status("fault", "e-stop pressed", 5.0, fault_kind=kind)
    back = messages.decode_status(messages.encode_status(status))
    assert back == status and back.transient_fault == (kind == "transient")
    older = messages.encode_status(messages.Status("fault", "e-stop pressed", 5.0))  # no field at all
    assert "fault_kind" not in header_of(older)
    assert messages.decode_status(older).fault_kind is None and not messages.decode_status(older).transient_fault
    assert "fault_kind" not in header_of(messages.encode_status(messages.Status("idle", "", 5.0)))


def test_a_status_fault_kind_is_one_of_the_kinds_and_only_with_a_fault():
    data = messages.encode_status(messages.Status("fault", "stale", 5.0, fault_kind="transient"))
    assert "status.fault_kind must be one of transient, operator; got 'soon'" in refused(
        with_header(data, fault_kind="soon"))
    assert "status.fault_kind is sent only with state 'fault', not 'idle'" in refused(
        with_header(data, state="idle"))
    with pytest.raises(ProtocolError, match="only with state 'fault'"):
        messages.encode_status(messages.Status("holding", "", 5.0, fault_kind="operator"))


def test_a_status_names_a_robot_other_than_baxter_and_a_baxter_bridges_is_as_before():
    panda = messages.Status("idle", "", 5.0, robot="panda")
    assert header_of(messages.encode_status(panda))["robot"] == "panda"
    assert messages.decode_status(messages.encode_status(panda)) == panda
    baxter = messages.encode_status(messages.Status("idle", "", 5.0))
    assert set(header_of(baxter)) == {"v", "kind", "state", "detail", "stamp"}  # byte for byte an older bridge's
    assert messages.decode_status(baxter).robot == messages.ROBOT_UNSAID == "baxter"
    assert "status.robot is sent only for a robot other than 'baxter'" in refused(with_header(baxter, robot="baxter"))
    assert "does not match" in refused(with_header(baxter, robot="pan da"))


def test_the_fault_kinds_are_the_hardwares():
    from lfp_baxter.drivers.hardware import FAULT_KINDS

    assert messages.FAULT_KINDS == FAULT_KINDS


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_result_never_carries_a_non_finite_position(bad):
    final = HOME.copy()
    final[2] = bad
    with pytest.raises(ProtocolError, match="final_position contains NaN or infinite values"):
        messages.encode_trajectory_result(messages.TrajectoryExecutionResult(RID, "aborted", "x", NAMES, final, 1.0))
    with pytest.raises(ProtocolError, match="final_position contains NaN or infinite values"):
        messages.encode_pick_place_result(messages.PickPlaceResult(RID, "aborted", "x", 2, True, NAMES, final, 1.0, 2.0))


def test_a_result_whose_position_could_not_be_measured_carries_null_never_for_a_success():
    unmeasured = messages.TrajectoryExecutionResult(RID, "aborted", "the arm's final position could not be measured",
                                                    NAMES, None, 1.0)
    assert messages.decode_trajectory_result(messages.encode_trajectory_result(unmeasured)) == unmeasured
    back = messages.decode_pick_place_result(messages.encode_pick_place_result(
        messages.PickPlaceResult(RID, "stopped", "stop requested", 2, True, NAMES, None, 1.0, 2.0)))
    assert back.final_position is None and back.segment == 2
    data = messages.encode_trajectory_result(messages.TrajectoryExecutionResult(RID, "succeeded", None, NAMES, HOME, 1.0))
    assert ("trajectory_result.final_position is null, but a succeeded command says where the arm ended"
            in refused(with_header(data, final_position=None)))
    assert "pick_place_result.final_position is null, but a succeeded" in refused(
        with_header(valid_messages()["pick_place_result"], outcome="succeeded", error=None, segment=3,
                    closed_on_object=True, final_position=None))


def test_heartbeat_round_trip():
    for heartbeat in (messages.Heartbeat("c", 0, 0.0), messages.Heartbeat("lab_pc-2", messages.MAX_SEQ, 1712345678.1)):
        assert messages.decode_heartbeat(messages.encode_heartbeat(heartbeat)) == heartbeat


@pytest.mark.parametrize("cell", [Cell(0, 0), Cell(14, 8), Cell(-1, 9)])
def test_reset_puck_round_trip(cell):
    assert messages.decode_reset_puck(messages.encode_reset_puck(cell)) == messages.ResetPuck(cell, None)
    arm = np.array([0.1, -0.5, 0.0, 1.2, 0.0, 0.3, -0.1])
    request = messages.decode_reset_puck(messages.encode_reset_puck(cell, arm))
    assert request.cell == cell and np.array_equal(request.arm_position, arm)


def test_empty_scene_round_trip():
    scene = EmptyScene(image(4, 6, 1), image(4, 6, 2), 42.0)
    back = messages.decode_empty_scene(messages.encode_empty_scene(scene))
    assert back.stamp == 42.0
    np.testing.assert_array_equal(back.grid_image, scene.grid_image)
    np.testing.assert_array_equal(back.background, scene.background)


def test_parse_gives_the_typed_object_of_every_kind():
    types = {"joint_state": JointState, "trajectory": messages.TrajectoryCommand, "trajectory_reply": messages.TrajectoryReply,
             "trajectory_result": messages.TrajectoryExecutionResult, "gripper": GripperCommand, "stop": messages.Stop,
             "reply": messages.Reply, "frame_request": messages.FrameRequest, "frame": messages.Frame, "status": messages.Status,
             "heartbeat": messages.Heartbeat, "reset_puck": messages.ResetPuck, "empty_scene_request": messages.EmptySceneRequest,
             "empty_scene": EmptyScene, "pick_place": messages.PickPlaceCommand,
             "pick_place_reply": messages.PickPlaceReply, "pick_place_result": messages.PickPlaceResult}
    samples = valid_messages()
    assert set(samples) == set(framing.KINDS) == set(types)
    for kind, data in samples.items():
        assert isinstance(messages.parse(data), types[kind]), kind
        message = framing.decode(data)
        assert message.kind == kind and "v" not in message.header and "kind" not in message.header
        assert header_of(data)["v"] == framing.PROTOCOL_VERSION == 2


def test_decode_accepts_bytearray_and_memoryview():
    data = valid_messages()["frame"]
    for buffer in (bytearray(data), memoryview(data)):
        np.testing.assert_array_equal(messages.decode_frame(buffer).image, image(3, 4))


def test_generic_encode_and_decode_round_trip():
    data = messages.encode("gripper", {"position": 1})
    assert data[:4] == b"LFP1" and struct.unpack(">I", data[4:8])[0] == len(data) - 8
    assert framing.decode(data) == framing.Message("gripper", {"position": 1}, b"")


def test_query_answers_are_the_message_or_a_failed_reply():
    assert isinstance(messages.decode_frame_answer(valid_messages()["frame"]), messages.Frame)
    assert messages.decode_frame_answer(messages.encode_reply(False, "no frame yet")) == messages.Reply(False, "no frame yet")
    assert isinstance(messages.decode_empty_scene_answer(valid_messages()["empty_scene"]), EmptyScene)
    assert messages.decode_trajectory_answer(valid_messages()["trajectory_reply"]).id == RID
    assert messages.decode_trajectory_answer(messages.encode_reply(False, "not LFP")) == messages.Reply(False, "not LFP")
    assert "must be a 'frame' message when ok, got a 'reply' with ok true" in refused(
        messages.encode_reply(True), messages.decode_frame_answer)
    assert "expected a 'frame' or 'reply'" in refused(valid_messages()["status"], messages.decode_frame_answer)
    assert "expected a 'trajectory_reply' or 'reply'" in refused(valid_messages()["frame"], messages.decode_trajectory_answer)


def test_long_free_text_is_clipped_by_the_typed_encoders():
    reply = messages.decode_reply(messages.encode_reply(False, "x" * 10_000))
    assert len(reply.error) == fields.MAX_TEXT_CHARS and reply.error.endswith("...")


# -- framing refusals ------------------------------------------------------------------------------


def test_refuses_non_bytes():
    assert "must be bytes, got str" in refused("LFP1")


def test_refuses_wrong_magic():
    data = valid_messages()["status"]
    message = refused(b"LFP2" + data[4:])
    assert "wrong magic b'LFP2'" in message and "b'LFP1'" in message


@pytest.mark.parametrize("size", [0, 3, 7])
def test_refuses_truncated_prefix(size):
    assert f"truncated message: {size} bytes" in refused(valid_messages()["status"][:size])


def test_refuses_header_length_beyond_data():
    data = valid_messages()["status"]
    message = refused(data[:-5])
    assert "runs past the end" in message and f"{len(data) - 5}-byte message" in message


def test_refuses_header_length_over_the_limit():
    data = framing.MAGIC + struct.pack(">I", framing.MAX_HEADER_BYTES + 1) + b"{}"
    assert f"header length {framing.MAX_HEADER_BYTES + 1} is over the limit" in refused(data)


def test_refuses_non_utf8_header():
    assert "header is not UTF-8" in refused(frame_bytes(b'{"v":2,"kind":"\xff"}'))


@pytest.mark.parametrize("text", ['{"v":2,', "not json", "", '{"v":2} trailing'])
def test_refuses_non_json_header(text):
    assert "header is not valid JSON" in refused(frame_bytes(text))


@pytest.mark.parametrize("value,shown", [([1, 2], "an array"), (json.dumps("s"), "a string"), (3, "a number"),
                                         (None, "null")])
def test_refuses_non_object_header(value, shown):
    assert f"header must be a JSON object, got {shown}" in refused(frame_bytes(value))


def test_refuses_missing_version():
    assert "no protocol version 'v'" in refused(frame_bytes({"kind": "stop", "reason": ""}))


@pytest.mark.parametrize("version", [3, 0, "2", 2.5, True, None])
def test_refuses_wrong_version_saying_both(version):
    message = refused(frame_bytes({"v": version, "kind": "stop", "reason": ""}))
    assert f"protocol version {version!r} received" in message and "speaks version 2" in message


def test_one_point_zero_is_not_version_2():
    # JSON 2.0 parses to a float: the version is the integer 2.
    assert "protocol version 2.0 received" in refused(frame_bytes('{"v":2.0,"kind":"stop","reason":""}'))


def test_version_1_is_refused_saying_it_is_not_supported_any_more():
    v1_gripper = frame_bytes({"v": 1, "kind": "gripper", "position": 1.0})
    message = refused(v1_gripper)
    assert message.startswith("protocol version 1 received; this side speaks version 2: version 1 is not "
                              "supported any more")
    assert "pick_place" in message
    assert framing.peek_version(v1_gripper) == 1
    assert framing.peek_version(messages.encode_stop("x")) == 2
    for junk in (b"", b"LFP1", b"\x00" * 20, frame_bytes("not json"), frame_bytes({"v": True}), frame_bytes([1])):
        assert framing.peek_version(junk) is None


def test_a_version_1_client_gets_its_refusal_in_version_1():
    """What a version 1 receiver accepts as a failed reply: v 1, kind reply, ok false, a reason."""
    data = framing.refusal_for_version(1, "protocol version 1 received; this side speaks version 2")
    header = header_of(data)
    assert data[:4] == framing.MAGIC and body_of(data) == b""
    assert header == {"v": 1, "kind": "reply", "ok": False,
                      "error": "protocol version 1 received; this side speaks version 2"}
    assert "speaks version 2" in refused(data)  # and a version 2 receiver refuses it
    with pytest.raises(ValueError, match="no framing known for protocol version 3"):
        framing.refusal_for_version(3, "x")


def test_refuses_missing_and_unknown_kind():
    assert "no message 'kind'" in refused(frame_bytes({"v": 2}))
    message = refused(frame_bytes({"v": 2, "kind": "teleport"}))
    assert "unknown message kind 'teleport'" in message and "joint_state" in message
    assert "unknown message kind 3" in refused(frame_bytes({"v": 2, "kind": 3}))


def test_refuses_wrong_kind_for_the_decoder():
    message = refused(valid_messages()["frame"], messages.decode_trajectory)
    assert message == "expected a 'trajectory' message, got a 'frame' message"


def test_refuses_a_body_on_a_kind_without_one():
    data = valid_messages()["status"] + b"xyz"
    assert "a 'status' message has no body, but 3 bytes follow" in refused(data)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_refuses_json_nan_literals(literal):
    text = f'{{"v":2,"kind":"status","state":"idle","detail":"","stamp":{literal}}}'
    assert f"header contains {literal}: numbers must be finite" in refused(frame_bytes(text))


@pytest.mark.parametrize("number", ["1e999", "-1e400"])
def test_refuses_numbers_that_overflow_a_double(number):
    text = f'{{"v":2,"kind":"gripper","position":{number}}}'
    assert f"the number '{number}', which is not finite" in refused(frame_bytes(text))


def test_refuses_huge_integers():
    text = '{"v":2,"kind":"heartbeat","client_id":"c","seq":' + "9" * 5000 + ',"stamp":0}'
    assert "an integer of 5000 digits" in refused(frame_bytes(text))


def test_refuses_duplicate_fields():
    text = '{"v":2,"kind":"gripper","position":0,"position":1}'
    assert "the field 'position' twice" in refused(frame_bytes(text))


def test_refuses_deeply_nested_json():
    text = '{"v":2,"kind":"stop","reason":' + "[" * 100_000 + "]" * 100_000 + "}"
    assert "nested too deeply" in refused(frame_bytes(text))


def test_refuses_oversized_messages_per_kind():
    status = valid_messages()["status"]
    padded = status + b" " * (framing.DEFAULT_MAX_BYTES)  # a body on a status would be refused later anyway
    message = refused(padded)
    assert f"status message of {len(padded)} bytes is over the limit of {framing.DEFAULT_MAX_BYTES} bytes" in message
    assert f"over the limit of {framing.DEFAULT_MAX_BYTES}" in refused(padded, messages.decode_status)
    frame = valid_messages()["frame"]
    assert f"message of {len(frame)} bytes is over the limit of 40 bytes" in refused(frame, messages.decode_frame,
                                                                                      max_bytes=40)
    assert framing.max_message_bytes("frame") == 64 * framing.MiB and framing.max_message_bytes("status") == 4 * framing.MiB


# -- field refusals --------------------------------------------------------------------------------


def test_refuses_missing_and_unknown_fields():
    data = valid_messages()["joint_state"]
    assert "joint_state header is missing the field 'stamp'" in refused(with_header(data, stamp=DELETE))
    message = refused(with_header(data, effort=[0.0] * 7))
    assert "joint_state header has unknown field(s) 'effort'" in message


@pytest.mark.parametrize("field,value,expected", [
    ("stamp", "now", "joint_state.stamp must be a number, got a string 'now'"),
    ("stamp", True, "joint_state.stamp must be a number, got a boolean True"),
    ("stamp", None, "joint_state.stamp must be a number, got null"),
    ("stamp", -1.0, "joint_state.stamp = -1.0 is below 0.0"),
    ("names", "right_s0", "joint_state.names must be an array of joint names, got a string"),
    ("names", [], "joint_state.names has 0 names; 1 to 64 are allowed"),
    ("position", [0.0] * 6, "joint_state.position has 6 values but names has 7"),
    ("velocity", [0.0] * 8, "joint_state.velocity has 8 values but names has 7"),
    ("position", [0.0] * 6 + ["x"], "joint_state.position[6] must be a number, got a string 'x'"),
    ("position", {"a": 1}, "joint_state.position must be an array of numbers, got an object"),
])
def test_joint_state_field_refusals(field, value, expected):
    assert expected in refused(with_header(valid_messages()["joint_state"], **{field: value}), messages.decode_joint_state)


def test_joint_state_refuses_duplicate_and_odd_names():
    data = valid_messages()["joint_state"]
    names = list(NAMES)
    assert "names joint(s) right_s0 more than once" in refused(with_header(data, names=names[:6] + ["right_s0"]))
    assert "joint_state.names[6] = 'bad name' does not match" in refused(
        with_header(data, names=names[:6] + ["bad name"]))
    assert "joint_state.names[0] must be a string, got a number" in refused(with_header(data, names=[1] + names[1:]))


def trajectory_message(trajectory=None, request_id=RID) -> bytes:
    return messages.encode_trajectory(request_id, trajectory if trajectory is not None else simple_trajectory())


def test_trajectory_refusals_of_the_header():
    data = trajectory_message()
    cases = {
        "trajectory.points = 0 is outside [1, 20000]": with_header(data, points=0),
        "trajectory.points = 20001 is outside [1, 20000]": with_header(data, points=20_001),
        "trajectory.points must be an integer, got a number 5.0": with_header(data, points=5.0),
        "trajectory.joint_names has 17 names; 1 to 16 are allowed": with_header(
            data, joint_names=[f"j{i}" for i in range(17)]),
        "trajectory.id = 'a/b' does not match": with_header(data, id="a/b"),
        f"trajectory.id = '{'x' * 56}... (65 characters) does not match": with_header(data, id="x" * 65),
        "trajectory.id must be a string, got a number": with_header(data, id=7),
        "trajectory header is missing the field 'id'": with_header(data, id=DELETE),
    }
    for expected, message in cases.items():
        assert expected in refused(message, messages.decode_trajectory)


def test_trajectory_refuses_a_body_of_the_wrong_length():
    data = trajectory_message()
    message = refused(data[:-8], messages.decode_trajectory)
    size = len(body_of(data))
    assert f"trajectory body is {size - 8} bytes; 5 points of 2 joints take {size}" in message
    assert "5 points of 3 joints" in refused(with_header(data, joint_names=["a", "b", "c"]), messages.decode_trajectory)


def trajectory_with_body_value(index: int, value: float) -> bytes:
    data = trajectory_message()
    values = np.frombuffer(body_of(data), dtype="<f8").copy()
    values[index] = value
    return frame_bytes(header_of(data), values.tobytes())


@pytest.mark.parametrize("index,value,expected", [
    (3, np.nan, "trajectory times[3] is nan, not a finite number"),
    (5 + 2 * 1 + 1, np.inf, "trajectory positions[1, 1] is inf, not a finite number"),
    (5 + 10 + 0, -np.inf, "trajectory velocities[0, 0] is -inf"),
    (5 + 20 + 9, np.nan, "trajectory accelerations[4, 1] is nan"),
    (0, 0.5, "trajectory times must start at 0, got times[0] = 0.5"),
    (2, 0.1, "times must increase strictly: times[2] = 0.1 follows times[1] = 0.1"),
    (4, 0.05, "times must increase strictly: times[4] = 0.05 follows times[3] = 0.3"),
])
def test_trajectory_refuses_bad_values_in_its_body(index, value, expected):
    assert expected in refused(trajectory_with_body_value(index, value), messages.decode_trajectory)


def test_frame_refusals():
    data = valid_messages()["frame"]
    assert "frame body is 35 bytes; a 3 x 4 rgb8 image takes 36" in refused(data[:-1], messages.decode_frame)
    assert "frame body is 36 bytes; a 3 x 5 rgb8 image takes 45" in refused(with_header(data, width=5))
    assert "frame.height = 0 is outside [1, 4096]" in refused(with_header(data, height=0))
    assert "frame.width = 4097 is outside [1, 4096]" in refused(with_header(data, width=4097))
    assert "frame.encoding must be one of rgb8; got 'bgr8'" in refused(with_header(data, encoding="bgr8"))
    assert "frame.height must be an integer, got a number 3.0" in refused(with_header(data, height=3.0))


def test_empty_scene_refuses_a_single_image():
    data = valid_messages()["empty_scene"]
    half = body_of(data)[:18]
    message = refused(frame_bytes(header_of(data), half), messages.decode_empty_scene)
    assert "empty_scene body is 18 bytes; 2 2 x 3 rgb8 images take 36" in message


@pytest.mark.parametrize("kind,changes,expected", [
    ("gripper", {"position": 1.5}, "gripper.position = 1.5 is above 1.0"),
    ("gripper", {"position": -0.1}, "gripper.position = -0.1 is below 0.0"),
    ("gripper", {"position": "open"}, "gripper.position must be a number, got a string 'open'"),
    ("reply", {"ok": True, "error": "x"}, "reply.error must be null when the outcome is good, got 'x'"),
    ("reply", {"ok": False, "error": None}, "reply.error is null, but a failure must say why"),
    ("reply", {"ok": False, "error": ""}, "reply.error is empty, but a failure must say why"),
    ("reply", {"ok": 1}, "reply.ok must be true or false, got a number 1"),
    ("trajectory_reply", {"ok": True}, "trajectory_reply.error must be null when the outcome is good"),
    ("trajectory_reply", {"id": ""}, "trajectory_reply.id = '' does not match"),
    ("trajectory_result", {"outcome": "exploded"},
     "trajectory_result.outcome must be one of succeeded, aborted, stopped; got 'exploded'"),
    ("trajectory_result", {"outcome": "succeeded"}, "trajectory_result.error must be null when the outcome is good"),
    ("trajectory_result", {"final_position": [0.0]},
     "trajectory_result.final_position has 1 values but joint_names has 7"),
    ("status", {"state": "sleeping"}, "status.state must be one of idle, executing, holding, fault; got 'sleeping'"),
    ("status", {"detail": None}, "status.detail must be a string, got null"),
    ("status", {"detail": "d" * 5000}, "status.detail has 5000 characters, over the limit of 4096"),
    ("heartbeat", {"seq": -1}, "heartbeat.seq = -1 is outside [0, 9007199254740991]"),
    ("heartbeat", {"seq": 1.5}, "heartbeat.seq must be an integer, got a number 1.5"),
    ("heartbeat", {"client_id": "a b"}, "heartbeat.client_id = 'a b' does not match"),
    ("reset_puck", {"cell": [1]}, "reset_puck.cell must be an array [x, y], got an array [1]"),
    ("reset_puck", {"cell": [1.5, 2]}, "reset_puck.cell[0] must be an integer, got a number 1.5"),
    ("reset_puck", {"cell": [True, 2]}, "reset_puck.cell[0] must be an integer, got a boolean True"),
    ("reset_puck", {"cell": [0, 10**6]}, "reset_puck.cell[1] = 1000000 is outside [-10000, 10000]"),
    ("reset_puck", {"arm_position": [0.1, "x"]}, "reset_puck.arm_position[1] must be a number"),
    ("reset_puck", {"arm_position": 3}, "reset_puck.arm_position must be null or an array of 1 to 16 numbers"),
    ("stop", {"reason": 5}, "stop.reason must be a string, got a number 5"),
    ("frame_request", {"age": 1}, "frame_request header has unknown field(s) 'age'"),
    ("empty_scene_request", {"x": 1}, "empty_scene_request header has unknown field(s) 'x'"),
])
def test_field_refusals_of_every_kind(kind, changes, expected):
    assert expected in refused(with_header(valid_messages()[kind], **changes))


def test_encode_refuses_what_the_receiver_would():
    with pytest.raises(ProtocolError, match="cannot be sent as JSON"):
        messages.encode("gripper", {"position": float("nan")})
    with pytest.raises(ProtocolError, match="cannot be sent as JSON"):
        messages.encode("heartbeat", {"client_id": "c", "seq": np.int64(3), "stamp": 0.0})
    with pytest.raises(ProtocolError, match="must not contain 'v'"):
        messages.encode("stop", {"v": 2, "reason": ""})
    with pytest.raises(ProtocolError, match="unknown message kind 'move'"):
        messages.encode("move", {})
    with pytest.raises(ProtocolError, match="gripper.position = 2.0 is above 1.0"):
        messages.encode("gripper", {"position": 2.0})
    with pytest.raises(ProtocolError, match="joint_state.stamp = -1.0 is below 0.0"):
        messages.encode_joint_state(JointState(("a",), [0.0], [0.0], -1.0))
    with pytest.raises(ProtocolError, match="trajectory.id = 'no/slash' does not match"):
        messages.encode_trajectory("no/slash", simple_trajectory())
    with pytest.raises(ProtocolError, match="expected a JointTrajectory, got dict"):
        messages.encode_trajectory(RID, {})
    with pytest.raises(ProtocolError, match=r"frame image must be H x W x 3 uint8, got \(2, 2\) float64"):
        messages.encode_frame(np.zeros((2, 2)), 0.0)
    with pytest.raises(ProtocolError, match="status.state must be one of"):
        messages.encode_status(messages.Status("napping", "", 0.0))


# -- fuzzing ---------------------------------------------------------------------------------------


def _decode_or_protocol_error(data: bytes, failures: list) -> bool:
    try:
        messages.parse(data)
        return True
    except ProtocolError:
        return False
    except Exception as error:  # noqa: BLE001 - any other exception is the failure under test
        failures.append((data[:200], repr(error)))
        return False


_WEIRD_VALUES = [None, True, False, "x", "", [], {}, -1, 0, 1, 1.5, -0.0, 1e308, 10**25, [1, "a"],
                 [[1.0]], {"a": [None]}, "x" * 5000, 2**63, -(2**63), [0.1] * 3]
_RAW_WEIRD = ["NaN", "Infinity", "-Infinity", "1e999", "9" * 40, '"\\ud800"', "[" * 50 + "]" * 50]


def _mutate_header(rng, data: bytes) -> bytes:
    header = header_of(data)
    body = body_of(data)
    key = list(header)[int(rng.integers(len(header)))]
    choice = int(rng.integers(6))
    if choice == 0:  # a value of the wrong type, or huge
        header[key] = _WEIRD_VALUES[int(rng.integers(len(_WEIRD_VALUES)))]
    elif choice == 1:  # an element of a list changed
        if isinstance(header[key], list) and header[key]:
            i = int(rng.integers(len(header[key])))
            header[key][i] = _WEIRD_VALUES[int(rng.integers(len(_WEIRD_VALUES)))]
        else:
            del header[key]
    elif choice == 2:  # a NaN literal or another raw token JSON-dumps cannot make
        raw = _RAW_WEIRD[int(rng.integers(len(_RAW_WEIRD)))]
        text = json.dumps({**header, key: "__RAW__"}).replace('"__RAW__"', raw)
        return frame_bytes(text, body)
    elif choice == 3:
        header[f"extra{int(rng.integers(3))}"] = 1
    elif choice == 4:
        header["kind"] = framing.KINDS[int(rng.integers(len(framing.KINDS)))]
    else:
        header["v"] = int(rng.integers(-1, 4))
    return frame_bytes(header, body)


def _mutate_bytes(rng, data: bytes) -> bytes:
    buffer = bytearray(data)
    choice = int(rng.integers(5))
    if choice == 0:  # flip bytes
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(buffer)))
            buffer[i] ^= 1 << int(rng.integers(8))
        return bytes(buffer)
    if choice == 1:  # truncate
        return bytes(buffer[: int(rng.integers(len(buffer)))])
    if choice == 2:  # insert random bytes
        i = int(rng.integers(len(buffer) + 1))
        return bytes(buffer[:i]) + rng.bytes(int(rng.integers(1, 9))) + bytes(buffer[i:])
    if choice == 3:  # a wrong header length
        buffer[4:8] = struct.pack(">I", int(rng.integers(0, len(buffer) + 16)))
        return bytes(buffer)
    return bytes(buffer) + rng.bytes(int(rng.integers(1, 64)))  # trailing bytes


def test_fuzz_random_and_mutated_messages_only_raise_protocol_error():
    rng = np.random.default_rng(20240611)
    failures: list = []
    start = time.perf_counter()
    decoded = 0
    for i in range(10_000):
        size = int(rng.integers(0, 160))
        data = rng.bytes(size)
        if i % 2:  # past the magic, so the rest of the decoder is exercised too
            data = framing.MAGIC + struct.pack(">I", int(rng.integers(0, size + 4))) + data
        decoded += _decode_or_protocol_error(data, failures)
    originals = list(valid_messages().values())
    for i in range(10_000):
        data = originals[i % len(originals)]
        mutated = _mutate_header(rng, data) if rng.random() < 0.5 else _mutate_bytes(rng, data)
        decoded += _decode_or_protocol_error(mutated, failures)
    elapsed = time.perf_counter() - start
    assert failures == [], failures[:5]
    assert 0 < decoded < 20_000  # some mutations stay valid (e.g. flipped pixel bytes), most do not
    assert elapsed < 10.0, f"fuzzing took {elapsed:.1f} s"


# -- pick_place (one message per action, version 2) ----------------------------------------------

A = HOME + np.array([0.3, 0.1, -0.2, 0.2, 0.5, -0.1, 0.4])
B = HOME + np.array([-0.2, 0.15, 0.1, -0.1, 0.0, 0.2, -0.3])


def pick_place_segments() -> tuple[JointTrajectory, JointTrajectory, JointTrajectory]:
    """Three rest-to-rest segments, each starting where the one before ends (as PickPlacePlan's)."""
    return planned([HOME, A]), planned([A, B]), planned([B, HOME])


def test_pick_place_round_trips_bit_for_bit():
    segments = pick_place_segments()
    data = messages.encode_pick_place(RID, segments)
    assert header_of(data)["points"] == [len(s.times) for s in segments]
    command = messages.decode_pick_place(data)
    assert command.id == RID and len(command.segments) == 3
    for sent, back in zip(segments, command.segments):
        for name in ("times", "positions", "velocities", "accelerations"):
            np.testing.assert_array_equal(getattr(back, name), getattr(sent, name))


@pytest.mark.parametrize("outcome,error,segment,closed", [
    ("succeeded", None, 3, True), ("succeeded", None, 3, False), ("stopped", "heartbeat lost", 1, None),
    ("aborted", "gripper: no reply", 2, True)])
def test_pick_place_result_round_trip(outcome, error, segment, closed):
    result = messages.PickPlaceResult(RID, outcome, error, segment, closed, NAMES, HOME + 0.5, 3.25, 6.5)
    back = messages.decode_pick_place_result(messages.encode_pick_place_result(result))
    assert (back.id, back.outcome, back.error, back.segment, back.closed_on_object, back.joint_names) == (
        RID, outcome, error, segment, closed, NAMES)
    assert (back.started, back.stamp, back.duration) == (3.25, 6.5, 3.25)
    np.testing.assert_array_equal(back.final_position, result.final_position)
    accepted = messages.decode_pick_place_answer(messages.encode_pick_place_reply(RID, True))
    assert accepted == messages.PickPlaceReply(RID, True, None)
    assert messages.decode_pick_place_answer(messages.encode_reply(False, "not LFP")) == messages.Reply(False, "not LFP")


def test_pick_place_refusals_name_the_field_and_the_segment():
    data = valid_messages()["pick_place"]
    assert "pick_place.points must be an array of 3 point counts (one per segment), got an array [3, 4]" in refused(
        with_header(data, points=[3, 4]))
    assert "pick_place.points[1] = 0 is outside [1, 20000]" in refused(with_header(data, points=[3, 0, 2]))
    assert "pick_place.points[2] must be an integer, got a number 2.0" in refused(with_header(data, points=[3, 4, 2.0]))
    size = len(body_of(data))
    assert (f"pick_place body is {size - 8} bytes; segments of 3, 4, 2 points of 2 joints take {size}"
            in refused(data[:-8]))
    values = np.frombuffer(body_of(data), dtype="<f8").copy()
    values[3 * 7 + 4 + 1] = np.nan  # segment 2 (after 3 points of 7 values), positions[0, 1]
    assert "pick_place segment 2 positions[0, 1] is nan, not a finite number" in refused(
        frame_bytes(header_of(data), values.tobytes()))
    values = np.frombuffer(body_of(data), dtype="<f8").copy()
    values[3 * 7 + 4 * 7] = 0.5  # segment 3's first time
    assert "pick_place segment 3 times must start at 0" in refused(frame_bytes(header_of(data), values.tobytes()))
    with pytest.raises(ProtocolError, match="a pick_place has 3 segments"):
        messages.encode_pick_place(RID, pick_place_segments()[:2])
    other = simple_trajectory(3, ("a", "c"))
    with pytest.raises(ProtocolError, match="same joints in the same order"):
        messages.encode_pick_place(RID, [simple_trajectory(3), other, simple_trajectory(3)])


@pytest.mark.parametrize("changes,expected", [
    ({"outcome": "succeeded", "error": None}, "a succeeded pick_place ran all 3 segments"),
    ({"outcome": "succeeded", "error": None, "segment": 3, "closed_on_object": None},
     "closed_on_object = None"),
    ({"segment": 0}, "pick_place_result.segment = 0 is outside [1, 3]"),
    ({"closed_on_object": 1}, "pick_place_result.closed_on_object must be true or false, got a number 1"),
    ({"stamp": 9.0}, "pick_place_result.stamp = 9.0 is before started = 10.0"),
    ({"outcome": "stopped", "error": None}, "pick_place_result.error is null, but a failure must say why"),
])
def test_pick_place_result_refusals(changes, expected):
    assert expected in refused(with_header(valid_messages()["pick_place_result"], **changes))


def pick_place_refusal(segments, current=HOME, tolerance=0.02) -> str:
    with pytest.raises(CommandRefused) as info:
        safety.check_pick_place_command(segments, LIMITS, current, tolerance)
    return str(info.value)


def test_a_pick_place_plan_passes_the_check_and_after_the_wire():
    segments = pick_place_segments()
    safety.check_pick_place_command(segments, LIMITS, HOME + 0.01, 0.02)
    received = messages.decode_pick_place(messages.encode_pick_place(RID, segments)).segments
    safety.check_pick_place_command(received, LIMITS, HOME, 0.02)


def test_pick_place_check_refuses_discontinuous_segments_by_name():
    to_grasp, carry, retract = pick_place_segments()
    shifted = modified(carry, positions=carry.positions + np.eye(7)[2] * 0.001)
    message = pick_place_refusal((to_grasp, shifted, retract))
    assert message.startswith("discontinuous pick-and-place: segment 2 (carry) starts 0.001 rad from where "
                              "segment 1 (to the grasp) ends, on joint right_e0")
    message = pick_place_refusal((to_grasp, carry, retract), current=HOME + np.eye(7)[0] * 0.2)
    assert message.startswith("segment 1 (to the grasp): discontinuous command: trajectory starts 0.2000 rad")


def test_pick_place_check_refuses_a_segment_out_of_limits_and_motion_at_a_gripper_event():
    to_grasp, carry, retract = pick_place_segments()
    positions = retract.positions.copy()
    positions[20, 3] = 2.7  # right_e1 upper limit 2.618
    message = pick_place_refusal((to_grasp, carry, modified(retract, positions=positions)))
    assert message.startswith("segment 3 (retract): trajectory point 20")
    assert "joint right_e1 = 2.7 rad is outside its limits" in message
    velocities = to_grasp.velocities.copy()
    velocities[-1, 4] = 0.01
    message = pick_place_refusal((modified(to_grasp, velocities=velocities), carry, retract))
    assert message == ("segment 1 (to the grasp) ends with joint right_w0 moving at 0.01 rad/s: the gripper acts "
                       "after it, with the arm at rest")
    assert "a pick-and-place has 3 segments, got 2" in pick_place_refusal((to_grasp, carry))


# -- the bridge's safety check ---------------------------------------------------------------------


def refusal(trajectory, current=None, tolerance=0.02, **kwargs) -> str:
    current = trajectory.positions[0] if current is None else current
    with pytest.raises(CommandRefused) as info:
        safety.check_trajectory_command(trajectory, LIMITS, current, tolerance, **kwargs)
    return str(info.value)


def modified(trajectory: JointTrajectory, **arrays) -> JointTrajectory:
    values = {name: getattr(trajectory, name).copy() for name in ("times", "positions", "velocities", "accelerations")}
    values.update(arrays)
    return JointTrajectory(trajectory.joint_names, **values)


def test_a_planned_trajectory_passes_the_check_and_after_the_wire():
    trajectory = planned()
    safety.check_trajectory_command(trajectory, LIMITS, HOME + 0.01, 0.02)
    received = messages.decode_trajectory(messages.encode_trajectory(RID, trajectory)).trajectory
    safety.check_trajectory_command(received, LIMITS, HOME, 0.02)


def test_refusal_is_a_command_refused_error():
    assert issubclass(CommandRefused, CommandRefusedError) and issubclass(CommandRefused, ValueError)
    assert issubclass(ProtocolError, ValueError)


def test_refuses_other_joints_or_order():
    trajectory = planned()
    swapped = JointTrajectory(NAMES[::-1], trajectory.times, trajectory.positions, trajectory.velocities,
                              trajectory.accelerations)
    message = refusal(swapped)
    assert "trajectory joints ['right_w2'" in message and "are not the arm's joints ['right_s0'" in message
    with pytest.raises(CommandRefused, match="expected a JointTrajectory, got dict"):
        safety.check_trajectory_command({}, LIMITS, HOME, 0.02)


def test_refuses_a_single_point_and_an_overlong_trajectory():
    single = JointTrajectory(NAMES, [0.0], HOME[None], np.zeros((1, 7)), np.zeros((1, 7)))
    assert "single point (duration 0 s)" in refusal(single)
    slow = JointTrajectory(NAMES, [0.0, 121.0], np.stack([HOME, HOME]), np.zeros((2, 7)), np.zeros((2, 7)))
    assert "trajectory lasts 121.000 s, longer than the 120 s allowed" in refusal(slow)
    safety.check_trajectory_command(slow, LIMITS, HOME, 0.02, max_duration_s=200.0)


def test_refuses_a_point_outside_the_position_limits():
    trajectory = planned()
    positions = trajectory.positions.copy()
    positions[40, 3] = 2.7  # right_e1 upper limit 2.618
    message = refusal(modified(trajectory, positions=positions))
    expected = f"trajectory point 40 (t = {trajectory.times[40]:.4f} s): joint right_e1 = 2.7 rad is outside its limits"
    assert expected in message


def test_refuses_given_velocities_over_the_limit_with_five_percent_slack():
    trajectory = planned()
    velocities = trajectory.velocities.copy()
    velocities[10, 4] = 4.0 * 1.04  # right_w0: 4 rad/s, within the slack
    safety.check_trajectory_command(modified(trajectory, velocities=velocities), LIMITS, trajectory.positions[0], 0.02)
    velocities[10, 4] = -4.0 * 1.06
    message = refusal(modified(trajectory, velocities=velocities))
    assert "velocity of joint right_w0 is -4.24 rad/s at t = " in message
    assert "over the 4.2 rad/s allowed (its limit 4 rad/s + 5%)" in message


def test_refuses_finite_difference_velocities_over_the_limit():
    # Given velocities all zero, but the points jump: 0.1 rad in 0.05 s is 2 rad/s on right_s0 (1.5).
    times = np.array([0.0, 0.05, 0.10])
    positions = np.stack([HOME, HOME + np.eye(7)[0] * 0.1, HOME + np.eye(7)[0] * 0.1])
    jumpy = JointTrajectory(NAMES, times, positions, np.zeros((3, 7)), np.zeros((3, 7)))
    message = refusal(jumpy)
    assert "finite-difference velocity of joint right_s0 is 2 rad/s between t = 0.0000 and 0.0500 s" in message
    gentle = JointTrajectory(NAMES, times * 1.4, positions, np.zeros((3, 7)), np.zeros((3, 7)))  # 1.43 rad/s
    safety.check_trajectory_command(gentle, LIMITS, HOME, 0.02)


def test_refuses_non_finite_accelerations():
    trajectory = planned()
    accelerations = trajectory.accelerations.copy()
    accelerations[5, 2] = np.nan
    broken = modified(trajectory)
    object.__setattr__(broken, "accelerations", accelerations)  # JointTrajectory itself would refuse it
    assert f"acceleration of joint right_e0 at t = {trajectory.times[5]:.4f} s is nan" in refusal(broken)


def test_refuses_a_discontinuous_start():
    trajectory = planned()
    current = trajectory.positions[0].copy()
    current[5] += 0.019
    safety.check_trajectory_command(trajectory, LIMITS, current, 0.02)
    current[5] += 0.2
    message = refusal(trajectory, current=current)
    assert "discontinuous command: trajectory starts 0.2190 rad from the current position of joint right_w1" in message
    assert "at most 0.02 rad allowed" in message


@pytest.mark.parametrize("current,expected", [
    (np.zeros(6), "current position must be 7 finite values"),
    ([np.nan] * 7, "current position must be 7 finite values"),
    ("home", "current position 'home' is not numbers"),
])
def test_refuses_when_the_current_position_is_unusable(current, expected):
    assert expected in refusal(planned(), current=current)


def test_check_rejects_bad_tolerances_as_programming_errors():
    with pytest.raises(ValueError, match="start_tolerance_rad"):
        safety.check_trajectory_command(planned(), LIMITS, HOME, float("nan"))


# -- purity, configuration and documentation -------------------------------------------------------


PURE_MODULES = ("errors", "fields", "framing", "keys", "messages", "safety", "protocol")


def test_protocol_modules_import_only_numpy_stdlib_and_plain_types():
    """What a bridge vendors: the protocol's modules, numpy and four plain-data modules."""
    modules, own = set(), {"lfp_baxter.drivers.zenoh_remote.wire"}
    for name in PURE_MODULES:
        here = ROOT / "drivers" / "zenoh_remote" / "wire"
        files = sorted((here / name).glob("*.py")) if (here / name).is_dir() else [here / f"{name}.py"]
        assert files, name
        for path in files:  # a package: every module of it
            own.add(f"lfp_baxter.drivers.zenoh_remote.wire.{name}" + ("" if path.stem in (name, "__init__") else f".{path.stem}"))
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    modules.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    modules.add(node.module)
    third_party = {name for name in modules - own if name.split(".")[0] not in sys.stdlib_module_names}
    # lfp_baxter.drivers.grid_arm.motion.joint_planning appears only under TYPE_CHECKING (it imports ruckig).
    assert third_party == {"numpy", "lfp_baxter.core.errors", "lfp_baxter.core.types", "lfp_baxter.core.grid",
                           "lfp_baxter.core.driver_spec", "lfp_baxter.drivers.grid_arm.motion.joint_planning"}
    code = ("import sys, lfp_baxter.drivers.zenoh_remote.wire.protocol\n"
            "heavy = ('zenoh', 'torch', 'ruckig', 'mujoco', 'mink', 'pinocchio')\n"
            "print(','.join(m for m in heavy if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert result.stdout.strip() == ""


def test_the_protocol_facade_is_the_concept_modules():
    """``protocol`` re-exports: the same objects as the modules that define them."""
    assert protocol.encode_frame is messages.encode_frame and protocol.decode is framing.decode
    assert protocol.Keys is Keys and protocol.check_trajectory_command is safety.check_trajectory_command
    assert protocol.ProtocolError is ProtocolError and protocol.MAX_TEXT_CHARS == fields.MAX_TEXT_CHARS
    for name in messages.__all__:
        assert getattr(protocol, name) is getattr(messages, name), name


def test_default_zenoh_config_is_loopback_peer_without_scouting():
    bridge, client = zenoh_config("bridge", 7447), zenoh_config("client", 7447)
    assert bridge["mode"] == client["mode"] == "peer"
    assert bridge["listen"]["endpoints"] == client["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
    assert bridge["connect"]["endpoints"] == client["listen"]["endpoints"] == []
    for config in (bridge, client):
        assert config["scouting"] == {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    with pytest.raises(ValueError):
        zenoh_config("router", 7447)
    zenoh = pytest.importorskip("zenoh")
    for config in (bridge, client):
        zenoh.Config.from_json5(json.dumps(config))


def _doc_json5_blocks() -> list[str]:
    return re.findall(r"```json5\n(.*?)```", DOC.read_text(), flags=re.DOTALL)


def test_doc_names_every_key_and_kind():
    text = DOC.read_text()
    for name, key in Keys("ROBOT").as_dict().items():
        assert f"`{key.replace('lfp/ROBOT/', 'lfp/<id>/')}`" in text, name
    for kind in framing.KINDS:
        assert f"`{kind}`" in text, kind
    assert f"In the reference implementation: `PROTOCOL_VERSION = {framing.PROTOCOL_VERSION}`." in text
    assert f"always with `\"v\": {framing.PROTOCOL_VERSION}`" in text


def test_doc_zenoh_configs_are_accepted_by_zenoh():
    zenoh = pytest.importorskip("zenoh")
    blocks = _doc_json5_blocks()
    assert len(blocks) >= 3  # default bridge, default client, TLS + access control
    for block in blocks:
        zenoh.Config.from_json5(block.replace("PORT", "7447"))  # unknown keys would be refused
    text = "\n".join(blocks)
    for key in ("root_ca_certificate", "listen_certificate", "listen_private_key", "enable_mtls",
                "access_control", "rules", "subjects", "policies", "lfp/baxter/**"):
        assert key in text
