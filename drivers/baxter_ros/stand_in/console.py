"""The stand-in's operator console (``lfp baxter-sim --console``): one fault or operator action
per line on stdin, in ``BaxterStandIn.inject``'s words (``estop``, ``release_estop``, ``reset``,
``enable``, ``drop:camera``, ``realtime:1``, ...), each answered on stdout; the stand-in stops
when the console closes. ``lfp_baxter.drivers.baxter_ros.processes.tell`` types at it."""

from __future__ import annotations

import sys
import threading
from typing import TextIO

from lfp_baxter.drivers.baxter_ros.stand_in.node import BaxterStandIn

__all__ = ["run_console", "start_console"]


def run_console(stand_in: BaxterStandIn, lines: TextIO = sys.stdin) -> None:
    """Read ``lines`` until they end, telling ``stand_in`` each; then stop it."""
    for line in lines:
        words = line.strip()
        if not words:
            continue
        try:
            stand_in.inject(words)
            print(f"baxter-sim: done: {words}", flush=True)
        except ValueError as error:
            print(f"baxter-sim: {error}", flush=True)
    # The console closed (whoever started this is gone): so does the stand-in.
    stand_in.signal_shutdown("the console closed")


def start_console(stand_in: BaxterStandIn) -> threading.Thread:
    """The console on stdin, on a thread of its own."""
    thread = threading.Thread(target=run_console, args=(stand_in,), name="stand-in-console", daemon=True)
    thread.start()
    return thread
