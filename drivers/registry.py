"""Choose a robot backend at start-up from a short spec string.

``sim`` (default)      the MuJoCo simulation, real arm motion
``sim+kinematic``     the simulation with the puck placed directly (fast, experiments only)

Backends are imported only when chosen, so callers never pay for (or depend on) the others.
"""

from __future__ import annotations

from drivers.base import RobotDriver

DEFAULT_DRIVER = "sim"
KNOWN_DRIVERS = ("sim", "sim+kinematic")


def open_driver(spec: str = DEFAULT_DRIVER) -> RobotDriver:
    """A configured (not yet connected) driver for ``spec``."""
    if spec in ("sim", "sim+arm", "sim+kinematic"):
        from drivers.mujoco_sim import MujocoSimDriver, SimConfig

        motion = "kinematic" if spec.endswith("+kinematic") else "arm"
        return MujocoSimDriver(SimConfig(motion=motion))
    raise ValueError(f"unknown driver {spec!r}; expected one of: {', '.join(KNOWN_DRIVERS)}")
