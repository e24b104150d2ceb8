import os
import signal
import subprocess
import sys

import scservo_sdk as scs


def test_the_command_line_serves_a_bus_the_sdk_opens_by_the_printed_path_and_stops_on_sigterm(tmp_path):
    link = tmp_path / "ttySO101"
    process = subprocess.Popen([sys.executable, "-m", "lfp_baxter.drivers.so101.stand_in", "--ids", "1,2",
                                "--link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline()
        assert line.startswith("stand-in: servos [1, 2] on /dev/pts/"), line + process.stderr.read()
        assert os.path.realpath(link) == line.split(" on ")[1].split()[0]
        port = scs.PortHandler(str(link))
        assert port.openPort()
        handler = scs.PacketHandler(0)
        assert handler.ping(port, 2)[:2] == (777, scs.COMM_SUCCESS)
        assert handler.ping(port, 3)[1] == scs.COMM_RX_TIMEOUT
        port.closePort()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=5) == 0
        assert not os.path.lexists(link)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_bad_ids_are_refused_by_name():
    result = subprocess.run([sys.executable, "-m", "lfp_baxter.drivers.so101.stand_in", "--ids", "1,x"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "--ids" in result.stderr


def test_sim_serves_the_mujoco_so101_and_writes_its_calibration_for_a_hardware_in_another_process(tmp_path):
    from lfp_baxter.drivers.so101.calibration import read_calibration
    from lfp_baxter.drivers.so101.hardware import So101Hardware

    calibration = tmp_path / "so101.json"
    process = subprocess.Popen([sys.executable, "-m", "lfp_baxter.drivers.so101.stand_in", "--sim",
                                "--calibration-out", str(calibration)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    try:
        line = process.stdout.readline()
        assert "moved by the MuJoCo SO-101" in line, line + process.stderr.read()
        assert str(calibration) in process.stdout.readline()
        hardware = So101Hardware(line.split(" on ")[1].split()[0], read_calibration(calibration))
        hardware.open()
        try:  # the sim starts at the robot's clear posture
            assert abs(hardware.arm_position() - hardware.robot.clear_posture).max() < 0.01
        finally:
            hardware.close()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_calibration_out_is_for_sim():
    result = subprocess.run([sys.executable, "-m", "lfp_baxter.drivers.so101.stand_in", "--calibration-out", "x.json"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "--sim" in result.stderr
