"""The stand-in's servos on one bus: each packet heard from the host, answered as STS3215s do.

PING, READ, WRITE, REG_WRITE/ACTION, SYNC_WRITE (no answer) and SYNC_READ (one status packet per
listed servo, in the list's order); the broadcast id 0xFE reaches every servo and, but for PING
and SYNC_READ, gets no answer. A packet a servo cannot carry out (an address past its table, an
unknown instruction) gets no answer, as a real servo gives none.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from lfp_baxter.drivers.so101.stand_in.faults import ServoFaults
from lfp_baxter.drivers.so101.stand_in.memory import ServoMemory
from lfp_baxter.drivers.so101.stand_in.plant import ServoPlant
from lfp_baxter.drivers.so101.stand_in.protocol import Instruction, Packet, status_packet
from lfp_baxter.drivers.so101.sts3215 import BROADCAST_ID

__all__ = ["ServoBusModel"]

#: Errors after which a servo stops driving (its Unloading_Condition's factory setting).
_UNLOADING_ERRORS = 0x04 | 0x08 | 0x20


class ServoBusModel:
    """The servos ``ids``, moved by ``plant``; ``faults[id]`` is what each does wrong. Not
    thread-safe: the stand-in's one server thread calls ``answer``; tests inject faults through
    the server, which holds its lock."""

    def __init__(self, plant: ServoPlant, ids: Iterable[int], clock: Callable[[], float] = time.monotonic) -> None:
        shafts = plant.present()
        missing = sorted(set(ids) - set(shafts))
        if missing:
            raise ValueError(f"the plant has no servo {missing} (it has {sorted(shafts)})")
        self.plant, self.clock = plant, clock
        self.memories = {i: ServoMemory(i, shafts[i][0]) for i in sorted(set(ids))}
        self.faults = {i: ServoFaults() for i in self.memories}
        self._pending: dict[int, tuple[int, bytes]] = {}  # REG_WRITE's, until ACTION
        self.packets = 0

    def set_errors(self, servo_id: int, error_bits: int) -> None:
        """The servo reports ``error_bits`` from now on; one that overheats, draws too much current
        or is overloaded lets go (torque off), as an STS3215 does."""
        self.faults[servo_id].error_bits = error_bits
        self.memories[servo_id].set("Status", error_bits)
        if error_bits & _UNLOADING_ERRORS:
            self.memories[servo_id].set("Torque_Enable", 0)
            self.plant.torque(servo_id, False)

    def answer(self, packet: Packet) -> bytes:
        """What the servos send back for ``packet`` (nothing: b"")."""
        self.packets += 1
        now = self.clock()
        if packet.servo_id == BROADCAST_ID:
            listeners = [i for i in self.memories if self.faults[i].hears(now)]
        elif packet.servo_id in self.memories and self.faults[packet.servo_id].hears(now):
            listeners = [packet.servo_id]
        else:
            return b""
        handler = {Instruction.PING: self._ping, Instruction.READ: self._read, Instruction.WRITE: self._write,
                   Instruction.REG_WRITE: self._reg_write, Instruction.ACTION: self._action,
                   Instruction.SYNC_WRITE: self._sync_write, Instruction.SYNC_READ: self._sync_read}.get(packet.code)
        if handler is None:
            return b""
        replies = handler(packet, listeners)
        if packet.servo_id == BROADCAST_ID and packet.code not in (Instruction.PING, Instruction.SYNC_READ):
            return b""
        return b"".join(self.faults[i].garble(reply) for i, reply in replies)

    def _status(self, servo_id: int, params: bytes = b"") -> tuple[int, bytes]:
        return servo_id, status_packet(servo_id, self.faults[servo_id].error_bits, params)

    def _refresh(self) -> None:
        for servo_id, (ticks, speed, load) in self.plant.present().items():
            if servo_id in self.memories:
                self.memories[servo_id].show_shaft(ticks, speed, load)

    def _ping(self, packet: Packet, listeners: list[int]) -> list:
        return [self._status(i) for i in listeners]

    def _read(self, packet: Packet, listeners: list[int]) -> list:
        if len(packet.params) != 2:
            return []
        self._refresh()
        replies = []
        for servo_id in listeners:
            data = self.memories[servo_id].read(packet.params[0], packet.params[1])
            if data is not None:
                replies.append(self._status(servo_id, data))
        return replies

    def _apply(self, writes: dict[int, tuple[int, bytes]]) -> list[int]:
        """Carry out WRITEs (servo id -> address, data): the ids that took theirs."""
        goals, done = {}, []
        for servo_id, (address, data) in writes.items():
            memory = self.memories[servo_id]
            changed = memory.write(address, data)
            if changed is None:
                continue
            done.append(servo_id)
            names = {register.name for register in changed}
            if "Torque_Enable" in names:
                self.plant.torque(servo_id, memory.get("Torque_Enable") == 1)
            if names & {"Goal_Position", "Homing_Offset"}:
                goals[servo_id] = memory.goal_shaft_ticks()
        if goals:
            self.plant.set_goals(goals)
        return done

    def _write(self, packet: Packet, listeners: list[int]) -> list:
        if len(packet.params) < 2:
            return []
        address, data = packet.params[0], packet.params[1:]
        return [self._status(i) for i in self._apply(dict.fromkeys(listeners, (address, data)))]

    def _reg_write(self, packet: Packet, listeners: list[int]) -> list:
        if len(packet.params) < 2:
            return []
        for servo_id in listeners:
            self._pending[servo_id] = (packet.params[0], packet.params[1:])
        return [self._status(i) for i in listeners]

    def _action(self, packet: Packet, listeners: list[int]) -> list:
        self._apply({i: self._pending.pop(i) for i in listeners if i in self._pending})
        return [self._status(i) for i in listeners]

    def _sync_write(self, packet: Packet, listeners: list[int]) -> list:
        if len(packet.params) < 2 or packet.params[1] == 0:
            return []
        address, length, groups = packet.params[0], packet.params[1], packet.params[2:]
        step = 1 + length
        writes = {groups[k]: (address, groups[k + 1:k + step]) for k in range(0, len(groups) - step + 1, step)}
        self._apply({i: w for i, w in writes.items() if i in listeners})
        return []

    def _sync_read(self, packet: Packet, listeners: list[int]) -> list:
        if len(packet.params) < 3:
            return []
        address, length = packet.params[0], packet.params[1]
        self._refresh()
        replies = []
        for servo_id in packet.params[2:]:
            data = self.memories[servo_id].read(address, length) if servo_id in listeners else None
            if data is not None:
                replies.append(self._status(servo_id, data))
        return replies
