"""Plain data that crosses the driver interface: states, commands and outcomes.

No simulator or transport types appear here, so the learning side (``lfp/``), the drivers and
remote peers share them without importing MuJoCo or Zenoh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lfp_baxter.core.grid import Action, Cell

__all__ = ["ActionOutcome", "EmptyScene", "GripperCommand", "JointState", "JointTrajectory", "Observation",
           "TableSighting", "ViewCheck"]


def _as_float_array(name: str, values, shape=None) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if shape is not None and array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return array


@dataclass(frozen=True)
class JointState:
    """Measured joint positions and velocities at ``stamp`` (seconds on the driver's clock)."""

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    stamp: float

    def __post_init__(self) -> None:
        n = len(self.names)
        object.__setattr__(self, "position", _as_float_array("position", self.position, (n,)))
        object.__setattr__(self, "velocity", _as_float_array("velocity", self.velocity, (n,)))

    def select(self, names) -> np.ndarray:
        index = {name: i for i, name in enumerate(self.names)}
        missing = [name for name in names if name not in index]
        if missing:
            raise KeyError(f"joint state has no joints {missing}")
        return self.position[[index[name] for name in names]]


@dataclass(frozen=True)
class ViewCheck:
    """What the robot checked of its room in one view, and what it corrected since the view before.

    ``camera_residual_px``: how far (median, image pixels) the grid's lines lie from where the
    camera pose the robot now holds puts them (None: not checked). ``light``: the room's light now
    as a share of the light at calibration, per RGB channel, measured on the empty table's pixels
    (None: not measured). ``corrections``: each correction made (plain data: its ``kind``, e.g.
    "camera-pose" or "background", and its size), oldest first.
    """

    camera_residual_px: float | None = None
    light: tuple[float, float, float] | None = None
    corrections: tuple[dict, ...] = ()

    def to_dict(self) -> dict:
        return {"camera_residual_px": self.camera_residual_px,
                "light": None if self.light is None else [float(v) for v in self.light],
                "corrections": [dict(c) for c in self.corrections]}


@dataclass(frozen=True)
class Observation:
    """What the robot sees and feels at one instant.

    ``image`` is the overhead RGB image (H x W x 3, uint8) as the robot's pipeline produces it: with
    the robot's own arm removed. ``raw_image``, where the backend keeps it, is the camera's frame
    before removal (for debugging and recordings). ``stamp`` is the capture time on the driver's clock.
    ``check``: the camera's pose and the room's light as the robot checked them in this view.
    """

    image: np.ndarray
    stamp: float
    joint_state: JointState
    raw_image: np.ndarray | None = None
    check: ViewCheck | None = None  # what the robot checked of its room in this view (None: nothing)

    def __post_init__(self) -> None:
        _check_image("image", self.image)
        if self.raw_image is not None:
            _check_image("raw_image", self.raw_image)


@dataclass(frozen=True)
class TableSighting:
    """One look at the table by a robot watching a person demonstrate (``lfp_baxter.core.robot.TableWatcher``).

    ``observation`` is the robot's image as ``observe()`` gives it; ``changed_px`` how many of its
    pixels differ from the empty scene of the robot's calibration, ``moved_px`` how many from the
    frame of the watcher's previous look (-1: none before); ``hand_in_view`` whether more has
    changed than the puck alone could (a hand, an arm); ``puck_cell`` the cell the puck is seen in
    (None: not found, or more than one puck-like blob; ``puck_detail`` says which), ``puck_xy`` its
    position on the table (base frame, metres).
    """

    observation: Observation
    changed_px: int
    moved_px: int
    hand_in_view: bool
    puck_cell: Cell | None
    puck_xy: tuple[float, float] | None
    puck_detail: str


@dataclass(frozen=True)
class EmptyScene:
    """The workspace with the arm clear of the camera's view and nothing on the table.

    ``grid_image`` is what the grid is found in to calibrate the camera: the sharpest still the
    backend can give (the simulation renders it 4x multisampled, as a lens blurs edges; a real
    camera would average frames). ``background`` is the same scene as the camera's ordinary
    frames show it: what arm removal puts where the robot was.
    """

    grid_image: np.ndarray
    background: np.ndarray
    stamp: float

    def __post_init__(self) -> None:
        _check_image("grid_image", self.grid_image)
        _check_image("background", self.background)
        if self.grid_image.shape != self.background.shape:
            raise ValueError(f"grid_image {self.grid_image.shape} and background {self.background.shape} differ in size")


def _check_image(name: str, image) -> None:
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        shape = getattr(image, "shape", None)
        raise ValueError(f"{name} must be H x W x 3 uint8, got {shape} {getattr(image, 'dtype', type(image).__name__)}")


@dataclass(frozen=True)
class JointTrajectory:
    """A timed joint trajectory, as a FollowJointTrajectory goal carries it.

    ``times`` start at 0 and increase strictly; ``positions``, ``velocities`` and ``accelerations``
    are (len(times), len(joint_names)).
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __post_init__(self) -> None:
        times = _as_float_array("times", self.times)
        if times.ndim != 1 or len(times) < 1:
            raise ValueError("times must be a non-empty 1-D array")
        if abs(times[0]) > 1e-9 or np.any(np.diff(times) <= 0):
            raise ValueError("times must start at 0 and increase strictly")
        shape = (len(times), len(self.joint_names))
        object.__setattr__(self, "times", times)
        for name in ("positions", "velocities", "accelerations"):
            object.__setattr__(self, name, _as_float_array(name, getattr(self, name), shape))

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def sample(self, t: float) -> np.ndarray:
        """Positions at time ``t`` (linear between points, held after the end)."""
        t = min(max(t, 0.0), self.duration)
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        if i >= len(self.times) - 1:
            return self.positions[-1].copy()
        t0, t1 = self.times[i], self.times[i + 1]
        w = (t - t0) / (t1 - t0)
        return (1.0 - w) * self.positions[i] + w * self.positions[i + 1]


@dataclass(frozen=True)
class GripperCommand:
    """Open or close the gripper. ``position`` in [0 (closed), 1 (open)]."""

    position: float

    def __post_init__(self) -> None:
        if not (isinstance(self.position, (int, float)) and math.isfinite(self.position)):
            raise ValueError(f"gripper position must be a finite number, got {self.position!r}")
        if not 0.0 <= self.position <= 1.0:
            raise ValueError(f"gripper position must lie in [0, 1], got {self.position}")

    @property
    def closed(self) -> bool:
        return self.position < 0.5


@dataclass(frozen=True)
class ActionOutcome:
    """The result of one grid action: where the puck was, where it is, and whether it moved."""

    action: Action
    start: Cell
    cell: Cell
    moved: bool
    duration_s: float = 0.0  # robot time the action took (simulated or real)
    detail: dict = field(default_factory=dict)

    @property
    def blocked(self) -> bool:
        return not self.moved

    @classmethod
    def off_the_grid(cls, action: Action, cell: Cell) -> "ActionOutcome":
        """A move off the grid: blocked, nothing moves (every backend answers it the same)."""
        return cls(action, cell, cell, moved=False, duration_s=0.0,
                   detail={"reason": f"{action.value} from {cell} leaves the grid"})
