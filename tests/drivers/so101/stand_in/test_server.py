"""The stand-in over its pty, spoken to byte by byte (no SDK): what it answers is what the
protocol manual says, worked out here by hand."""

import os
import select
import threading
import time
import tty

import pytest

from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant
from lfp_baxter.drivers.so101.stand_in.server import start_stand_in


def _exchange(port_fd: int, request: bytes, wait_s: float = 0.2) -> bytes:
    os.write(port_fd, request)
    answer, deadline = b"", time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if select.select([port_fd], [], [], max(0.0, deadline - time.monotonic()))[0]:
            answer += os.read(port_fd, 256)
    return answer


def _open(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    return fd


@pytest.fixture
def port(stand_in):
    fd = _open(stand_in.port)
    yield fd
    os.close(fd)


@pytest.fixture
def port_of():
    """A stand-in of the given plant and ids, and its port opened."""
    opened = []

    def start(plant, ids):
        stand_in = start_stand_in(ids, plant)
        opened.append((stand_in, _open(stand_in.port)))
        return opened[-1]

    yield start
    for stand_in, fd in opened:
        os.close(fd)
        stand_in.close()


def test_the_answers_to_known_packets_are_the_manuals_bytes(port):
    # PING servo 1: FF FF 01 02 01 ~(01+02+01)=FB -> FF FF 01 02 00(no error) ~(01+02+00)=FC.
    assert _exchange(port, bytes.fromhex("ffff010201fb")) == bytes.fromhex("ffff010200fc")
    # READ 2 bytes at 3 (Model_Number) of servo 1 -> 777 = 0x0309, little-endian: 09 03; ~(01+04+00+09+03)=EE.
    assert _exchange(port, bytes.fromhex("ffff0104020302f3")) == bytes.fromhex("ffff0104000903ee")
    # SYNC_READ (82) at 0x38 (Present_Position), 2 bytes, servos 1 and 2:
    # ~(FE+06+82+38+02+01+02) = ~0x1C3 -> 3C; each answers 2048 = 00 08: ~(01+04+00+00+08)=F2, ~(02+04+00+00+08)=F1.
    assert _exchange(port, bytes.fromhex("fffffe068238020102 3c".replace(" ", ""))) == bytes.fromhex(
        "ffff0104000008f2ffff0204000008f1")


def test_a_packet_with_a_wrong_checksum_gets_no_answer(stand_in, port):
    assert _exchange(port, bytes.fromhex("ffff010201fa"), wait_s=0.1) == b""
    assert stand_in.bad_checksums == 1
    assert _exchange(port, bytes.fromhex("ffff010201fb")) == bytes.fromhex("ffff010200fc")


def test_an_idle_stand_in_uses_no_cpu_and_closes_at_once(plant):
    stand_in = start_stand_in(plant=plant)
    before = time.process_time()
    time.sleep(0.5)
    assert time.process_time() - before < 0.05
    started = time.monotonic()
    stand_in.close()
    assert time.monotonic() - started < 0.5
    assert not any(t.name.startswith("so101-stand-in") for t in threading.enumerate())


class BrokenPlant:
    """A plant whose goals raise: the stand-in reports it and keeps serving."""

    def __init__(self):
        self.inner = FirstOrderPlant({1: 2048})

    def set_goals(self, goals):
        raise RuntimeError("the plant broke")

    def present(self):
        return self.inner.present()

    def torque(self, servo_id, on):
        self.inner.torque(servo_id, on)


def test_a_plant_that_raises_leaves_that_packet_unanswered_and_the_bus_served(port_of, capsys):
    stand_in, port = port_of(BrokenPlant(), ids=[1])
    # WRITE of Goal_Position (42) = 0x0400 to servo 1: ~(01+05+03+2A+00+04) = ~0x37 = C8.
    assert _exchange(port, bytes.fromhex("ffff0105032a0004c8"), wait_s=0.1) == b""
    assert [str(f) for f in stand_in.failures] == ["the plant broke"]
    assert "the plant broke" in capsys.readouterr().err
    assert _exchange(port, bytes.fromhex("ffff010201fb")) == bytes.fromhex("ffff010200fc")
