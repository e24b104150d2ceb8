"""Running the checks against one bridge, one result each; a check never takes the kit down."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from lfp_baxter.drivers.zenoh_remote.conformance.address import parse_bridge_url
from lfp_baxter.drivers.zenoh_remote.conformance.checks import Check, select
from lfp_baxter.drivers.zenoh_remote.conformance.defaults import default_frame_size
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.report import CheckResult
from lfp_baxter.drivers.zenoh_remote.conformance.settings import Settings

if TYPE_CHECKING:
    from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits
    from lfp_baxter.robots.description import RobotDescription


def run_conformance(
    url: str,
    *,
    motion: bool = True,
    gripper: bool = True,
    only: Sequence[str] | None = None,
    settings: Settings | None = None,
    limits: JointLimits | None = None,
    robot: RobotDescription | None = None,
    frame_size: tuple[int, int] | None = None,
    progress: Callable[[CheckResult], None] | None = None,
) -> list[CheckResult]:
    """Run the checks against the bridge at ``url`` and return their results, in CHECKS order.

    ``motion``: False skips MOTION_CHECKS; ``gripper``: False skips GRIPPER_CHECKS (a real
    gripper closes and opens in them). ``only``: run just these checks (names from
    CHECK_NAMES). ``robot``: the robot of the catalogue the bridge serves (default: the one its
    status names). ``limits``: the arm's joint limits the bad commands are built against
    (default: that robot's URDF limits, as the bridges use). ``frame_size``: the camera's (height,
    width) (default: robots/workspace.toml's camera). ``progress`` is called with each result
    as it is known. ValueError for a bad URL or an unknown check name.
    """
    address = parse_bridge_url(url)
    checks = select(only, motion=motion, gripper=gripper)
    if frame_size is None:
        frame_size = default_frame_size()
    kit = Kit(address, url, settings or Settings(), limits, frame_size, robot)
    results = []
    try:
        for check in checks:
            result = run_check(kit, check)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        kit.close()
    return results


def run_check(kit: Kit, check: Check) -> CheckResult:
    """Run ``check`` (opening the kit's link first if none is open): its result, passed or not."""
    kit.current = check.name
    try:
        if kit.link is None:
            kit.open()
        if kit.absent is not None and check.name != "bridge_alive":
            raise Failed(f"not run: {kit.absent}")
        outcome = check.run(kit)
    except Failed as failure:
        outcome = Outcome(failure.measured, failure.detail, passed=False, figures=failure.figures)
    except Exception as error:  # a check never takes the kit down; say what broke
        outcome = Outcome(None, f"kit error: {type(error).__name__}: {error}", passed=False)
    measured = None if outcome.measured is None else float(outcome.measured)
    figures = {name: round(float(value), 6) for name, value in outcome.figures.items()}
    return CheckResult(check.name, outcome.passed, measured, check.unit, check.limit_text(kit.settings),
                       outcome.detail, figures, outcome.skipped)
