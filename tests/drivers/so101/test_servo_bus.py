"""ServoBus: the vendor's SDK, unmodified, against the stand-in over its pty."""

import subprocess
import sys
import time

import pytest

from lfp_baxter.core.errors import CommandRefusedError, DriverTimeoutError, NotConnectedError
from lfp_baxter.drivers.so101.bus_faults import ServoFault, ServoTimeoutError
from lfp_baxter.drivers.so101.servo_bus import ServoBus
from lfp_baxter.drivers.so101.stand_in.server import ServoBusStandIn
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS

# One try is bounded by the SDK's packet timeout (about 35 ms); a call by its timeout_s (0.2 s)
# and the try under way when it runs out. What is checked is "bounded, not hung": the margin is
# for a machine loaded by training beside the suite (0.1 s failed there once in 8 runs).
BOUND_S = 0.2 + 1.0


@pytest.fixture
def bus(stand_in):
    with ServoBus(stand_in.port) as opened:
        yield opened


def _settle(bus, goals, within_s=2.0):
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        positions = bus.read_positions()
        if all(abs(positions[i] - goal) <= 1 for i, goal in goals.items()):
            return positions
        time.sleep(0.02)
    return positions


def test_open_pings_every_servo_and_the_states_read_as_an_sts3215_at_rest(bus):
    assert bus.ids == (1, 2, 3, 4, 5, 6) and bus.name_of(6) == "gripper"
    states = bus.read_states()
    assert set(states) == set(SO101_SERVO_IDS.values())
    assert all(s.position == 2048 and s.speed == 0 and not s.moving and s.voltage == 7.4 and s.status == 0
               for s in states.values())


def test_goals_written_by_sync_write_are_reached_as_a_sync_read_sees_them(bus):
    bus.enable_torque()
    goals = {1: 1000, 2: 3000, 3: 2048, 4: 2500, 5: 100, 6: 4000}
    bus.write_goals(goals)
    moving = bus.read_states()
    assert moving[1].speed < 0 and moving[2].speed > 0 and moving[1].moving
    assert _settle(bus, goals) == pytest.approx(goals, abs=1)


def test_with_torque_off_a_goal_moves_nothing(bus):
    bus.enable_torque()
    bus.disable_torque([1])
    bus.write_goals({1: 500, 2: 2100})
    _settle(bus, {2: 2100})
    assert bus.read_positions()[1] == 2048


def test_torque_off_by_broadcast_reaches_every_servo(bus):
    bus.enable_torque()
    assert all(bus.read_register(i, "Torque_Enable") == 1 for i in bus.ids)
    bus.disable_torque()
    assert all(bus.read_register(i, "Torque_Enable") == 0 for i in bus.ids)
    bus.write_goals({3: 100})
    time.sleep(0.1)
    assert bus.read_positions()[3] == 2048


def test_a_missing_servo_is_one_clear_error_at_open_within_its_bound(plant):
    with ServoBusStandIn([1, 2, 3, 4, 5], plant) as five:
        started = time.monotonic()
        with pytest.raises(ServoFault, match=r"servo 6 \(gripper\): no good answer to a ping") as raised:
            ServoBus(five.port).open()
        assert time.monotonic() - started < BOUND_S
        assert raised.value.servo_id == 6 and raised.value.kind == "operator"


def test_a_servo_of_another_model_is_refused_by_id(stand_in):
    stand_in.model.memories[4].set("Model_Number", 1284)
    with pytest.raises(ServoFault, match=r"servo 4 \(wrist_flex\): model number 1284, not an STS3215's 777"):
        ServoBus(stand_in.port).open()


def test_a_single_missed_answer_is_retried_unseen(bus, stand_in):
    stand_in.silence(3, packets=1)
    assert bus.read_positions()[3] == 2048
    stand_in.silence(2, packets=1)
    assert bus.read_register(2, "Torque_Enable") == 0


def test_a_servo_that_stops_answering_is_a_transient_fault_naming_it_within_the_bound(bus, stand_in):
    stand_in.silence(4)
    started = time.monotonic()
    with pytest.raises(ServoTimeoutError, match=r"servo 4 \(wrist_flex\): no good answer to a sync read") as raised:
        bus.read_positions()
    assert time.monotonic() - started < BOUND_S
    assert isinstance(raised.value, DriverTimeoutError) and raised.value.fault.kind == "transient"
    stand_in.heal(4)
    assert bus.read_positions()[4] == 2048  # no late answer left behind to be taken for the next one


