"""``launch_scripts/baxter_sim_stack.sh``: rosmaster, the stand-in and the Baxter bridge from one
script, the stand-in's console on the script's own input (``--console``), and the script saying
which of its processes ended and how."""

import os
import queue
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "launch_scripts" / "baxter_sim_stack.sh"

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(shutil.which("rosmaster") is None, reason="rosmaster is not installed"),
              pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "lfp").exists(), reason="the script runs .venv/bin/lfp")]


class _Lines:
    """The script's output, line by line, waited for with a deadline."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=lambda: [self.lines.put(line) for line in proc.stdout], daemon=True).start()

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        pytest.fail(f"{text!r} not seen within {timeout_s:g} s; the script said:\n{''.join(self.seen)[-4000:]}")


def test_the_console_reads_the_scripts_input_and_the_script_says_which_process_ended():
    proc = subprocess.Popen(["bash", str(SCRIPT), "stacktest", str(free_port()), str(free_port()), "--console"],
                            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        out = _Lines(proc)
        out.wait_for("baxter-sim: ready", 180)
        for command in ("estop", "release_estop"):
            proc.stdin.write(command + "\n")
            proc.stdin.flush()
            out.wait_for(f"baxter-sim: done: {command}", 30)
        proc.stdin.close()  # the console's input ends: the stand-in stops, and the script says so
        line = out.wait_for("ended with exit status", 60)
        assert "lfp baxter-sim (pid" in line and "exit status 0: stopping the others" in line
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
