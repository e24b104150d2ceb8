import os

# MuJoCo picks its GL backend at import time; the tests render offscreen through EGL (Mesa).
os.environ.setdefault("MUJOCO_GL", "egl")
