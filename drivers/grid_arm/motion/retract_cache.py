"""Retract points found by a visibility check, kept on disk so each cell is searched only once.

Keyed by the workspace file, the candidate list, the robot (its URDF and its description), the check that chose them and
the calibrated camera the check projects through (a moved, recalibrated camera searches again);
written atomically and merged with what is there, as several drivers (parallel workers) share
one file.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_json_atomic
from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.cache import cache_dir
from lfp_baxter.robots.description import RobotDescription, load_robot
from lfp_baxter.robots.robot_model import fingerprint


class RetractCache:
    def __init__(self, workspace_file: Path, geometry, check: str, camera: str = "",
                 robot: RobotDescription | None = None) -> None:
        """``check`` names the visibility check (and its version: change it when the check changes);
        ``camera``: the calibrated camera it answers through, rounded so that recalibrating an
        unmoved camera keeps the key (``lfp_baxter.calibration.perception.puck_visibility.PuckVisibility.cache_key``);
        ``robot``: the robot that retracts (default: Baxter)."""
        robot = robot or load_robot()
        key = hashlib.sha256(check.encode() + Path(workspace_file).read_bytes() + repr(geometry).encode()
                             + robot.name.encode() + fingerprint(robot).encode() + camera.encode()).hexdigest()[:16]
        self.path = cache_dir() / f"retracts-{key}.json"

    def load(self) -> dict[Cell, np.ndarray]:
        try:
            raw = json.loads(self.path.read_text())
            return {Cell(int(x), int(y)): np.array(p, dtype=float) for x, y, p in raw["retracts"]}
        except (OSError, ValueError, KeyError, TypeError):
            return {}  # no cache yet, or a damaged one: search again

    def save(self, retracts: dict[Cell, np.ndarray]) -> None:
        on_disk = self.load()
        if not retracts or retracts.keys() <= on_disk.keys():
            return
        # Merge with what is on disk: several drivers (parallel evaluation workers) share one cache.
        retracts = {**on_disk, **retracts}
        payload = {"retracts": [[c.x, c.y, p.tolist()] for c, p in sorted(retracts.items())]}
        write_json_atomic(self.path, payload, indent=None)
