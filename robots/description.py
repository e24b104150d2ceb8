"""A robot of the catalogue: ``robots/<name>/robot.toml`` (+ ``arm_limits.toml``, + its workspace
file), read into a typed, frozen ``RobotDescription``.

``load_robot(name)`` reads one (Baxter by default), ``robot_names()`` lists the folders that hold
a ``robot.toml``. Every error names the file and the field. Only numpy and the standard library:
the bridge's install (no MuJoCo, no pinocchio, no URDF) reads its robot here. The URDF's model
built from a description: ``lfp_baxter.robots.robot_model``. The format: docs/architecture.md
"Adding a robot".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from lfp_baxter.robots.workspace import Workspace, load_workspace, read_toml

__all__ = ["CATALOGUE_DIR", "DEFAULT_ROBOT", "IK_ORIENTATIONS", "Base", "RobotDescription", "load_robot", "load_robot_file",
           "read_arm_limits", "robot_names"]

CATALOGUE_DIR = Path(__file__).resolve().parent
DEFAULT_ROBOT = "baxter"
ROBOT_FILE = "robot.toml"
ARM_LIMITS_FILE = "arm_limits.toml"
IK_ORIENTATIONS = ("full", "down-axis")  # [ik] orientation's values, the default first


@dataclass(frozen=True)
class Base:
    """The robot's URDF root frame in the world (the workspace's frame): a position and a yaw."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0

    @property
    def is_identity(self) -> bool:
        return self.yaw_deg == 0.0 and not any(self.position_m)

    @property
    def rotation(self) -> np.ndarray:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z), MuJoCo's order."""
        half = math.radians(self.yaw_deg) / 2.0
        return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])

    def to_world(self, points) -> np.ndarray:
        """Points given in the robot's root frame (... x 3), in the world frame."""
        return np.asarray(points, dtype=float) @ self.rotation.T + np.asarray(self.position_m)


@dataclass(frozen=True)
class RobotDescription:
    """What the code knows of a robot, all of it from its folder (the fields of robot.toml)."""

    name: str
    title: str
    folder: Path
    urdf: str  # path inside example-robot-data's robots/ folder
    workspace_file: Path
    base: Base
    arm_joints: tuple[str, ...]
    acceleration_rad_s2: float
    jerk_rad_s3: float
    servo_kp: tuple[float, ...]  # per arm joint
    ik_posture: tuple[float, ...]
    clear_posture: tuple[float, ...]
    held: tuple[tuple[str, float], ...]  # joints outside the arm held still, in the file's order
    held_servo_kp: tuple[float, ...]  # per held joint
    ik_frame: str
    tcp_offset_m: tuple[float, float, float]
    grasp_rotation: tuple[tuple[float, float, float], ...]  # rows, world frame
    posture_cost: float
    gripper_joints: tuple[str, ...]
    gripper_open: float
    gripper_closed: float
    gripper_kp: float
    arm_limits: tuple[tuple[str, float, float, float], ...]  # (joint, lower, upper, velocity), arm order
    collision_model_file: Path | None  # the bridge's safety envelope's capsules; None: none
    # [ik] orientation: "full" (the frame's whole rotation is grasp_rotation) or "down-axis" (only
    # its z, the approach axis, is grasp_rotation's third column; the turn about it is free)
    ik_orientation: str = IK_ORIENTATIONS[0]
    # [silhouette] cell_m: the arm mask's meshes simplified by vertex clustering in cubes this big
    # (lfp_baxter.robots.mesh_simplification); None: the meshes as the URDF ships them
    silhouette_cell_m: float | None = None

    @property
    def held_joints(self) -> dict[str, float]:
        return dict(self.held)

    def shipped_limits(self, joints=None) -> dict[str, tuple[float, float, float]]:
        """(lower, upper, velocity) of ``joints`` (default: the arm's) from arm_limits.toml."""
        if joints is None:
            return {j: (lo, hi, v) for j, lo, hi, v in self.arm_limits}
        return read_arm_limits(self.arm_limits_file, tuple(joints))

    @property
    def arm_limits_file(self) -> Path:
        return self.folder / ARM_LIMITS_FILE

    @property
    def robot_file(self) -> Path:
        return self.folder / ROBOT_FILE

    def workspace(self) -> Workspace:
        return load_workspace(self.workspace_file)


