"""Typed access to the safety envelope a lab configures (``robots/safety_envelope.toml``, or the
file ``lfp bridge --envelope`` names): the margins, the gripper's box, how finely a trajectory
is checked, where the other arm is assumed to be (the robot's ``[held]`` joints), for one robot
of the catalogue. The table itself is the robot's workspace file's ``[table]`` (robot.toml's
``workspace``, or the envelope file's own ``workspace_file``), never restated here; the gripper's
box is drawn around that table. The file's lengths are for the reference table's 4 cm cell
(Baxter's, robots/workspace.toml): on a robot's own table they are used times its
``Workspace.scale`` (the SO-101's: 0.45), as every length the code writes is."""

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
    box_lower: np.ndarray  # and inside this box (the table's footprint grown; from its top up)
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


def load_envelope_config(path: str | Path = DEFAULT_ENVELOPE_FILE,
                         robot: RobotDescription | None = None) -> EnvelopeConfig:
    """The envelope of ``path`` for ``robot`` (default: Baxter) on its table, its lengths scaled
    to that table; ValueError naming the entry that is missing or wrong."""
    path = Path(path)
    robot = robot or load_robot()
    raw = read_toml(path, "safety envelope")
    where = f"safety envelope {path}"
    try:
        gripper, links, sampling, other = raw["gripper"], raw["links"], raw["sampling"], raw["other_arm"]
        if "workspace_file" in raw:  # the lab's own table, relative to the file
            try:
                workspace = load_workspace(path.parent / raw["workspace_file"])
            except (FileNotFoundError, ValueError) as error:
                raise ValueError(f"{where}: its workspace_file (the table): {error}") from None
        else:
            workspace = robot.workspace()
        scale = workspace.scale
        half = workspace.table_size_xy / 2
        table_lower, table_upper = workspace.table_centre_xy - half, workspace.table_centre_xy + half
        beyond = _number(gripper, "box_beyond_table_m", where) * scale
        height = _number(gripper, "box_height_m", where, positive=True) * scale
        lower = np.append(table_lower - beyond, workspace.table_top_z)
        upper = np.append(table_upper + beyond, workspace.table_top_z + height)
        posture_name = str(other["assumed_posture"])
        if posture_name not in ASSUMED_POSTURES:
            raise ValueError(f"{where}: other_arm.assumed_posture {posture_name!r} is not one of {ASSUMED_POSTURES} "
                             f"(held: where {robot.robot_file}'s [held] holds the joints)")
        config = EnvelopeConfig(
            source=path,
            table_top_z=workspace.table_top_z,
            table_lower_xy=table_lower,
            table_upper_xy=table_upper,
            gripper_table_margin=_number(gripper, "table_margin_m", where) * scale,
            box_lower=lower, box_upper=upper,
            link_table_margin=_number(links, "table_margin_m", where) * scale,
            body_margin=_number(links, "body_margin_m", where) * scale,
            self_margin=_number(links, "self_margin_m", where) * scale,
            max_point_step=_number(sampling, "max_point_step_m", where, positive=True) * scale,
            other_arm_posture=robot.held_joints,
            other_arm_posture_name=posture_name,
        )
    except KeyError as error:
        raise ValueError(f"{where} lacks the entry {error}") from None
    if not config.table_top_z + config.gripper_table_margin < config.box_upper[2]:
        raise ValueError(f"{where}: the gripper's box (z {config.box_lower[2]:g}..{config.box_upper[2]:g} m) must "
                         f"take in the lowest height the table allows it ({config.table_top_z + config.gripper_table_margin:g} m): "
                         "box_height_m must exceed table_margin_m")
    return config
