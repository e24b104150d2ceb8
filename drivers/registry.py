"""Choose a robot backend at start-up from a short spec string.

``sim`` (default)        the MuJoCo simulation: real arm motion, the arm removed from the
                         robot's images by the robot model and the calibrated camera
``sim+kinematic``        the puck placed directly, no arm motion (fast, experiments only)
``sim+robot-hidden``     the robot hidden by the renderer instead of removed: the oracle that
                         arm removal is checked against (combines with ``+kinematic``)
``sim+perturb=NAME``     the simulated world changed one way (light, table, puck, a distractor,
                         image noise or blur, the human's sleeve, the camera moved): the names
                         in ``drivers/mujoco_sim/perturbations.py``; combines with the others.
                         Also parametric (``light=0.6``, ``noise=4``, ``camera-tilt=2``, ...) and
                         several at once, joined by commas: ``sim+perturb=light=0.6,noise=8,camera-moved``
                         (at most one ``perturb=``; the syntax: that module's docstring)
``zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]``  a Baxter (or ``lfp bridge``) behind a Zenoh
                         bridge listening at tcp/HOST:PORT, robot id ``baxter`` unless given;
                         ``config``: a whole Zenoh JSON5 config instead (TLS, access control;
                         docs/zenoh_protocol.md)

Backends are imported only when chosen, so callers never pay for (or depend on) the others.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from drivers.base import RobotDriver

DEFAULT_DRIVER = "sim"
KNOWN_DRIVERS = ("sim", "sim+kinematic", "sim+robot-hidden", "sim+kinematic+robot-hidden",
                 "sim+perturb=NAME[,NAME|KIND=VALUE...]", "zenoh://HOST:PORT[/ROBOT_ID]")
_SIM_OPTIONS = {"arm", "kinematic", "robot-hidden"}


def open_driver(spec: str = DEFAULT_DRIVER, calibration_dir: str | Path | None = None,
                operator: Callable[[str], None] | None = None) -> RobotDriver:
    """A configured (not yet connected) driver for ``spec``.

    ``calibration_dir``: a camera calibration written by ``lfp calibrate``; without one the
    simulation calibrates its camera when it connects. ``operator``: asked (with what to do) when
    a real robot needs a person, e.g. to clear the table for the empty scene; the sim needs none.
    """
    if spec.startswith("zenoh://"):
        from drivers.zenoh_remote.driver import ZenohConfig, ZenohDriver

        location, _, query = spec.removeprefix("zenoh://").partition("?")
        address, _, robot_id = location.partition("/")
        options = dict(part.partition("=")[::2] for part in query.split("&") if part)
        if not address or ":" not in address or set(options) - {"config"}:
            raise ValueError(f"bad driver {spec!r}; expected zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]")
        return ZenohDriver(ZenohConfig(
            robot_id=robot_id or "baxter", endpoint=f"tcp/{address}",
            zenoh_config_file=Path(options["config"]) if "config" in options else None,
            calibration_dir=Path(calibration_dir) if calibration_dir is not None else None, operator=operator))
    backend, *options = spec.split("+")
    if backend == "sim":
        perturbations = [o.partition("=")[2] for o in options if o.startswith("perturb=")]
        options = [o for o in options if not o.startswith("perturb=")]
        if len(perturbations) > 1 or "" in perturbations:
            raise ValueError(f"bad sim options in {spec!r}: at most one perturb=NAME, with a name "
                             "(several perturbations: perturb=A,B,C)")
        unknown = set(options) - _SIM_OPTIONS
        if unknown or {"arm", "kinematic"} <= set(options):
            raise ValueError(f"bad sim options in {spec!r}; expected any of: {', '.join(KNOWN_DRIVERS)}")
        from drivers.mujoco_sim import MujocoSimDriver, SimConfig

        return MujocoSimDriver(SimConfig(
            motion="kinematic" if "kinematic" in options else "arm",
            robot_images="hidden" if "robot-hidden" in options else "removed",
            calibration_dir=Path(calibration_dir) if calibration_dir is not None else None,
            perturbation=perturbations[0] if perturbations else None,
        ))
    raise ValueError(f"unknown driver {spec!r}; expected one of: {', '.join(KNOWN_DRIVERS)}")