def robot_names(catalogue: Path = CATALOGUE_DIR) -> tuple[str, ...]:
    """The robots of the catalogue: the folders of ``catalogue`` that hold a robot.toml."""
    return tuple(sorted(p.parent.name for p in Path(catalogue).glob(f"*/{ROBOT_FILE}")))


def load_robot(name: str = DEFAULT_ROBOT, catalogue: Path = CATALOGUE_DIR) -> RobotDescription:
    """The robot ``name`` of the catalogue; ValueError listing the known ones for another name."""
    known = robot_names(catalogue)
    if name not in known:
        raise ValueError(f"unknown robot {name!r}; the catalogue ({catalogue}) holds: {', '.join(known) or 'none'}")
    return _load_cached(Path(catalogue) / name / ROBOT_FILE, Path(catalogue))


@lru_cache(maxsize=16)
def _load_cached(path: Path, catalogue: Path) -> RobotDescription:
    return load_robot_file(path, catalogue)


def load_robot_file(path: str | Path, catalogue: Path = CATALOGUE_DIR) -> RobotDescription:
    """The description in ``path`` (a robot.toml; its arm_limits.toml beside it; its workspace
    file relative to ``catalogue``, or an absolute path)."""
    path = Path(path).resolve()
    raw = _Fields(read_toml(path, "robot description"), path)
    folder = path.parent
    arm = raw.table("arm")
    joints = raw.names(arm, "arm.joints")
    n = len(joints)
    postures = raw.table("postures")
    held_table, held_kp = raw.table("held", required=False), raw.table("held_servo_kp", required=False)
    if set(held_kp) != set(held_table):
        raw.fail("held_servo_kp", f"must give a gain for exactly the joints of [held] ({sorted(held_table)}), "
                                  f"got {sorted(held_kp)}")
    held = tuple((str(j), raw.number(held_table, f"held.{j}", j)) for j in held_table)
    ik, gripper = raw.table("ik"), raw.table("gripper")
    rotation = np.asarray(raw.vector(ik, "ik.grasp_rotation", 9, nested=True)).reshape(3, 3)
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raw.fail("ik.grasp_rotation", "must be a rotation matrix (orthonormal rows, determinant +1)")
    base = raw.table("base", required=False)
    collision = raw.data.get("collision_model")
    silhouette = raw.table("silhouette", required=False)
    description = RobotDescription(
        name=raw.text(raw.data, "name"),
        title=raw.text(raw.data, "title"),
        folder=folder,
        urdf=raw.text(raw.data, "urdf"),
        workspace_file=_workspace_file(raw, Path(catalogue)),
        base=Base(tuple(raw.vector(base, "base.position_m", 3, default=(0.0, 0.0, 0.0))),
                  raw.number(base, "base.yaw_deg", "yaw_deg", default=0.0)),
        arm_joints=joints,
        acceleration_rad_s2=raw.number(arm, "arm.acceleration_rad_s2", positive=True),
        jerk_rad_s3=raw.number(arm, "arm.jerk_rad_s3", positive=True),
        servo_kp=tuple(raw.vector(arm, "arm.servo_kp", n, positive=True)),
        ik_posture=tuple(raw.vector(postures, "postures.ik", n)),
        clear_posture=tuple(raw.vector(postures, "postures.clear", n)),
        held=held,
        held_servo_kp=tuple(raw.number(held_kp, f"held_servo_kp.{j}", j, positive=True) for j, _ in held),
        ik_frame=raw.text(ik, "ik.frame"),
        tcp_offset_m=tuple(raw.vector(ik, "ik.tcp_offset_m", 3)),
        grasp_rotation=tuple(tuple(float(v) for v in row) for row in rotation),
        posture_cost=raw.number(ik, "ik.posture_cost", positive=True),
        gripper_joints=raw.names(gripper, "gripper.joints"),
        gripper_open=raw.number(gripper, "gripper.open"),
        gripper_closed=raw.number(gripper, "gripper.closed"),
        gripper_kp=raw.number(gripper, "gripper.kp", positive=True),
        arm_limits=tuple((j, *limits) for j, limits in read_arm_limits(folder / ARM_LIMITS_FILE, joints).items()),
        collision_model_file=None if collision is None else folder / raw.text(raw.data, "collision_model"),
        ik_orientation=raw.choice(ik, "ik.orientation", IK_ORIENTATIONS, default=IK_ORIENTATIONS[0]),
        silhouette_cell_m=raw.number(silhouette, "silhouette.cell_m", positive=True) if "cell_m" in silhouette else None,
    )
    if description.name != folder.name:
        raw.fail("name", f"must be the folder's name {folder.name!r}, got {description.name!r}")
    overlap = set(joints) & (set(description.held_joints) | set(description.gripper_joints))
    if overlap:
        raw.fail("[held] or gripper.joints", f"must not name the arm's joints: {sorted(overlap)}")
    if description.collision_model_file is not None and not description.collision_model_file.is_file():
        raw.fail("collision_model", f"names no file: {description.collision_model_file}")
    return description


