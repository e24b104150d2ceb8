"""Open the robot a driver spec names (``lfp_baxter.core.driver_spec``): the composition of a backend.

Backends are imported only when chosen, so callers never pay for (or depend on) the others.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from lfp_baxter.core.driver_spec import DEFAULT_DRIVER, KNOWN_DRIVERS, SimSpec, ZenohSpec, parse_driver_spec
from lfp_baxter.drivers.driver_interface import RobotDriver

__all__ = ["DEFAULT_DRIVER", "KNOWN_DRIVERS", "open_driver"]


def open_driver(spec: str | SimSpec | ZenohSpec = DEFAULT_DRIVER, calibration_dir: str | Path | None = None,
                operator: Callable[[str], None] | None = None) -> RobotDriver:
    """A configured (not yet connected) driver for ``spec`` (a string or a parsed spec).

    ``calibration_dir``: a camera calibration written by ``lfp calibrate``; without one the
    simulation calibrates its camera when it connects. ``operator``: asked (with what to do) when
    a real robot needs a person, e.g. to clear the table for the empty scene; the sim needs none.
    """
    parsed = parse_driver_spec(spec)
    calibration = Path(calibration_dir) if calibration_dir is not None else None
    if isinstance(parsed, ZenohSpec):  # each backend imported here, when chosen (see above)
        from lfp_baxter.drivers.zenoh_remote.client.driver import ZenohConfig, ZenohDriver

        return ZenohDriver(ZenohConfig.from_spec(parsed, calibration_dir=calibration, operator=operator))
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    return MujocoSimDriver(SimConfig(motion=parsed.motion, robot_images=parsed.robot_images,
                                     calibration_dir=calibration, perturbation=parsed.perturbation,
                                     robot=parsed.robot))
