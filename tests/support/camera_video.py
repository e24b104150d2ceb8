"""Video files made in the tests from the simulation's renders (lossless FFV1: the pixels come back)."""

from pathlib import Path

import cv2
import numpy as np


def sim_renders(cells):
    """The sim camera's frames (RGB) with the puck in each of ``cells``, the arm clear of the view."""
    from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
    from lfp_baxter.robots.workspace import load_workspace

    hw = MujocoHardware(load_workspace())
    hw.open()
    try:
        hw.park_arm_clear()
        frames = []
        for cell in cells:
            hw.reset_puck(cell)
            frames.append(hw.render())
        return frames
    finally:
        hw.close()


def write_video(path: Path, frames, fps: float = 20.0) -> Path:
    """``frames`` (RGB, all one size) into a lossless video file at ``path`` (.avi)."""
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), fps, (width, height))
    assert writer.isOpened(), "OpenCV cannot write FFV1 video here"
    for frame in frames:
        writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR))
    writer.release()
    return path
