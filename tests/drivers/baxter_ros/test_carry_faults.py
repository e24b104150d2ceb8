"""The stand-in's timed faults, on a fake clock: ``in_carry`` lands once, in the next carry, after
its delay of robot time; ``drop_for`` restores by itself; bad words are refused by name."""

import threading
import time

import pytest

from lfp_baxter.drivers.baxter_ros.stand_in.carry_faults import CarryFaults


class _Robot:
    """A robot clock that runs only when told (a simulation's), and a still arm."""

    def __init__(self) -> None:
        self.now = 0.0

    def clock(self) -> float:
        return self.now


def _faults():
    told: list[tuple[float, str]] = []
    robot = _Robot()
    lock = threading.Lock()

    def inject(line: str) -> None:
        with lock:
            told.append((robot.now, line))

    return CarryFaults(inject, robot), robot, told


def _until(predicate, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.005)
    return predicate()


def test_an_in_carry_fault_lands_once_after_its_delay_of_robot_time(capsys):
    faults, robot, told = _faults()
    assert faults.handles("in_carry:0.3 drop:camera")
    faults.take("in_carry:0.3 drop:camera")
    assert told == []  # armed, not landed: no carry yet
    faults.carry_started()
    time.sleep(0.05)
    assert told == []  # 0.3 s of robot time not yet passed
    robot.now = 0.31
    assert _until(lambda: told == [(0.31, "drop:camera")])
    faults.carry_started()  # the next carry: nothing armed any more
    time.sleep(0.05)
    assert told == [(0.31, "drop:camera")]
    out = capsys.readouterr().out
    assert out.count("baxter-sim: carry started") == 2 and "baxter-sim: in carry: drop:camera" in out


def test_drop_for_restores_by_itself():
    faults, _, told = _faults()
    faults.take("drop_for:joint_states:0.1")
    assert [line for _, line in told] == ["drop:joint_states"]
    assert _until(lambda: [line for _, line in told] == ["drop:joint_states", "restore:joint_states"])


@pytest.mark.parametrize("line, words", [("in_carry:0.3", "a delay and a fault"), ("in_carry:x drop:camera", ">= 0"),
                                         ("drop_for:camera:-1", ">= 0"), ("drop_for:camera", ">= 0")])
def test_malformed_timed_faults_are_refused(line, words):
    faults, _, told = _faults()
    with pytest.raises(ValueError, match=words):
        faults.take(line)
    assert told == []
