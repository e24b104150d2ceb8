"""The Feetech STS3215's memory (control) table and protocol facts: the registers this backend
uses, written once, for the bus client and the stand-in alike.

Sources: Feetech's STS/SMS series memory table (http://doc.feetech.cn/, "FT-SMS-STS-emanual"), as
LeRobot's ``lerobot/motors/feetech/tables.py`` lists it (addresses, sizes, the sign bits of the
sign-magnitude registers, the model number 777); the status packet's error bits as the vendor's
SDK (``feetech-servo-sdk`` 1.0.0, ``scservo_sdk/protocol_packet_handler.py``) reads them; the
speed from Feetech's STS3215 (7.4 V) product sheet: 0.222 s per 60 degrees, no load.

Multi-byte registers are little-endian (the SDK's ``PacketHandler(0)``: protocol "end" 0, the
STS series). Signed registers are sign-magnitude: the sign is one bit (``Register.sign_bit``),
the magnitude the bits below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BAUDRATE", "BROADCAST_ID", "ERROR_BITS", "MAX_ID", "MAX_SPEED_TICKS_PER_S", "MODEL_NUMBER",
           "PROTOCOL_END", "REGISTERS", "Register", "SO101_SERVO_IDS", "TICKS_PER_TURN", "decode_sign_magnitude",
           "encode_sign_magnitude", "error_names", "ticks_to_radians", "radians_to_ticks"]

#: The bus's speed: the STS3215's factory setting (Baud_Rate register value 0).
BAUDRATE = 1_000_000
#: Model_Number of an STS3215.
MODEL_NUMBER = 777
#: The SDK's byte order for the STS series (``scservo_sdk.PacketHandler(PROTOCOL_END)``): little-endian.
PROTOCOL_END = 0
#: The id every servo obeys and none answers.
BROADCAST_ID = 0xFE
#: The highest id a servo can have.
MAX_ID = 0xFC
#: One turn of the output shaft: the 12-bit magnetic encoder's counts, positions 0..4095.
TICKS_PER_TURN = 4096
#: The SO-101's servos, shoulder to gripper (LeRobot's SO-101 ids).
SO101_SERVO_IDS = {"shoulder_pan": 1, "shoulder_lift": 2, "elbow_flex": 3, "wrist_flex": 4, "wrist_roll": 5,
                   "gripper": 6}
#: No-load speed at 7.4 V, 0.222 s per 60 degrees, in ticks per second (about 3075, 45 rpm).
MAX_SPEED_TICKS_PER_S = TICKS_PER_TURN / 6 / 0.222


@dataclass(frozen=True)
class Register:
    """One entry of the memory table. ``access``: "R" (read only) or "RW"; ``eeprom``: kept over
    a power cycle, written only while Lock is 0; ``sign_bit``: the bit that holds the sign of a
    sign-magnitude value, None for an unsigned one."""

    name: str
    address: int
    size: int
    access: str
    unit: str
    meaning: str
    eeprom: bool = False
    sign_bit: int | None = None

    @property
    def end(self) -> int:
        return self.address + self.size


_TABLE = (
    Register("Model_Number", 3, 2, "R", "", "777 for an STS3215", eeprom=True),
    Register("ID", 5, 1, "RW", "", "the servo's bus id, 0..252", eeprom=True),
    Register("Baud_Rate", 6, 1, "RW", "code", "0: 1 Mbaud (the factory setting)", eeprom=True),
    Register("Return_Delay_Time", 7, 1, "RW", "2 us", "the wait before a status packet", eeprom=True),
    Register("Min_Position_Limit", 9, 2, "RW", "tick", "goals below are clamped to it", eeprom=True),
    Register("Max_Position_Limit", 11, 2, "RW", "tick", "goals above are clamped to it", eeprom=True),
    Register("Homing_Offset", 31, 2, "RW", "tick", "Present_Position = actual - offset", eeprom=True, sign_bit=11),
    Register("Operating_Mode", 33, 1, "RW", "code", "0: position servo (the one this backend uses)", eeprom=True),
    Register("Torque_Enable", 40, 1, "RW", "", "1: holds and moves to goals; 0: limp"),
    Register("Acceleration", 41, 1, "RW", "100 tick/s^2", "0: the highest"),
    Register("Goal_Position", 42, 2, "RW", "tick", "where the servo moves to", sign_bit=15),
    Register("Goal_Velocity", 46, 2, "RW", "tick/s", "the speed limit of a move; 0: the highest", sign_bit=15),
    Register("Lock", 55, 1, "RW", "", "0: EEPROM writable; 1: EEPROM locked"),
    Register("Present_Position", 56, 2, "R", "tick", "where the servo is", sign_bit=15),
    Register("Present_Velocity", 58, 2, "R", "tick/s", "how fast it moves", sign_bit=15),
    Register("Present_Load", 60, 2, "R", "0.1 %", "the motor's drive, of its maximum", sign_bit=10),
    Register("Present_Voltage", 62, 1, "R", "0.1 V", "the supply"),
    Register("Present_Temperature", 63, 1, "R", "degC", "inside the servo"),
    Register("Status", 65, 1, "R", "bits", "the faults it reports (ERROR_BITS)"),
    Register("Moving", 66, 1, "R", "", "1 while it moves"),
)
#: The registers this backend reads or writes, by name.
REGISTERS: dict[str, Register] = {register.name: register for register in _TABLE}

#: The status packet's error byte (and the Status register): bit -> what the servo reports. The
#: SDK names these five; a servo that sets one stops driving until a person clears the cause.
ERROR_BITS = {0x01: "input voltage", 0x02: "angle sensor", 0x04: "overheat", 0x08: "overcurrent",
              0x20: "overload"}


def error_names(error: int) -> list[str]:
    """The faults an error byte reports, in bit order (unknown bits as ``bit N``)."""
    names = [name for bit, name in ERROR_BITS.items() if error & bit]
    names += [f"bit {n}" for n in range(8) if error & (1 << n) and (1 << n) not in ERROR_BITS]
    return names


def encode_sign_magnitude(value: int, sign_bit: int) -> int:
    """``value`` as the register holds it: its magnitude, with ``sign_bit`` set when negative."""
    magnitude = abs(int(value))
    if magnitude >= 1 << sign_bit:
        raise ValueError(f"{value} does not fit a sign-magnitude register of {sign_bit} magnitude bits")
    return magnitude | (1 << sign_bit) if value < 0 else magnitude


def decode_sign_magnitude(raw: int, sign_bit: int) -> int:
    """A sign-magnitude register's ``raw`` value as a signed int."""
    magnitude = raw & ((1 << sign_bit) - 1)
    return -magnitude if raw & (1 << sign_bit) else magnitude


def ticks_to_radians(ticks: float) -> float:
    """A count of ticks (a difference of positions) in radians of the output shaft."""
    return ticks * (2 * math.pi / TICKS_PER_TURN)


def radians_to_ticks(radians: float) -> float:
    """An angle of the output shaft in ticks (unrounded)."""
    return radians * (TICKS_PER_TURN / (2 * math.pi))
