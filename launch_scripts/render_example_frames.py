"""Render the example pictures shown in the README into docs/images/.

    python launch_scripts/render_example_frames.py [--out docs/images]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver  # noqa: E402
from lfp_baxter.core.grid import Action, Cell  # noqa: E402


def save(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    print(f"wrote {path}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with MujocoSimDriver() as driver:
        human = driver.human_demonstrator()
        human.start(Cell(4, 5))
        human.move(Action.RIGHT)
        save(args.out / "human_demo_frame.png", human.observe().image)
        save(args.out / "human_demo_frame_withdrawn.png", human.observe_withdrawn().image)  # the hand drawn back
        # A view from the side: Baxter, the table, the grid, the puck held by the human.
        renderer = mujoco.Renderer(driver.scene.model, 480, 640)
        camera = mujoco.MjvCamera()
        camera.lookat[:] = [0.55, -0.25, -0.05]
        camera.distance, camera.azimuth, camera.elevation = 2.2, 215.0, -32.0
        renderer.update_scene(driver.data, camera=camera)
        save(args.out / "scene_overview.png", renderer.render())
        human.finish()
        driver.reset_puck(Cell(6, 3))
        driver.perform(Action.UP)
        observation = driver.observe()
        save(args.out / "robot_frame.png", observation.image)  # the arm removed
        save(args.out / "robot_frame_with_arm.png", observation.raw_image)  # the camera's frame
        renderer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