def _workspace_file(raw: _Fields, catalogue: Path) -> Path:
    workspace = catalogue / raw.text(raw.data, "workspace")  # an absolute path stays as it is
    try:
        load_workspace(workspace)  # a robot whose table does not read fails here, naming both files
    except (FileNotFoundError, ValueError) as error:
        raw.fail("workspace", str(error))
    return workspace.resolve()


def read_arm_limits(path: Path, joints) -> dict[str, tuple[float, float, float]]:
    """``joints``' (lower, upper, velocity) from an arm_limits.toml (the URDF's, shipped as a
    table: no URDF or MuJoCo needed); ValueError naming the file and the joint."""
    table = read_toml(path, "arm limits")
    missing = [j for j in joints if j not in table]
    if missing:
        raise ValueError(f"arm limits file {path} gives no limits for {missing}")
    limits = []
    for joint in joints:
        value = table[joint]
        if (not isinstance(value, list) or len(value) != 3 or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                                                  for v in value)
                or not value[0] < value[1] or not value[2] > 0):
            raise ValueError(f"arm limits file {path}: {joint} must be [lower, upper, velocity] with lower < upper "
                             f"and velocity > 0, got {value!r}")
        limits.append((joint, (float(value[0]), float(value[1]), float(value[2]))))
    return dict(limits)


class _Fields:
    """robot.toml's values, read with errors that name the file and the field."""

    def __init__(self, data: dict, path: Path) -> None:
        self.data, self.path = data, path

    def fail(self, field: str, problem: str):
        raise ValueError(f"robot description {self.path}: {field} {problem}")

    def table(self, key: str, required: bool = True) -> dict:
        if key not in self.data:
            if required:
                self.fail(f"[{key}]", "is missing")
            return {}
        if not isinstance(self.data[key], dict):
            self.fail(f"[{key}]", "must be a table")
        return self.data[key]

    def _get(self, table: dict, field: str, key: str | None = None, default=None):
        key = key or field.rsplit(".", 1)[-1]
        if key not in table:
            if default is not None:
                return default
            self.fail(field, "is missing")
        return table[key]

    def text(self, table: dict, field: str) -> str:
        value = self._get(table, field)
        if not isinstance(value, str) or not value:
            self.fail(field, f"must be a non-empty string, got {value!r}")
        return value

    def number(self, table: dict, field: str, key: str | None = None, default: float | None = None,
               positive: bool = False) -> float:
        value = self._get(table, field, key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or (positive and value <= 0):
            self.fail(field, f"must be a finite number{' > 0' if positive else ''}, got {value!r}")
        return float(value)

    def vector(self, table: dict, field: str, n: int, default=None, nested: bool = False,
               positive: bool = False) -> list[float]:
        value = self._get(table, field, default=default)
        flat = [v for row in value for v in (row if isinstance(row, list) else [row])] \
            if nested and isinstance(value, list) else value
        if (not isinstance(flat, (list, tuple)) or len(flat) != n
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in flat)
                or (positive and any(v <= 0 for v in flat))):
            shape = "3 rows of 3 numbers" if nested else f"{n} finite numbers{' > 0' if positive else ''}"
            self.fail(field, f"must be {shape}, got {value!r}")
        return [float(v) for v in flat]

    def choice(self, table: dict, field: str, choices: tuple[str, ...], default: str) -> str:
        value = self._get(table, field, default=default)
        if value not in choices:
            self.fail(field, f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def names(self, table: dict, field: str) -> tuple[str, ...]:
        value = self._get(table, field)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value) \
                or len(set(value)) != len(value):
            self.fail(field, f"must be a non-empty list of distinct joint names, got {value!r}")
        return tuple(value)
