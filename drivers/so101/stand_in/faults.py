"""What a test makes one stand-in servo do wrong: stop answering (from a time on, or for a number
of packets), answer with a wrong checksum, report an error (overload, overheat, voltage)."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ServoFaults"]


@dataclass
class ServoFaults:
    """One servo's injected faults. A silent servo hears nothing: it neither acts on a packet
    nor answers it (a cut cable, or noise on the line). ``error_bits`` (``sts3215.ERROR_BITS``)
    go into the error byte of every status packet and the Status register."""

    silent_from: float = math.inf
    silent_packets: int = 0
    corrupt_replies: int = 0
    error_bits: int = 0

    def hears(self, now: float) -> bool:
        """Whether the servo hears the packet now arriving (uses up one of ``silent_packets``)."""
        if now >= self.silent_from:
            return False
        if self.silent_packets > 0:
            self.silent_packets -= 1
            return False
        return True

    def garble(self, reply: bytes) -> bytes:
        """The reply as sent: its checksum wrong while ``corrupt_replies`` last."""
        if self.corrupt_replies <= 0 or not reply:
            return reply
        self.corrupt_replies -= 1
        return reply[:-1] + bytes([reply[-1] ^ 0xFF])
