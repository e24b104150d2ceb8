"""Typed access to the safety envelope a lab configures (``robots/safety_envelope.toml``, or the
file ``lfp bridge --envelope`` names): the margins, the gripper's box, how finely a trajectory
is checked, where the other arm is assumed to be (the robot's ``[held]`` joints). The table
itself is the workspace file's ``[table]`` (named by the envelope file), never restated here."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfp_baxter.robots.description import RobotDescription, load_robot
from lfp_baxter.robots.workspace import load_workspace, read_toml

__all__ = ["ASSUMED_POSTURES", "DEFAULT_ENVELOPE_FILE", "EnvelopeConfig", "load_envelope_config"]

#: Where the other arm may be assumed: where the robot holds it (its robot.toml's [held]).
ASSUMED_POSTURES = ("held",)

DEFAULT_ENVELOPE_FILE = Path(__file__).resolve().parent / "safety_envelope.toml"


@dataclass(frozen=True)
class EnvelopeConfig:
    """What the envelope holds a trajectory to (docs/zenoh_protocol.md §8.9), in the base frame."""

    source: Path  # the file it came from
    table_top_z: float  # the table's plane (from the workspace file)
    table_lower_xy: np.ndarray  # its footprint
    table_upper_xy: np.ndarray
    gripper_table_margin: float  # the gripper frame at least this far above the table's plane
    box_lower: np.ndarray  # and inside this box
    box_upper: np.ndarray
    link_table_margin: float  # every link (but the fingers) this far above the table top, where over it
    body_margin: float  # every link this far from the body and the other arm
    self_margin: float  # and from the arm's own links (but its neighbours)
    max_point_step: float  # between two checked samples no point of the arm moves more than this
    other_arm_posture: dict[str, float]  # joint -> where it is when the robot does not report it
    other_arm_posture_name: str


def _number(table: dict, key: str, where: str, positive: bool = False) -> float:
    if key not in table:
        raise ValueError(f"{where} lacks the entry {key!r}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (positive and value == 0):
        raise ValueError(f"{where}: {key} must be a finite number {'> 0' if positive else '>= 0'} (metres), got {value!r}")
    return float(value)


def _vector(table: dict, key: str, n: int, where: str) -> np.ndarray:
    value = np.asarray(table.get(key), dtype=float)
    if value.shape != (n,) or not np.all(np.isfinite(value)):
        raise ValueError(f"{where}: {key} must be {n} finite numbers (metres), got {table.get(key)!r}")
    return value


def load_envelope_config(path: str | Path = DEFAULT_ENVELOPE_FILE,
                         robot: RobotDescription | None = None) -> EnvelopeConfig:
    """The envelope of ``path`` for ``robot`` (default: Baxter); ValueError naming the entry that
    is missing or wrong."""
    path = Path(path)
    robot = robot or load_robot()
    raw = read_toml(path, "safety envelope")
    where = f"safety envelope {path}"
    try:
        workspace_file = path.parent / raw["workspace_file"]
        gripper, links, sampling, other = raw["gripper"], raw["links"], raw["sampling"], raw["other_arm"]
        try:
            workspace = load_workspace(workspace_file)
        except (FileNotFoundError, ValueError) as error:
            raise ValueError(f"{where}: its workspace_file (the table): {error}") from None
        lower, upper = _vector(gripper, "box_lower_m", 3, where), _vector(gripper, "box_upper_m", 3, where)
        if np.any(lower >= upper):
            raise ValueError(f"{where}: the gripper's box_lower_m {lower.tolist()} must lie below box_upper_m "
                             f"{upper.tolist()} on every axis")
        posture_name = str(other["assumed_posture"])
        if posture_name not in ASSUMED_POSTURES:
            raise ValueError(f"{where}: other_arm.assumed_posture {posture_name!r} is not one of {ASSUMED_POSTURES} "
                             f"(held: where {robot.robot_file}'s [held] holds the joints)")
        half = workspace.table_size_xy / 2
        config = EnvelopeConfig(
            source=path,
            table_top_z=workspace.table_top_z,
            table_lower_xy=workspace.table_centre_xy - half,
            table_upper_xy=workspace.table_centre_xy + half,
            gripper_table_margin=_number(gripper, "table_margin_m", where),
            box_lower=lower, box_upper=upper,
            link_table_margin=_number(links, "table_margin_m", where),
            body_margin=_number(links, "body_margin_m", where),
            self_margin=_number(links, "self_margin_m", where),
            max_point_step=_number(sampling, "max_point_step_m", where, positive=True),
            other_arm_posture=robot.held_joints,
            other_arm_posture_name=posture_name,
        )
    except KeyError as error:
        raise ValueError(f"{where} lacks the entry {error}") from None
    if not config.box_lower[2] <= config.table_top_z + config.gripper_table_margin < config.box_upper[2]:
        raise ValueError(f"{where}: the gripper's box (z {config.box_lower[2]:g}..{config.box_upper[2]:g} m) must "
                         f"take in the lowest height the table allows it ({config.table_top_z + config.gripper_table_margin:g} m)")
    return config