def test_a_corrupt_answer_is_detected_and_retried(bus, stand_in):
    stand_in.corrupt(5, replies=1)
    assert bus.read_positions()[5] == 2048
    stand_in.corrupt(5, replies=100)
    with pytest.raises(ServoTimeoutError, match=r"servo 5 \(wrist_roll\).*Incorrect status packet"):
        bus.read_positions()


def test_an_overload_the_servo_reports_is_an_operator_fault(bus, stand_in):
    stand_in.set_errors(2, 0x20)
    with pytest.raises(ServoFault, match=r"servo 2 \(shoulder_lift\): reports overload") as raised:
        bus.read_states()
    assert raised.value.kind == "operator"
    with pytest.raises(ServoFault, match="overload"):  # a direct answer's error byte says it too
        bus.read_register(2, "Present_Position")


def test_goals_off_the_turn_or_for_unknown_servos_are_refused_before_anything_is_sent(bus, stand_in):
    bus.enable_torque()
    for goals in ({1: 4096}, {1: -1}, {1: 10.5}, {1: float("nan")}, {1: "100"}, {9: 100}, {1: 1000, 2: True}):
        with pytest.raises(CommandRefusedError):
            bus.write_goals(goals)
    time.sleep(0.1)
    assert bus.read_positions()[1] == 2048


def test_an_eeprom_register_is_written_between_unlock_and_lock(bus, stand_in):
    bus.write_register(1, "Homing_Offset", -100)
    assert bus.read_register(1, "Homing_Offset") == -100 and bus.read_register(1, "Lock") == 1
    assert bus.read_positions()[1] == 2148


def test_a_closed_bus_and_a_missing_port_say_so():
    bus = ServoBus("/dev/no-such-port")
    with pytest.raises(NotConnectedError, match="/dev/no-such-port: cannot open it"):
        bus.open()
    with pytest.raises(NotConnectedError, match="is not open"):
        bus.read_positions()
    with pytest.raises(ValueError, match="distinct"):
        ServoBus("/dev/null", [1, 1])


def test_answers_that_come_too_late_are_a_fault_and_never_taken_for_a_later_ones(bus, stand_in):
    stand_in.latency_s = 0.15  # past every try's packet timeout (about 35 ms each): all 3 miss
    with pytest.raises(ServoTimeoutError, match="no good answer to a write of Torque_Enable"):
        bus.write_register(1, "Torque_Enable", 1)
    stand_in.latency_s = 0.0
    time.sleep(0.5)  # the 3 late answers are in the port's input now
    assert bus.read_positions() == dict.fromkeys(bus.ids, 2048)
    assert bus.read_register(3, "Present_Position") == 2048


def test_a_servo_silent_from_a_time_on_answers_until_then(bus, stand_in):
    stand_in.silence(6, from_time=time.monotonic() + 0.15)
    assert bus.read_positions()[6] == 2048
    time.sleep(0.2)
    with pytest.raises(ServoTimeoutError, match=r"servo 6 \(gripper\)"):
        bus.read_positions()


def test_the_bus_and_the_stand_in_load_no_torch_mujoco_pinocchio_or_learning_side():
    modules = ["servo_bus", "calibration_recording", "calibrate", "stand_in.server", "stand_in.__main__"]
    code = ("import sys\n" + "".join(f"import lfp_baxter.drivers.so101.{m}\n" for m in modules) +
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'mujoco', 'pinocchio', 'cv2', 'zenoh'}),"
            " [m for m in sys.modules if m.startswith('lfp_baxter.lfp')])")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "[] []", result.stderr


def test_a_register_value_that_does_not_fit_or_a_read_only_register_is_refused(bus):
    with pytest.raises(CommandRefusedError, match="Homing_Offset of servo 1: 5000 does not fit"):
        bus.write_register(1, "Homing_Offset", 5000)
    with pytest.raises(CommandRefusedError, match="Present_Position is read-only"):
        bus.write_register(1, "Present_Position", 5)
    assert bus.read_register(1, "Lock") == 1
