import subprocess
import sys
import time

from lfp_baxter.drivers.so101.calibration import read_calibration


def _wait_for(stream, text, within_s=20.0):
    deadline, seen = time.monotonic() + within_s, ""
    while time.monotonic() < deadline:
        line = stream.readline()
        seen += line
        if text in line:
            return seen
        if not line:
            break
    raise AssertionError(f"no {text!r} in {seen!r}")


def test_the_command_line_records_a_calibration_with_a_person_pressing_enter(stand_in, tmp_path):
    out = tmp_path / "so101.json"
    process = subprocess.Popen([sys.executable, "-m", "lfp_baxter.drivers.so101.calibrate", "--port", stand_in.port,
                                "--out", str(out), "--directions", "1,1,-1,1,1,1", "--pose", "0,0,0.5,0,0,0"],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(process.stderr, "known pose")
        process.stdin.write("\n")
        process.stdin.flush()
        _wait_for(process.stderr, "whole range")
        process.stdin.write("\n")
        process.stdin.flush()
        time.sleep(0.3)  # the ranges are read until Enter
        process.stdin.write("\n")
        process.stdin.flush()
        stdout, stderr = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, stderr
    assert f"wrote {out}" in stdout and "elbow_flex" in stdout
    elbow = read_calibration(out).joint("elbow_flex")
    assert elbow.direction == -1 and abs(elbow.to_radians(2048) - 0.5) < 1e-4  # zero_ticks kept to 0.01 tick


def test_bad_directions_are_refused_by_name(tmp_path):
    result = subprocess.run([sys.executable, "-m", "lfp_baxter.drivers.so101.calibrate", "--port", "/dev/null",
                             "--out", str(tmp_path / "x.json"), "--directions", "1,1,2,1,1,1"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "--directions" in result.stderr
