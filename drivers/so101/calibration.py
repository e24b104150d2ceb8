"""The SO-101's calibration: per servo the tick reading at its joint's zero, the direction its
ticks run in, and the range of motion; joint radians <-> ticks (4096 a turn); the JSON file.

The gripper is a joint like the others: its zero is the closed jaw, its angle the jaw's opening.
Goals outside a joint's calibrated range are refused (``CommandRefusedError``) before anything is
written to the bus. Recording one with a person at the arm: ``calibration_recording``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.core.atomic_files import write_json_atomic
from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.core.json_files import read_json_object
from lfp_baxter.drivers.so101.sts3215 import TICKS_PER_TURN, radians_to_ticks, ticks_to_radians

__all__ = ["CALIBRATION_FORMAT", "CALIBRATION_VERSION", "ArmCalibration", "CalibrationFileError", "JointCalibration",
           "read_calibration", "write_calibration"]

CALIBRATION_FORMAT = "lfp_baxter.so101.calibration"
#: The file's layout; a file of another version is refused, never guessed at.
CALIBRATION_VERSION = 1
_FIELDS = ("id", "zero_ticks", "direction", "min_ticks", "max_ticks")


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used: the message names the file and the field."""


@dataclass(frozen=True)
class JointCalibration:
    """Servo ``servo_id`` drives joint ``name``: it reads ``zero_ticks`` at the joint's zero,
    its ticks grow with the joint's angle (``direction`` +1) or against it (-1), and the joint
    moves between ``min_ticks`` and ``max_ticks`` (readings, min <= max, on one turn: no seam)."""

    name: str
    servo_id: int
    zero_ticks: float
    direction: int
    min_ticks: int
    max_ticks: int

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError(f"{self.name}: direction is +1 or -1, got {self.direction!r}")
        if not 0 <= self.min_ticks <= self.max_ticks < TICKS_PER_TURN:
            raise ValueError(f"{self.name}: the range {self.min_ticks}..{self.max_ticks} is not 0 <= min <= max "
                             f"< {TICKS_PER_TURN}")
        if not 0 <= self.zero_ticks < TICKS_PER_TURN:
            raise ValueError(f"{self.name}: zero_ticks {self.zero_ticks} is not a reading 0..{TICKS_PER_TURN - 1}")

    def to_radians(self, ticks: float) -> float:
        """The joint's angle at a reading."""
        return self.direction * ticks_to_radians(ticks - self.zero_ticks)

    def to_ticks(self, radians: float) -> int:
        """The reading at the joint's angle ``radians``; refused outside the calibrated range."""
        exact = self.zero_ticks + self.direction * radians_to_ticks(radians)
        if not math.isfinite(exact) or not self.min_ticks - 0.5 <= exact <= self.max_ticks + 0.5:
            low, high = sorted((self.to_radians(self.min_ticks), self.to_radians(self.max_ticks)))
            raise CommandRefusedError(f"{self.name}: {radians!r} rad is outside its calibrated range "
                                      f"{low:.4f}..{high:.4f} rad")
        return min(self.max_ticks, max(self.min_ticks, round(exact)))

    @property
    def range_radians(self) -> tuple[float, float]:
        """The joint's calibrated range, low to high."""
        return tuple(sorted((self.to_radians(self.min_ticks), self.to_radians(self.max_ticks))))


@dataclass(frozen=True)
class ArmCalibration:
    """The arm's joints, by name in bus order."""

    joints: tuple[JointCalibration, ...]

    def __post_init__(self) -> None:
        names, ids = [j.name for j in self.joints], [j.servo_id for j in self.joints]
        if len(set(names)) != len(names) or len(set(ids)) != len(ids):
            raise ValueError(f"a calibration names each joint and servo once: joints {names}, servos {ids}")

    def joint(self, name: str) -> JointCalibration:
        for joint in self.joints:
            if joint.name == name:
                return joint
        raise KeyError(f"no joint {name!r} in the calibration (it has {[j.name for j in self.joints]})")

    def to_radians(self, ticks: Mapping[int, float]) -> dict[str, float]:
        """Joint angles by name from readings by servo id (every calibrated servo)."""
        return {j.name: j.to_radians(ticks[j.servo_id]) for j in self.joints}

    def to_ticks(self, radians: Mapping[str, float]) -> dict[int, int]:
        """Goals by servo id for the joints named; any joint outside its range refuses them all."""
        unknown = sorted(set(radians) - {j.name for j in self.joints})
        if unknown:
            raise CommandRefusedError(f"no joint {unknown} in the calibration")
        return {self.joint(name).servo_id: self.joint(name).to_ticks(angle) for name, angle in radians.items()}

    def as_json(self) -> dict:
        return {"format": CALIBRATION_FORMAT, "version": CALIBRATION_VERSION, "ticks_per_turn": TICKS_PER_TURN,
                "joints": {j.name: {"id": j.servo_id, "zero_ticks": j.zero_ticks, "direction": j.direction,
                                    "min_ticks": j.min_ticks, "max_ticks": j.max_ticks} for j in self.joints}}


def write_calibration(path: str | Path, calibration: ArmCalibration) -> Path:
    """Write the calibration to ``path`` atomically (a reader sees the old file or the new)."""
    return write_json_atomic(path, calibration.as_json(), allow_nan=False)


def read_calibration(path: str | Path) -> ArmCalibration:
    """The calibration in ``path``; ``CalibrationFileError`` naming the file and field if it is not one."""
    data = read_json_object(Path(path), CalibrationFileError)

    def fail(field: str, problem: str):
        raise CalibrationFileError(f"{path}: {field}: {problem}")

    if data.get("format") != CALIBRATION_FORMAT:
        fail("format", f"{data.get('format')!r}, not {CALIBRATION_FORMAT!r}: not an SO-101 calibration")
    if data.get("version") != CALIBRATION_VERSION:
        fail("version", f"{data.get('version')!r}; this code reads version {CALIBRATION_VERSION}: record it again")
    if data.get("ticks_per_turn") != TICKS_PER_TURN:
        fail("ticks_per_turn", f"{data.get('ticks_per_turn')!r}, not the STS3215's {TICKS_PER_TURN}")
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        fail("joints", "missing or empty (an object of joint name -> its calibration)")
    parsed = []
    for name, fields in joints.items():
        if not isinstance(fields, dict):
            fail(f"joints.{name}", "not an object")
        missing = [f for f in _FIELDS if f not in fields]
        if missing:
            fail(f"joints.{name}.{missing[0]}", "missing")
        for field in _FIELDS:
            value = fields[field]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    field != "zero_ticks" and int(value) != value):
                fail(f"joints.{name}.{field}", f"{value!r} is not {'a number' if field == 'zero_ticks' else 'an integer'}")
        try:
            parsed.append(JointCalibration(name, int(fields["id"]), float(fields["zero_ticks"]), int(fields["direction"]),
                                           int(fields["min_ticks"]), int(fields["max_ticks"])))
        except ValueError as problem:
            fail(f"joints.{name}", str(problem).removeprefix(f"{name}: "))
    try:
        return ArmCalibration(tuple(parsed))
    except ValueError as problem:
        fail("joints", str(problem))
