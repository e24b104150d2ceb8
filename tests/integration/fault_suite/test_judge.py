"""The judge on an evaluation's files: starts lost and scored twice, failed and handed-back
starts, and the recovery time from the bridge's log."""

import json
import sys

from bench.faults.inject import Landed
from bench.faults.judge import judge
from bench.faults.logged_process import LoggedProcess
from bench.faults.scenarios import Fault


def _evaluation(folder, starts, lines):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "trajectories-pushpull-single.spec.json").write_text(json.dumps({"starts": starts}))
    (folder / "trajectories-pushpull-single.jsonl").write_text(
        "".join(json.dumps(line) + "\n" for line in lines) + '{"torn')


def _bridge(tmp_path):
    """A bridge's log: one pick-and-place that took 0.3 s."""
    bridge = LoggedProcess("bridge", [sys.executable, "-c", "import time; print('commands: INFO: executing pick_place x "
                                      "(0.30 s)', flush=True); time.sleep(0.3); print('commands: INFO: pick_place x "
                                      "succeeded')"], tmp_path / "bridge.log")
    bridge.start()
    bridge.proc.wait()
    assert bridge.wait_for("succeeded", 0.0, 2.0) is not None
    return bridge


def test_a_start_scored_twice_and_one_lost_are_named(tmp_path):
    _evaluation(tmp_path / "ev", [[1, 0], [2, 0], [3, 0]],
                [{"start": [1, 0], "error": None}, {"start": [1, 0], "error": None}])
    bridge = _bridge(tmp_path)
    landed = Landed(0.0, 0.0, True)
    verdict = judge(Fault("sim", "cut", "link", 0.5), landed, tmp_path / "ev", "pushpull", "single", bridge, 0, False)
    assert verdict.lost == [[2, 0], [3, 0]] and verdict.twice == [[1, 0]]
    assert not verdict.passed and not verdict.went_on


def test_a_handed_back_start_and_a_failed_one_are_recorded_with_the_recovery_time(tmp_path):
    _evaluation(tmp_path / "ev", [[1, 0], [2, 0]],
                [{"start": [1, 0], "error": None, "handed_back": ["BridgeLostError: gone"]},
                 {"start": [2, 0], "error": "StaleFrameError: old"}])
    bridge = _bridge(tmp_path)
    began = bridge.lines[0][0]
    verdict = judge(Fault("sim", "cut", "link", 0.5), Landed(began - 1.5, began - 0.5, True), tmp_path / "ev",
                    "pushpull", "single", bridge, 0, False)
    assert verdict.handed_back == 1 and verdict.failed == [{"start": [2, 0], "error": "StaleFrameError: old"}]
    assert "1 handed back (BridgeLostError: gone)" in verdict.recorded and "1 failed: StaleFrameError" in verdict.recorded
    assert 0.45 <= verdict.recovery_s <= 0.55 and 0.75 <= verdict.succeeded_s <= 1.0 and verdict.passed


def test_a_command_in_flight_through_the_fault_that_succeeded_is_no_wait(tmp_path):
    _evaluation(tmp_path / "ev", [[1, 0]], [{"start": [1, 0], "error": None}])
    bridge = _bridge(tmp_path)
    during = Landed(bridge.lines[0][0] - 0.5, bridge.lines[0][0] + 0.1, True)  # ended while the command ran
    verdict = judge(Fault("sim", "cut", "link", 0.5), during, tmp_path / "ev", "pushpull", "single", bridge, 0, False)
    assert verdict.recovery_s == 0.0 and verdict.succeeded_s < 0.4


def test_no_command_after_the_fault_is_no_recovery_which_only_a_failure_needs(tmp_path):
    _evaluation(tmp_path / "ev", [[1, 0]], [{"start": [1, 0], "error": None}])
    bridge = _bridge(tmp_path)
    late = Landed(bridge.lines[-1][0] + 1, bridge.lines[-1][0] + 2, False)
    verdict = judge(Fault("sim", "cut", "link", 0.5), late, tmp_path / "ev", "pushpull", "single", bridge, 0, False)
    assert verdict.recovery_s is None and verdict.passed  # nothing failed: nothing to recover from
    _evaluation(tmp_path / "ev", [[1, 0]], [{"start": [1, 0], "error": "StaleFrameError: old"}])
    verdict = judge(Fault("sim", "cut", "link", 0.5), late, tmp_path / "ev", "pushpull", "single", bridge, 0, False)
    assert verdict.recovery_s is None and not verdict.passed
