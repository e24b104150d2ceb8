"""Recording an SO-101 calibration with a person at the arm, from the bus's own readings.

The procedure (docs/so101.md): torque off; the person puts the arm at a known pose (each joint's
angle there given, zeros by default) and holds it; each servo's Homing_Offset is set so that pose
reads mid-turn (so no joint's range crosses the encoder's 4095 -> 0 seam); the readings there
give each joint's zero; then the person moves each joint through its whole range while the bus is
read, and the lowest and highest readings are its range. Directions are the arm's build (which
way a servo turns for a positive joint angle), given, not measured.
"""

from __future__ import annotations

import select
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TextIO

from lfp_baxter.drivers.so101.calibration import ArmCalibration, JointCalibration
from lfp_baxter.drivers.so101.servo_bus import ServoBus
from lfp_baxter.drivers.so101.sts3215 import REGISTERS, TICKS_PER_TURN, radians_to_ticks

__all__ = ["CalibrationError", "RangeProgress", "center_offsets", "record_calibration", "record_ranges",
           "until_enter"]

_MID_TURN = TICKS_PER_TURN // 2


class CalibrationError(RuntimeError):
    """The recording cannot give a calibration: the message says why and what to do."""


@dataclass(frozen=True)
class RangeProgress:
    """What ``record_ranges`` has seen so far: ticks by servo id."""

    positions: dict[int, int]
    low: dict[int, int]
    high: dict[int, int]
    elapsed_s: float


def center_offsets(bus: ServoBus) -> dict[int, int]:
    """Each servo's Homing_Offset set so that where it is now reads mid-turn (2048), with torque
    off; the offsets written, by id. Present_Position = shaft - Homing_Offset."""
    bus.disable_torque()
    limit = (1 << REGISTERS["Homing_Offset"].sign_bit) - 1
    offsets = {}
    for servo_id, present in bus.read_positions().items():
        shaft = present + bus.read_register(servo_id, "Homing_Offset")
        offset = (shaft - _MID_TURN + TICKS_PER_TURN // 2) % TICKS_PER_TURN - TICKS_PER_TURN // 2
        offsets[servo_id] = max(-limit, min(limit, offset))
        bus.write_register(servo_id, "Homing_Offset", offsets[servo_id])
    return offsets


def record_ranges(bus: ServoBus, keep_going: Callable[[RangeProgress], bool], period_s: float = 0.02,
                  timeout_s: float = 600.0, clock: Callable[[], float] = time.monotonic) -> dict[int, tuple[int, int]]:
    """The lowest and highest reading of each servo while ``keep_going(progress)`` says True
    (asked every ``period_s``), at most ``timeout_s``. A reading that jumps by half a turn or more
    crossed the seam: ``CalibrationError``."""
    start = clock()
    last = bus.read_positions()
    low, high = dict(last), dict(last)
    while clock() - start < timeout_s:
        positions = bus.read_positions()
        for servo_id, ticks in positions.items():
            if abs(ticks - last[servo_id]) >= TICKS_PER_TURN // 2:
                raise CalibrationError(f"servo {servo_id} ({bus.name_of(servo_id)}): its reading jumped from "
                                       f"{last[servo_id]} to {ticks}, across the encoder's seam: center the offsets "
                                       "at the known pose (center_offsets) and record again")
            low[servo_id], high[servo_id] = min(low[servo_id], ticks), max(high[servo_id], ticks)
        last = positions
        if not keep_going(RangeProgress(positions, dict(low), dict(high), clock() - start)):
            break
        time.sleep(period_s)
    return {i: (low[i], high[i]) for i in low}


def record_calibration(bus: ServoBus, directions: Mapping[str, int], ready: Callable[[str], None],
                       keep_going: Callable[[RangeProgress], bool], pose: Mapping[str, float] | None = None,
                       center: bool = True, samples: int = 5) -> ArmCalibration:
    """The calibration of the arm on ``bus`` (every servo named: ``ServoBus(port, {name: id})``).
    ``ready(instruction)`` returns when the person has done it; ``keep_going`` ends the range
    recording (``until_enter()`` on a terminal); ``pose``: each joint's angle (radians) at the known
    pose, 0 where not given; ``center``: set the servos' Homing_Offset there first."""
    names = {servo_id: bus.name_of(servo_id) for servo_id in bus.ids}
    unnamed = [i for i, name in names.items() if name is None]
    if unnamed:
        raise ValueError(f"servos {unnamed} have no joint name: open the bus with {{joint name: id}}")
    pose = dict(pose or {})
    unknown = sorted((set(directions) | set(pose)) - set(names.values()))
    missing = sorted(set(names.values()) - set(directions))
    if unknown or missing:
        raise ValueError(f"directions and pose name the bus's joints {sorted(names.values())}: "
                         f"unknown {unknown}, without a direction {missing}")
    bus.disable_torque()
    ready("put the arm at the known pose and hold it there")
    if center:
        center_offsets(bus)
    readings = [bus.read_positions() for _ in range(samples)]
    at_pose = {i: sum(r[i] for r in readings) / samples for i in names}
    ready("move every joint, one by one, through its whole range")
    ranges = record_ranges(bus, keep_going)
    joints = []
    for servo_id, name in names.items():
        direction = directions[name]
        zero = at_pose[servo_id] - direction * radians_to_ticks(pose.get(name, 0.0))
        if not 0 <= zero < TICKS_PER_TURN:
            raise CalibrationError(f"{name}: its zero lies off the encoder's turn ({zero:.1f} ticks): "
                                   "the pose's angle for it is wrong, or the offsets need centering")
        joints.append(JointCalibration(name, servo_id, round(zero, 2), direction, *ranges[servo_id]))
    return ArmCalibration(tuple(joints))


def until_enter(stdin: TextIO = sys.stdin, out: TextIO = sys.stderr, every_s: float = 0.5):
    """A ``keep_going`` for a terminal: prints the ranges every ``every_s``, False once Enter is pressed."""
    shown = [-every_s]

    def keep_going(progress: RangeProgress) -> bool:
        if progress.elapsed_s - shown[0] >= every_s:
            shown[0] = progress.elapsed_s
            ranges = "  ".join(f"{i}: {progress.low[i]}..{progress.high[i]}" for i in sorted(progress.low))
            print(f"\r{ranges}  (Enter when done)", end="", file=out, flush=True)
        if select.select([stdin], [], [], 0)[0]:
            stdin.readline()
            print(file=out)
            return False
        return True

    return keep_going
