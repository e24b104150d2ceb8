"""A logged child process: its lines kept with their times and copied to its log; waits that end."""

import sys
import time

import pytest

from bench.faults.logged_process import LoggedProcess


def test_lines_are_kept_with_their_time_and_logged(tmp_path):
    proc = LoggedProcess("echo", [sys.executable, "-c", "import time; print('one'); time.sleep(0.3); print('two')"],
                         tmp_path / "logs" / "echo.log", ready="one")
    before = time.time()
    proc.start(timeout_s=10)
    two = proc.wait_for("two", before, 5.0)
    one = proc.wait_for("one", before, 0.0)
    assert one is not None and two is not None and two - one >= 0.25
    proc.proc.wait()
    assert proc.wait_for("three", before, 5.0) is None  # it ended: the wait ends with it
    assert [line.split(" ", 1)[1] for line in (tmp_path / "logs" / "echo.log").read_text().splitlines()] == ["one", "two"]


def test_a_process_that_never_says_it_is_ready_is_killed_with_its_output(tmp_path):
    proc = LoggedProcess("mute", [sys.executable, "-c", "import time; print('hello'); time.sleep(30)"],
                         tmp_path / "mute.log", ready="ready")
    with pytest.raises(RuntimeError, match="did not say 'ready'.*hello"):
        proc.start(timeout_s=1.0)
    assert not proc.alive


def test_a_stopped_process_is_continued_and_stopped(tmp_path):
    proc = LoggedProcess("sleeper", [sys.executable, "-c", "import time; time.sleep(30)"], tmp_path / "s.log").start()
    proc.pause()
    proc.stop(timeout_s=5)  # continued first: SIGTERM reaches it
    assert not proc.alive and proc.proc.returncode != 0
