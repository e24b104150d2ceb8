"""The networks' view of another robot's table against Baxter's: what the Baxter's networks see.

    MUJOCO_GL=egl python bench/compare_views.py --robot so101 [--cells 0,0 7,4 14,8 3,6]

Both sims kinematic, the robot's image as the policy takes it (the arm removed), rectified to the
36 x 60 grid (``GridView``): the empty table (the arm clear) and the puck in each cell. Prints the
mean, 99th percentile and largest absolute difference (grey levels of 255), per colour channel,
the mean level of each, and where in the view the difference lies (its column and row means).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from lfp_baxter.core.grid import Cell  # noqa: E402
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig  # noqa: E402
from lfp_baxter.lfp.observation.grid_view import GridView  # noqa: E402

VIEW = (36, 60)  # the networks' (lfp/prednet/config.py)


def rounded(values) -> list[float]:
    return [round(float(v), 2) for v in values]


def views(robot: str, cells: list[Cell]) -> dict[str, np.ndarray]:
    with MujocoSimDriver(SimConfig(robot=robot, motion="kinematic")) as driver:
        view = GridView.from_camera(driver.describe()["camera"], *VIEW)
        seen = {"empty": view(driver.hardware.empty_scene().background)}
        for cell in cells:
            driver.reset_puck(cell)
            seen[f"puck in ({cell.x}, {cell.y})"] = view(driver.observe().image)
    return {name: image * 255.0 for name, image in seen.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", required=True, help="the robot of the catalogue to compare with Baxter")
    parser.add_argument("--cells", nargs="+", default=["0,0", "7,4", "14,8", "3,6"], help="puck cells, x,y")
    args = parser.parse_args()
    cells = [Cell(*map(int, text.split(","))) for text in args.cells]
    baxter, other = views("baxter", cells), views(args.robot, cells)
    for name in baxter:
        difference = np.abs(baxter[name] - other[name])
        print(f"{name}: mean abs {difference.mean():.2f}, p99 {np.percentile(difference, 99):.1f}, max "
              f"{difference.max():.1f} grey levels; per channel {rounded(difference.mean(axis=(1, 2)))}; "
              f"mean level baxter {baxter[name].mean():.1f}, {args.robot} {other[name].mean():.1f}")
    empty = np.abs(baxter["empty"] - other["empty"]).mean(axis=0)
    print("empty table, mean abs difference by column:", rounded(empty.mean(axis=0)))
    print("empty table, mean abs difference by row:", rounded(empty.mean(axis=1)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
