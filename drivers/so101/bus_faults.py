"""What a servo's failure raises: one error naming the servo, the SDK's reason, and the fault's
kind (``drivers.hardware.FAULT_KINDS``) for a ``Hardware.fault()`` to report."""

from __future__ import annotations

from lfp_baxter.core.errors import DriverTimeoutError, RobotFaultError
from lfp_baxter.drivers.hardware import Fault

__all__ = ["ServoFault", "ServoTimeoutError", "servo_label"]


def servo_label(servo_id: int, name: str | None = None) -> str:
    """``servo 6 (gripper)``."""
    return f"servo {servo_id}" + (f" ({name})" if name else "")


class ServoFault(RobotFaultError):
    """Servo ``servo_id`` failed: ``reason`` says how (the SDK's words where it gave some);
    ``fault`` is it as a ``Fault`` of ``kind``: "operator" (an error the servo reports, a missing
    or wrong servo: a person must look), or "transient" (answers lost on the line)."""

    def __init__(self, servo_id: int, reason: str, kind: str, name: str | None = None) -> None:
        self.servo_id, self.reason = servo_id, reason
        self.fault = Fault(f"{servo_label(servo_id, name)}: {reason}", kind)
        super().__init__(str(self.fault))

    @property
    def kind(self) -> str:
        return self.fault.kind


class ServoTimeoutError(ServoFault, DriverTimeoutError):
    """A servo gave no good answer (none, or a corrupt one) in every try its call's bound allowed."""
