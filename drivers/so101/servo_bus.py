"""``ServoBus``: the SO-101's six STS3215 servos through the vendor's SDK (``scservo_sdk``, the
``so101`` extra), unmodified.

Every call is bounded: one try is bounded by the SDK's packet timeout (its ``LATENCY_TIMER``,
16 ms, twice, plus 2 ms and the bytes' time: about 35 ms, the SDK's own figure); a call retries a
missed or corrupt answer while its ``timeout_s`` lasts, ``attempts`` tries at most, then raises
``ServoTimeoutError`` naming the servo. An error a servo reports (overload, overheat, voltage...)
is an operator's ``ServoFault`` at once. After a failed try the port's input is dropped, so a late
answer is never read as the next one. Thread-safe: one transaction at a time.
"""

from __future__ import annotations

import numbers
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from lfp_baxter.core.errors import CommandRefusedError, NotConnectedError
from lfp_baxter.drivers.so101.bus_faults import ServoFault, ServoTimeoutError
from lfp_baxter.drivers.so101.sts3215 import (BAUDRATE, BROADCAST_ID, MODEL_NUMBER, PROTOCOL_END, REGISTERS,
                                              SO101_SERVO_IDS, TICKS_PER_TURN, Register, decode_sign_magnitude,
                                              encode_sign_magnitude, error_names)

__all__ = ["ServoBus", "ServoState"]

#: The registers one sync read of the state covers: Present_Position .. Moving (11 bytes a servo).
_STATE_FIRST, _STATE_LAST = REGISTERS["Present_Position"], REGISTERS["Moving"]


@dataclass(frozen=True)
class ServoState:
    """One servo as a sync read found it, in the registers' units (``sts3215.REGISTERS``)."""

    position: int  # ticks
    speed: int  # ticks/s, signed
    load: int  # 0.1 % of the maximum, signed
    voltage: float  # V
    temperature: int  # degC
    status: int  # the error bits it reports
    moving: bool


def _sdk():
    try:
        import scservo_sdk
    except ImportError as missing:
        raise ImportError("the SO-101's servo bus needs the vendor's SDK: pip install 'lfp-baxter[so101]'") from missing
    return scservo_sdk


