import os

# MuJoCo picks its GL backend at import time; the tests render offscreen through EGL (Mesa).
os.environ.setdefault("MUJOCO_GL", "egl")


import numpy as np  # noqa: E402
import pytest  # noqa: E402


def pytest_collection_modifyitems(config, items):
    for item in items:  # tests/integration/: the two sides together (tests/integration/__init__.py)
        if "integration" in item.path.relative_to(config.rootpath).parts[:2]:
            item.add_marker(pytest.mark.integration)


@pytest.fixture(scope="session")
def ws():
    from lfp_baxter.robots.workspace import load_workspace

    return load_workspace()


@pytest.fixture(scope="session")
def arm_model():
    from lfp_baxter.robots.baxter import model as baxter

    return baxter.load_arm_model()


@pytest.fixture(scope="session")
def ik(ws, arm_model):
    from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK

    return ArmIK(arm_model, np.array(ws.robot["right_untucked"]))
