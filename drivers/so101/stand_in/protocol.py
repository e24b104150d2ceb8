"""The framing of Feetech's serial-bus protocol (the SCS protocol "0" the SDK speaks to an STS3215).

An instruction packet: 0xFF 0xFF, id, length (the bytes after it: instruction, parameters,
checksum), instruction, parameters, checksum. A status packet has the servo's error byte where an
instruction has its instruction. The checksum is the low byte of the complement of the sum of
every byte from the id to the last parameter. Sources: Feetech's SCS protocol manual
(doc.feetech.cn, "FT-SCS-Protocol"), and the SDK's ``protocol_packet_handler.txPacket``/``rxPacket``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["HEADER", "Instruction", "Packet", "PacketReader", "checksum", "instruction_packet", "status_packet"]

HEADER = b"\xff\xff"


class Instruction:
    """The instruction codes (the SDK's ``scservo_def.INST_*``)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


@dataclass(frozen=True)
class Packet:
    """One framed packet: ``code`` is the instruction (or, in a status packet, the error byte)."""

    servo_id: int
    code: int
    params: bytes


def checksum(body: bytes) -> int:
    """The checksum of ``body`` (id, length, code, parameters)."""
    return ~sum(body) & 0xFF


def _frame(servo_id: int, code: int, params: bytes) -> bytes:
    body = bytes([servo_id, len(params) + 2, code]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def instruction_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """The bytes of an instruction packet."""
    return _frame(servo_id, instruction, params)


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """The bytes of a servo's status packet (its answer)."""
    return _frame(servo_id, error, params)


class PacketReader:
    """Frames packets out of a byte stream: bytes before a header are skipped, a packet whose
    checksum is wrong is dropped (counted in ``bad_checksums``), as a servo ignores it."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.bad_checksums = 0

    def feed(self, data: bytes) -> list[Packet]:
        """The whole packets ``data`` completes, in order; a partial one waits for more bytes."""
        self._buffer += data
        packets = []
        while True:
            start = self._buffer.find(HEADER)
            if start < 0:
                # Keep a trailing 0xFF: it may be the first half of the next header.
                del self._buffer[:-1 if self._buffer.endswith(b"\xff") else len(self._buffer)]
                return packets
            del self._buffer[:start]
            if len(self._buffer) < 4:
                return packets
            length = self._buffer[3]
            if self._buffer[2] == 0xFF or length < 2:
                del self._buffer[:1]  # not a packet's start (0xFF 0xFF 0xFF...): look one byte on
                continue
            total = 4 + length
            if len(self._buffer) < total:
                return packets
            body, check = bytes(self._buffer[2:total - 1]), self._buffer[total - 1]
            del self._buffer[:total]
            if checksum(body) != check:
                self.bad_checksums += 1
                continue
            packets.append(Packet(body[0], body[2], body[3:]))