class ServoBus:
    """The servos ``ids`` (joint name -> id, the SO-101's by default; or bare ids) on ``port``.
    ``open()`` pings each and checks it is an STS3215; ``close()`` closes the port (torque as it was)."""

    def __init__(self, port: str, ids: Mapping[str, int] | Iterable[int] = SO101_SERVO_IDS,
                 baudrate: int = BAUDRATE, timeout_s: float = 0.2, attempts: int = 3) -> None:
        pairs = [(int(i), name) for name, i in ids.items()] if isinstance(ids, Mapping) else [(int(i), None) for i in ids]
        self._names = dict(pairs)
        if not pairs or len(self._names) != len(pairs) or any(not 0 <= i <= 252 for i in self._names):
            raise ValueError(f"servo ids must be distinct, 0..252, at least one: got {ids!r}")
        if timeout_s <= 0 or attempts < 1:
            raise ValueError(f"a bus needs timeout_s > 0 and attempts >= 1, got {timeout_s}, {attempts}")
        self.port_name, self.baudrate, self.timeout_s, self.attempts = port, baudrate, float(timeout_s), int(attempts)
        self._scs = _sdk()
        self._port = None
        self._packets = self._scs.PacketHandler(PROTOCOL_END)
        self._lock = threading.Lock()

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(sorted(self._names))

    def name_of(self, servo_id: int) -> str | None:
        return self._names.get(servo_id)

    # -- the port -----------------------------------------------------------------------------------
    def open(self) -> ServoBus:
        port = self._scs.PortHandler(self.port_name)
        try:
            opened = port.setBaudRate(self.baudrate)
        except (OSError, ValueError) as problem:  # pyserial's SerialException is an OSError
            raise NotConnectedError(f"servo bus {self.port_name}: cannot open it: {problem}") from problem
        if not opened:
            raise ValueError(f"servo bus {self.port_name}: the SDK does not support {self.baudrate} baud")
        self._port = port
        try:
            for servo_id in self.ids:
                model = self._attempt(servo_id, "ping", lambda i=servo_id: self._packets.ping(self._port, i),
                                      "operator", "check its cable, its power and its id")
                if model != MODEL_NUMBER:
                    self._raise(servo_id, f"model number {model}, not an STS3215's {MODEL_NUMBER}", "operator")
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        with self._lock:
            if self._port is not None and self._port.is_open:
                self._port.closePort()
            self._port = None

    def __enter__(self) -> ServoBus:
        return self.open() if self._port is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- torque ---------------------------------------------------------------------------------
    def enable_torque(self, ids: Iterable[int] | None = None) -> None:
        """Torque on: each servo first gets its present position as its goal, so it holds there."""
        ids = self._known(ids)
        states = self.read_states()
        self.write_goals({i: states[i].position for i in ids})
        for servo_id in ids:
            self.write_register(servo_id, "Torque_Enable", 1)

    def disable_torque(self, ids: Iterable[int] | None = None) -> None:
        """Torque off (limp). With no ids, one broadcast packet (every servo on the bus, the
        quickest), then each servo's Torque_Enable read back."""
        if ids is None:
            self._broadcast_byte(REGISTERS["Torque_Enable"], 0)
            for servo_id in self.ids:
                if self.read_register(servo_id, "Torque_Enable") != 0:
                    self._raise(servo_id, "torque still on after a broadcast to turn it off", "operator")
            return
        for servo_id in self._known(ids):
            self.write_register(servo_id, "Torque_Enable", 0)

    # -- motion -----------------------------------------------------------------------------------
    def write_goals(self, ticks: Mapping[int, int]) -> None:
        """Goal_Position of each servo named, in one sync-write packet (no answer comes back: a
        servo's trouble shows in the next read). Ids unknown or ticks outside 0..4095 are refused
        before anything is written."""
        goals = {}
        for servo_id, value in ticks.items():
            self._known([servo_id])
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
                    0 <= value < TICKS_PER_TURN) or value != int(value):
                raise CommandRefusedError(f"goal of servo {servo_id}: {value!r} is not a position 0..{TICKS_PER_TURN - 1}")
            goals[servo_id] = int(value)
        if not goals:
            return
        register = REGISTERS["Goal_Position"]
        writer = self._scs.GroupSyncWrite(self._open_port(), self._packets, register.address, register.size)
        for servo_id, value in goals.items():
            writer.addParam(servo_id, self._bytes(encode_sign_magnitude(value, register.sign_bit), register.size))
        self._once("sync write of goals", writer.txPacket)

    def read_positions(self) -> dict[int, int]:
        """Present_Position of every servo, ticks by id (a sync read that checks their errors too)."""
        return {i: state.position for i, state in self.read_states().items()}

    def read_states(self) -> dict[int, ServoState]:
        """Every servo's state in one sync read; a servo that reports an error raises its fault."""
        raw = self.sync_read(_STATE_FIRST.address, _STATE_LAST.end - _STATE_FIRST.address)
        states = {}
        for servo_id, data in raw.items():
            value = self._field_reader(data, _STATE_FIRST.address)
            states[servo_id] = ServoState(position=value("Present_Position"), speed=value("Present_Velocity"),
                                          load=value("Present_Load"), voltage=value("Present_Voltage") / 10,
                                          temperature=value("Present_Temperature"), status=value("Status"),
                                          moving=bool(value("Moving")))
            self._check_errors(servo_id, states[servo_id].status)
        return states

    def sync_read(self, address: int, length: int, ids: Iterable[int] | None = None) -> dict[int, bytes]:
        """``length`` bytes from ``address`` of each servo (all by default), in one sync read."""
        ids = self._known(ids)

        def read_all():
            reader = self._scs.GroupSyncRead(self._open_port(), self._packets, address, length)
            for servo_id in ids:
                reader.addParam(servo_id)
            result = reader.txRxPacket()
            # The SDK fills the servos in order and stops at the first that fails: that one is
            # the first whose data is short (a fresh reader's data starts empty). An answer of
            # another length (a stray packet of that servo's) is as bad as a corrupt one.
            short = [i for i in ids if len(reader.data_dict[i]) != length]
            if short and result == self._scs.COMM_SUCCESS:
                result = self._scs.COMM_RX_CORRUPT
            return {i: bytes(reader.data_dict[i]) for i in ids}, result, 0, (short or ids)[0]

        return self._attempt(None, "sync read", read_all, "transient")

    # -- single registers ---------------------------------------------------------------------------
    def read_register(self, servo_id: int, name: str) -> int:
        register = REGISTERS[name]
        self._known([servo_id])

        def read():
            data, result, error = self._packets.readTxRx(self._open_port(), servo_id, register.address, register.size)
            if result == self._scs.COMM_SUCCESS and len(data) != register.size:
                result = self._scs.COMM_RX_CORRUPT
            return data, result, error

        data = self._attempt(servo_id, f"read of {name}", read, "transient")
        return self._field_reader(bytes(data), register.address)(name)

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        """Write one register and wait for the servo's answer. EEPROM registers (``eeprom``) are
        written between Lock 0 and Lock 1, as the servo keeps them only so."""
        register = REGISTERS[name]
        self._known([servo_id])
        if register.access != "RW":
            raise CommandRefusedError(f"{name} is read-only")
        try:
            raw = encode_sign_magnitude(value, register.sign_bit) if register.sign_bit is not None else int(value)
        except (TypeError, ValueError):
            raw = -1
        if not 0 <= raw < 1 << 8 * register.size:
            raise CommandRefusedError(f"{name} of servo {servo_id}: {value!r} does not fit the register")

        def write():
            return None, *self._packets.writeTxRx(self._open_port(), servo_id, register.address, register.size,
                                                  self._bytes(raw, register.size))

        if not register.eeprom:
            self._attempt(servo_id, f"write of {name}", write, "transient")
            return
        self.write_register(servo_id, "Lock", 0)
        try:
            self._attempt(servo_id, f"write of {name}", write, "transient")
        finally:
            self.write_register(servo_id, "Lock", 1)

    # -- the machinery --------------------------------------------------------------------------------
    def _known(self, ids: Iterable[int] | None) -> list[int]:
        if ids is None:
            return list(self.ids)
        ids = list(ids)
        unknown = [i for i in ids if i not in self._names]
        if unknown:
            raise CommandRefusedError(f"servo {unknown} is not on this bus (it has {list(self.ids)})")
        return ids

    def _open_port(self):
        if self._port is None:
            raise NotConnectedError(f"servo bus {self.port_name} is not open")
        return self._port

    @staticmethod
    def _bytes(raw: int, size: int) -> list[int]:
        return list(raw.to_bytes(size, "little"))

    @staticmethod
    def _field_reader(data: bytes, start: int):
        def value(name: str) -> int:
            register: Register = REGISTERS[name]
            raw = int.from_bytes(data[register.address - start:register.end - start], "little")
            return raw if register.sign_bit is None else decode_sign_magnitude(raw, register.sign_bit)
        return value

    def _raise(self, servo_id: int, reason: str, kind: str, timeout: bool = False):
        error = ServoTimeoutError if timeout else ServoFault
        raise error(servo_id, reason, kind, self._names.get(servo_id))

    def _check_errors(self, servo_id: int, error: int) -> None:
        if error:
            self._raise(servo_id, f"reports {', '.join(error_names(error))} (error bits 0x{error:02x}): "
                        "let it cool, check its load and supply, then power it again", "operator")

    def _drop_input(self) -> None:
        port = self._open_port()
        port.is_using = False
        port.ser.reset_input_buffer()

    def _once(self, what: str, send) -> None:
        """A packet that gets no answer (sync write, broadcast): sent once, its sending checked."""
        with self._lock:
            port = self._open_port()
            try:
                result = send()
            except OSError as problem:
                raise NotConnectedError(f"servo bus {self.port_name}: lost: {problem}") from problem
            finally:
                port.is_using = False
        if result != self._scs.COMM_SUCCESS:
            raise NotConnectedError(f"servo bus {self.port_name}: {what} failed: {self._packets.getTxRxResult(result)}")

    def _broadcast_byte(self, register: Register, value: int) -> None:
        self._once(f"broadcast of {register.name}", lambda: self._packets.writeTxOnly(
            self._open_port(), BROADCAST_ID, register.address, 1, [value]))

    def _attempt(self, servo_id: int | None, what: str, transaction, kind: str, advice: str = ""):
        """Run ``transaction`` (-> value, SDK result, error byte[, failed id]) until an answer comes
        or the bound is spent; then the failure, of ``kind``, naming the servo. The port's input
        is dropped before each try: an answer that came too late for the one before is not taken
        for this one's."""
        deadline = time.monotonic() + self.timeout_s
        for attempt in range(1, self.attempts + 1):
            with self._lock:
                try:
                    self._drop_input()
                    value, result, error, *failed = transaction()
                except IndexError:  # the SDK indexing an answer shorter than it asked for
                    value, result, error, failed = None, self._scs.COMM_RX_CORRUPT, 0, []
                except OSError as problem:  # pyserial's SerialException: the adapter went away
                    raise NotConnectedError(f"servo bus {self.port_name}: lost: {problem}") from problem
                if result != self._scs.COMM_SUCCESS:
                    self._drop_input()
            if result == self._scs.COMM_SUCCESS:
                if servo_id is not None:
                    self._check_errors(servo_id, error)
                return value
            culprit = failed[0] if failed else servo_id
            if time.monotonic() >= deadline:
                break
        reason = f"no good answer to a {what} in {attempt} tries: {self._packets.getTxRxResult(result)}"
        self._raise(culprit, reason + (f"; {advice}" if advice else ""), kind, timeout=True)
