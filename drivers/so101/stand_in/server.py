"""The stand-in's pseudo-terminal: its slave side is the port the SDK opens (as it would open
/dev/ttyACM0), one thread reads the master side and answers as the servos would.

The thread blocks in ``select`` on the master and a wake-up pipe, so an idle stand-in uses no
CPU; ``close()`` wakes it and joins it within a second.
"""

from __future__ import annotations

import os
import select
import threading
import time
import traceback
import tty
from collections.abc import Callable, Iterable

from lfp_baxter.drivers.so101.stand_in.bus_model import ServoBusModel
from lfp_baxter.drivers.so101.stand_in.faults import ServoFaults
from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant, ServoPlant
from lfp_baxter.drivers.so101.stand_in.protocol import PacketReader
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS, TICKS_PER_TURN

__all__ = ["ServoBusStandIn", "start_stand_in"]

_READ_CHUNK = 4096


class ServoBusStandIn:
    """Servos ``ids`` behind a pty, moved by ``plant`` (a ``FirstOrderPlant`` with every shaft at
    mid-turn when None). ``start()`` opens it; ``port`` is then the path to give the SDK.
    ``latency_s``: how long every answer takes to come back (a USB adapter's latency timer,
    say; settable while it runs)."""

    def __init__(self, ids: Iterable[int] = SO101_SERVO_IDS.values(), plant: ServoPlant | None = None,
                 clock: Callable[[], float] = time.monotonic, latency_s: float = 0.0) -> None:
        ids = sorted(set(ids))
        self.latency_s = latency_s
        #: What a packet's handling raised (a plant's bug, say): printed, kept here, and the bus serves on.
        self.failures: list[Exception] = []
        if plant is None:
            plant = FirstOrderPlant(dict.fromkeys(ids, TICKS_PER_TURN // 2), clock=clock)
        self.model = ServoBusModel(plant, ids, clock)
        self._reader = PacketReader()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._master = self._slave = self._wake_read = self._wake_write = -1
        self.port = ""

    def start(self) -> ServoBusStandIn:
        master, slave = os.openpty()
        for fd in (master, slave):
            tty.setraw(fd)
        # The slave stays open here too: with no slave open, reading the master fails (EIO).
        os.set_blocking(master, False)  # never stuck writing answers nobody reads
        self._master, self._slave = master, slave
        self._wake_read, self._wake_write = os.pipe()
        self.port = os.ttyname(slave)
        self._thread = threading.Thread(target=self._serve, name=f"so101-stand-in {self.port}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is None:
            return
        os.write(self._wake_write, b"x")
        self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave, self._wake_read, self._wake_write):
            os.close(fd)
        self._thread = None

    def __enter__(self) -> ServoBusStandIn:
        return self.start() if self._thread is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- fault injection (any thread) --------------------------------------------------------------
    def silence(self, servo_id: int, packets: int | None = None, from_time: float | None = None) -> None:
        """The servo hears nothing: for the next ``packets`` packets, or from ``from_time`` on the
        stand-in's clock (now, when neither is given)."""
        with self._lock:
            faults = self.model.faults[servo_id]
            if packets is not None:
                faults.silent_packets = packets
            else:
                faults.silent_from = self.model.clock() if from_time is None else from_time

    def corrupt(self, servo_id: int, replies: int = 1) -> None:
        """The servo's next ``replies`` status packets carry a wrong checksum."""
        with self._lock:
            self.model.faults[servo_id].corrupt_replies = replies

    def set_errors(self, servo_id: int, error_bits: int) -> None:
        """The servo reports ``error_bits`` (``sts3215.ERROR_BITS``; 0 clears them)."""
        with self._lock:
            self.model.set_errors(servo_id, error_bits)

    def heal(self, servo_id: int) -> None:
        """The servo's injected faults gone: it hears, answers well and reports no error."""
        with self._lock:
            self.model.faults[servo_id] = ServoFaults()
            self.model.set_errors(servo_id, 0)

    @property
    def bad_checksums(self) -> int:
        """Packets from the host dropped for a wrong checksum."""
        return self._reader.bad_checksums

    def _serve(self) -> None:
        while True:
            readable, _, _ = select.select([self._master, self._wake_read], [], [])
            if self._wake_read in readable:
                return
            try:
                data = os.read(self._master, _READ_CHUNK)
            except BlockingIOError:
                continue
            except OSError:
                return
            replies = b""
            with self._lock:
                for packet in self._reader.feed(data):
                    try:
                        replies += self.model.answer(packet)
                    except Exception as problem:  # a plant's bug: that packet goes unanswered, the bus serves on
                        self.failures.append(problem)
                        traceback.print_exc()
            if replies:
                if self.latency_s > 0:
                    time.sleep(self.latency_s)
                try:
                    os.write(self._master, replies)
                except BlockingIOError:
                    pass  # nobody reads the port and its buffer is full: the answers are lost, as on a wire


def start_stand_in(ids: Iterable[int] = SO101_SERVO_IDS.values(), plant: ServoPlant | None = None,
                   clock: Callable[[], float] = time.monotonic) -> ServoBusStandIn:
    """A started stand-in (``with start_stand_in() as bus: ServoBus(bus.port, ...)``)."""
    return ServoBusStandIn(ids, plant, clock).start()
