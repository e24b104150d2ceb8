"""Recording a calibration through ServoBus and the stand-in, the person at the arm played by a
plant whose limp joints the test moves by hand."""

import io
import math
import threading

import pytest

from lfp_baxter.drivers.so101.calibration_recording import (CalibrationError, RangeProgress, center_offsets,
                                                            record_calibration, record_ranges, until_enter)
from lfp_baxter.drivers.so101.servo_bus import ServoBus
from lfp_baxter.drivers.so101.stand_in.server import ServoBusStandIn
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS, radians_to_ticks

TICK = 2 * math.pi / 4096


class LimpArm:
    """A ServoPlant whose shafts are where a person holds them (torque is never on here)."""

    def __init__(self, shafts):
        self.shafts, self._lock = dict(shafts), threading.Lock()

    def move(self, **by_id):
        with self._lock:
            self.shafts.update({int(k.removeprefix("s")): v for k, v in by_id.items()})

    def set_goals(self, goals):
        pass

    def present(self):
        with self._lock:
            return {i: (t, 0, 0) for i, t in self.shafts.items()}

    def torque(self, servo_id, on):
        assert not on, "the arm is calibrated limp"


@pytest.fixture
def arm():
    return LimpArm(dict.fromkeys(SO101_SERVO_IDS.values(), 1000))


@pytest.fixture
def bus(arm):
    with ServoBusStandIn(SO101_SERVO_IDS.values(), arm) as stand_in, ServoBus(stand_in.port) as opened:
        yield opened


def test_a_recorded_calibration_puts_the_pose_at_its_angles_and_the_ranges_where_the_person_took_them(arm, bus):
    pose = {"elbow_flex": math.pi / 2}
    directions = {name: (-1 if name == "wrist_flex" else 1) for name in SO101_SERVO_IDS}
    arm.move(s1=50, s3=3000)  # shoulder_pan sits near the encoder's seam at the pose
    sweep = iter([dict(s1=50 - 400), dict(s1=50 + 900), dict(s4=1000 + 300), dict(s4=1000 - 700), dict(s6=1000 + 1200)])

    def person(progress):
        step = next(sweep, None)
        if step is None:
            return False
        arm.move(**step)
        return True

    calibration = record_calibration(bus, directions, ready=lambda instruction: None, keep_going=person, pose=pose)
    by_name = {j.name: j for j in calibration.joints}
    assert [j.servo_id for j in calibration.joints] == list(SO101_SERVO_IDS.values())
    # Centered: every joint reads mid-turn at the pose, so shoulder_pan's sweep across the seam is whole.
    assert by_name["shoulder_pan"].zero_ticks == 2048 and (by_name["shoulder_pan"].min_ticks,
                                                          by_name["shoulder_pan"].max_ticks) == (2048 - 400, 2048 + 900)
    assert by_name["elbow_flex"].zero_ticks == pytest.approx(2048 - radians_to_ticks(math.pi / 2))
    assert calibration.to_radians(bus.read_positions())["elbow_flex"] == pytest.approx(math.pi / 2)
    wrist = by_name["wrist_flex"]
    assert (wrist.min_ticks, wrist.max_ticks, wrist.direction) == (2048 - 700, 2048 + 300, -1)
    assert wrist.range_radians == pytest.approx((-300 * TICK, 700 * TICK))  # direction -1: ticks up, angle down
    assert by_name["gripper"].range_radians == pytest.approx((0.0, 1200 * TICK))


def test_a_range_across_the_seam_without_centering_is_refused(arm, bus):
    arm.move(s2=30)
    steps = iter([dict(s2=10), dict(s2=4080)])
    with pytest.raises(CalibrationError, match=r"servo 2 \(shoulder_lift\): its reading jumped from 10 to 4080"):
        record_ranges(bus, lambda progress: arm.move(**next(steps, {})) or True, period_s=0.0)


def test_centering_writes_offsets_that_make_the_pose_read_mid_turn(arm, bus):
    arm.move(s1=10, s2=4000, s5=2048)
    offsets = center_offsets(bus)
    assert offsets[1] == 10 - 2048 and offsets[2] == 4000 - 2048 and offsets[5] == 0
    assert bus.read_positions() == dict.fromkeys(bus.ids, 2048)
    assert center_offsets(bus) == offsets  # again at the same pose: the same offsets


def test_directions_must_name_every_joint_and_nothing_else(bus):
    with pytest.raises(ValueError, match=r"without a direction \['gripper'\]"):
        record_calibration(bus, {n: 1 for n in list(SO101_SERVO_IDS)[:5]}, lambda _: None, lambda _: False)
    with pytest.raises(ValueError, match=r"unknown \['elbow'\]"):
        record_calibration(bus, dict.fromkeys(SO101_SERVO_IDS, 1), lambda _: None, lambda _: False, pose={"elbow": 0})


def test_until_enter_shows_the_ranges_and_stops_at_a_line(tmp_path):
    stdin_path = tmp_path / "stdin"
    stdin_path.write_text("")
    out = io.StringIO()
    with open(stdin_path) as stdin:
        keep_going = until_enter(stdin, out)
        # A regular file always reads as ready: the first call stops, after showing the ranges.
        assert keep_going(RangeProgress({1: 5}, {1: 3}, {1: 9}, 0.0)) is False
    assert "1: 3..9" in out.getvalue()
