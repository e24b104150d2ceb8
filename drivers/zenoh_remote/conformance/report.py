"""A check's result and the plain-text table ``lfp bridge-check`` prints."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

LIMIT_WIDTH = 32  # the limit column: the longest limit text fits


@dataclass(frozen=True)
class CheckResult:
    """One check: passed or not, the figure measured (None if none could be), the limit, why, and
    the other figures it measured, by name with their unit (``rms_rad``, ``start_s``)."""

    name: str
    passed: bool
    measured: float | None
    unit: str
    limit: str
    detail: str
    figures: dict[str, float] = field(default_factory=dict)
    skipped: bool = False  # the check does not apply to the bridge's robot (``detail`` says why)

    def measured_text(self) -> str:
        if self.measured is None:
            return "-"
        return f"{self.measured:.3g} {self.unit}".strip()

    @property
    def verdict(self) -> str:
        return "SKIP" if self.skipped else "PASS" if self.passed else "FAIL"

    def to_dict(self) -> dict:
        return asdict(self)


def format_table(results: Sequence[CheckResult]) -> str:
    """The results as a plain-text table: check, result, measured, limit, detail."""
    return "\n".join([table_header(), *(format_row(r) for r in results)])


def table_header() -> str:
    return f"{'check':26s} {'result':6s} {'measured':>12s}  {'limit':{LIMIT_WIDTH}s} detail"


def format_row(result: CheckResult) -> str:
    detail = " ".join(result.detail.split())
    if len(detail) > 240:
        detail = detail[:237] + "..."
    return (f"{result.name:26s} {result.verdict:6s} {result.measured_text():>12s}  "
            f"{result.limit:{LIMIT_WIDTH}s} {detail}")
