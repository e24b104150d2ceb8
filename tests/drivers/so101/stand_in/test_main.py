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
