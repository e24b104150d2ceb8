import json
import math

import pytest

from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.drivers.so101.calibration import (CALIBRATION_VERSION, ArmCalibration, CalibrationFileError,
                                                  JointCalibration, read_calibration, write_calibration)

TICK = 2 * math.pi / 4096


@pytest.fixture
def calibration():
    return ArmCalibration((JointCalibration("shoulder_pan", 1, 2048.0, 1, 1000, 3000),
                           JointCalibration("elbow_flex", 3, 1500.5, -1, 200, 3900),
                           JointCalibration("gripper", 6, 2000.0, 1, 2000, 3400)))


def test_radians_to_ticks_and_back_is_within_a_tick_over_each_range(calibration):
    for joint in calibration.joints:
        low, high = joint.range_radians
        for k in range(101):
            angle = low + (high - low) * k / 100
            assert abs(joint.to_radians(joint.to_ticks(angle)) - angle) <= TICK / 2 + 1e-12


def test_the_offset_is_the_zero_and_the_direction_the_sign(calibration):
    pan, elbow = calibration.joint("shoulder_pan"), calibration.joint("elbow_flex")
    assert pan.to_ticks(0.0) == 2048 and pan.to_ticks(math.pi / 4) == 2048 + 512
    assert elbow.to_ticks(0.0) in (1500, 1501) and elbow.to_ticks(math.pi / 2) == round(1500.5 - 1024)
    assert elbow.to_radians(1500.5 - 512) == pytest.approx(math.pi / 4)
    assert elbow.range_radians == pytest.approx(((1500.5 - 3900) * TICK, (1500.5 - 200) * TICK))


def test_the_gripper_is_a_jaw_angle_from_closed(calibration):
    gripper = calibration.joint("gripper")
    assert gripper.to_radians(2000) == 0.0 and gripper.range_radians == pytest.approx((0.0, 1400 * TICK))
    with pytest.raises(CommandRefusedError, match="gripper: -0.1 rad is outside"):
        gripper.to_ticks(-0.1)


def test_a_goal_outside_the_range_refuses_the_whole_command(calibration):
    with pytest.raises(CommandRefusedError, match="shoulder_pan: 2.0 rad is outside its calibrated range"):
        calibration.to_ticks({"elbow_flex": 0.0, "shoulder_pan": 2.0})
    with pytest.raises(CommandRefusedError, match="no joint"):
        calibration.to_ticks({"wrist_roll": 0.0})
    with pytest.raises(CommandRefusedError):
        calibration.to_ticks({"shoulder_pan": math.nan})
    assert calibration.to_ticks({"shoulder_pan": 0.5}) == {1: round(2048 + 0.5 / TICK)}


def test_readings_by_id_become_angles_by_name(calibration):
    assert calibration.to_radians({1: 2048, 3: 1500.5, 6: 2000}) == {"shoulder_pan": 0.0, "elbow_flex": 0.0,
                                                                      "gripper": 0.0}


def test_the_file_round_trips_and_is_written_whole(calibration, tmp_path):
    path = tmp_path / "so101.json"
    write_calibration(path, calibration)
    assert read_calibration(path) == calibration
    assert json.loads(path.read_text())["version"] == CALIBRATION_VERSION
    assert [p.name for p in tmp_path.iterdir()] == ["so101.json"]


@pytest.mark.parametrize("change, field", [
    (lambda d: d.update(version=CALIBRATION_VERSION + 1), "version"),
    (lambda d: d.update(format="something else"), "format"),
    (lambda d: d["joints"]["elbow_flex"].pop("direction"), "joints.elbow_flex.direction: missing"),
    (lambda d: d["joints"]["elbow_flex"].update(direction=2), "joints.elbow_flex: direction is"),
    (lambda d: d["joints"]["gripper"].update(min_ticks="low"), "joints.gripper.min_ticks"),
    (lambda d: d["joints"]["gripper"].update(max_ticks=5000), "joints.gripper: the range"),
    (lambda d: d["joints"]["gripper"].update(id=1), "joints: a calibration names each joint and servo once"),
    (lambda d: d.update(joints={}), "joints: missing or empty"),
])
def test_a_file_of_another_version_or_with_a_bad_field_is_refused_naming_it(calibration, tmp_path, change, field):
    path = tmp_path / "so101.json"
    data = calibration.as_json()
    change(data)
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationFileError, match=f"{path}: {field}"):
        read_calibration(path)


def test_a_corrupt_file_is_refused_naming_it(calibration, tmp_path):
    path = tmp_path / "so101.json"
    write_calibration(path, calibration)
    path.write_text(path.read_text()[:40])
    with pytest.raises(CalibrationFileError, match=f"{path}: unreadable"):
        read_calibration(path)
    with pytest.raises(CalibrationFileError, match="unreadable"):
        read_calibration(tmp_path / "missing.json")
