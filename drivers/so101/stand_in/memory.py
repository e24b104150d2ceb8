"""One stand-in servo's memory table: the bytes a READ returns and a WRITE changes, with the
registers ``sts3215.REGISTERS`` lists given their meaning (the rest read as 0 and keep what is
written). What a write sets in motion (a goal, torque) is the bus model's to pass to the plant."""

from __future__ import annotations

from lfp_baxter.drivers.so101.sts3215 import MODEL_NUMBER, REGISTERS, TICKS_PER_TURN, Register

__all__ = ["MEMORY_SIZE", "ServoMemory"]

#: The STS3215's table ends at address 86.
MEMORY_SIZE = 87

#: A servo on the bench: 7.4 V, room temperature.
_FACTORY = {"Model_Number": MODEL_NUMBER, "Baud_Rate": 0, "Return_Delay_Time": 0, "Min_Position_Limit": 0,
            "Max_Position_Limit": TICKS_PER_TURN - 1, "Homing_Offset": 0, "Operating_Mode": 0, "Torque_Enable": 0,
            "Lock": 1, "Present_Voltage": 74, "Present_Temperature": 30}


class ServoMemory:
    """The table of the servo ``servo_id``, its shaft at ``shaft_ticks``."""

    def __init__(self, servo_id: int, shaft_ticks: int) -> None:
        self._bytes = bytearray(MEMORY_SIZE)
        for name, value in {**_FACTORY, "ID": servo_id}.items():
            self.set(name, value)
        self.show_shaft(shaft_ticks, 0, 0)
        self.set("Goal_Position", self.get("Present_Position"))

    @property
    def servo_id(self) -> int:
        return self.get("ID")

    def get(self, name: str) -> int:
        """A register's value (signed where the register is)."""
        register = REGISTERS[name]
        raw = int.from_bytes(self._bytes[register.address:register.end], "little")
        if register.sign_bit is None:
            return raw
        magnitude = raw & ((1 << register.sign_bit) - 1)
        return -magnitude if raw & (1 << register.sign_bit) else magnitude

    def set(self, name: str, value: int) -> None:
        """Set a register from the servo's side (read-only ones too)."""
        register = REGISTERS[name]
        raw = int(value)
        if register.sign_bit is not None:
            magnitude = min(abs(raw), (1 << register.sign_bit) - 1)
            raw = magnitude | (1 << register.sign_bit) if raw < 0 else magnitude
        self._bytes[register.address:register.end] = (raw & ((1 << 8 * register.size) - 1)).to_bytes(
            register.size, "little")

    def read(self, address: int, length: int) -> bytes | None:
        """``length`` bytes from ``address``; None past the table's end (a servo does not answer)."""
        if address < 0 or length < 1 or address + length > MEMORY_SIZE:
            return None
        return bytes(self._bytes[address:address + length])

    def write(self, address: int, data: bytes) -> list[Register] | None:
        """A WRITE from the bus: the registers it changed (read-only and ID bytes are kept: the
        stand-in's ids are fixed); None past the table's end."""
        if address < 0 or not data or address + len(data) > MEMORY_SIZE:
            return None
        protected = {a for r in REGISTERS.values() if r.access == "R" or r.name == "ID" for a in range(r.address, r.end)}
        for offset, byte in enumerate(data):
            if address + offset not in protected:
                self._bytes[address + offset] = byte
        touched = [r for r in REGISTERS.values() if r.address < address + len(data) and address < r.end]
        if any(r.name == "Goal_Position" for r in touched):
            low, high = self.get("Min_Position_Limit"), self.get("Max_Position_Limit")
            self.set("Goal_Position", max(low, min(high, self.get("Goal_Position"))))
        return [r for r in touched if r.access == "RW" and r.name != "ID"]

    def goal_shaft_ticks(self) -> int:
        """The goal as the plant reads it: in shaft ticks (Goal_Position + Homing_Offset)."""
        return self.get("Goal_Position") + self.get("Homing_Offset")

    def show_shaft(self, ticks: int, speed: int, load: int) -> None:
        """The plant's state into the Present_* registers: Present_Position = shaft - Homing_Offset,
        on the encoder's one turn."""
        self.set("Present_Position", (ticks - self.get("Homing_Offset")) % TICKS_PER_TURN)
        self.set("Present_Velocity", speed)
        self.set("Present_Load", load)
        self.set("Moving", int(speed != 0))
