"""A test-only robot: Baxter's robot.toml in a folder of its own, placed elsewhere by ``[base]``."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from lfp_baxter.robots.description import CATALOGUE_DIR, RobotDescription, load_robot_file


def moved_baxter(folder: Path, position_m=(0.1, 0.0, 0.0), yaw_deg: float = 0.0,
                 name: str = "baxter") -> RobotDescription:
    """Baxter with its base at ``position_m`` and ``yaw_deg`` in the world (the shared table's
    frame), written under ``folder`` as the robot ``name`` (a catalogue of one: folder/NAME/robot.toml)."""
    source = CATALOGUE_DIR / "baxter"
    target = Path(folder) / name
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source / "arm_limits.toml", target / "arm_limits.toml")
    text = (source / "robot.toml").read_text().replace('name = "baxter"', f'name = "{name}"')
    text = text.replace('workspace = "workspace.toml"', f'workspace = "{CATALOGUE_DIR / "workspace.toml"}"')
    text = text.replace('collision_model = "collision_model.toml"', f'collision_model = "{source / "collision_model.toml"}"')
    text, placed = re.subn(r"position_m = \[0\.0, 0\.0, 0\.0\]\nyaw_deg = 0\.0",
                           f"position_m = {list(map(float, position_m))}\nyaw_deg = {float(yaw_deg)}", text)
    assert placed == 1, "Baxter's robot.toml has no [base] at zero to move"
    (target / "robot.toml").write_text(text)
    return load_robot_file(target / "robot.toml", catalogue=Path(folder))
