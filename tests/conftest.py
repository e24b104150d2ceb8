import os
from pathlib import Path

# MuJoCo picks its GL backend at import time; the tests render offscreen through EGL (Mesa).
os.environ.setdefault("MUJOCO_GL", "egl")


import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def ws():
    from lfp_baxter.robots.workspace import load_workspace

    return load_workspace()


@pytest.fixture(scope="session")
def baxter():
    """Baxter's description (robots/baxter/robot.toml)."""
    from lfp_baxter.robots.description import load_robot

    return load_robot("baxter")


@pytest.fixture(scope="session")
def arm_model(baxter):
    from lfp_baxter.robots.robot_model import load_arm_model

    return load_arm_model(baxter)


@pytest.fixture(scope="session")
def ik(baxter, arm_model):
    from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK

    return ArmIK.for_robot(baxter, arm_model)


# Parallel runs (pytest-xdist; pyproject.toml's addopts give -n and --dist loadfile). Each test
# file is one unit of work, so a module's fixtures (a sim, bridges, trained networks, `lfp
# reproduce --quick`) are set up once, on one worker; the files of a group below share one unit.
SHARED_WORKER = {
    # Their assertions are about time (the conformance kit's rates, watchdog and stop times, reply
    # times, a stop part of the way): one such file at a time, never two against each other, and
    # never beside `lfp reproduce --quick`'s two training processes (there the stand-in's refusal
    # of a goal outside the limits missed its 3 s, twice in two runs).
    "realtime": ("test_bridge_conformance.py", "test_bridge_conformance_robots.py", "test_zenoh_bridge.py", "test_zenoh_driver.py",
                 "test_baxter_stand_in.py", "test_baxter_chain.py", "test_reproduce.py"),
    # Each starts Ray instances (a raylet, a GCS, workers): one of this suite's at a time.
    "ray": ("test_ray_cluster.py", "test_ray_executor.py", "test_ray_jobs.py"),
}
# The longest units, handed out first so that no worker is left with one at the end (measured on
# two cores: "realtime" is half the suite; a scheduling hint only: a stale entry costs time, never
# a result). The rest keep their order.
LONGEST_FIRST = ("realtime", "test_fault_injection.py", "test_fleet.py", "ray", "test_collect.py", "test_camera_demonstrations.py",
                 "test_robot_silhouette.py", "test_oracle_predictors.py")


def _unit(file_name: str) -> str:
    return next((group for group, files in SHARED_WORKER.items() if file_name in files), file_name)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    # (xdist's own --dist loadgroup cannot group here: it renames tests through a private attribute
    # that pytest 9.2 no longer reads.)
    if config.getvalue("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class LoadUnitScheduling(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _unit(Path(super()._split_scope(nodeid)).name)

    return LoadUnitScheduling(config, log)


def pytest_configure(config):
    # torch's default is a thread per core: on each of N workers that is N times the cores, and the
    # threads spin against each other. A worker gets its share (tests that need a count set it).
    if hasattr(config, "workerinput"):
        try:
            import torch
        except ImportError:
            return
        torch.set_num_threads(max(1, len(os.sched_getaffinity(0)) // config.workerinput["workercount"]))


def pytest_collection_modifyitems(config, items):
    for item in items:  # tests/integration/: the two sides together (tests/integration/__init__.py)
        if "integration" in item.path.relative_to(config.rootpath).parts[:2]:
            item.add_marker(pytest.mark.integration)
    if hasattr(config, "workerinput"):  # an xdist worker: the order the units are handed out in
        rank = {unit: k for k, unit in enumerate(LONGEST_FIRST)}
        items.sort(key=lambda item: rank.get(_unit(item.path.name), len(rank)))  # stable: the rest as collected
