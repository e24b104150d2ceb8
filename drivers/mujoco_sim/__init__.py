"""The MuJoCo simulation backend of the driver interface."""

import os

# Offscreen rendering needs a GL backend before mujoco is imported; EGL (Mesa) is what the
# project installs. A user with another setup (osmesa, glfw) sets MUJOCO_GL themselves.
os.environ.setdefault("MUJOCO_GL", "egl")

from lfp_baxter.drivers.mujoco_sim.driver import MujocoSimDriver, SimConfig  # noqa: E402

__all__ = ["MujocoSimDriver", "SimConfig"]
