"""The package as a user installs it: a non-editable wheel holds every data file the code reads at
run time and works from where it is unpacked (as site-packages holds it, away from the checkout);
its metadata keeps the base and the ``bridge`` extra small; and what ``lfp bridge`` and ``lfp
bridge-check`` import loads neither torch nor MuJoCo nor OpenCV (bench/bench_bridge_install.py
shows the same in a fresh venv)."""

from __future__ import annotations

import email
import json
import re
import shutil
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("core", "lfp", "drivers", "robots", "calibration")
#: What the bridge's workstation must not need.
HEAVY = ("torch", "mujoco", "cv2", "mink", "pinocchio", "rerun", "trimesh", "example_robot_data")


def _data_files() -> list[str]:
    """Every file in the packages that is not Python: what the code reads at run time."""
    return sorted(str(p.relative_to(ROOT)) for package in PACKAGES for p in (ROOT / package).rglob("*")
                  if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel ``pip wheel`` builds, from a copy of what it packs (no stale build/ folder)."""
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, source / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "--disable-pip-version-check", "-w", str(out), str(source)], check=True, capture_output=True)
    (path,) = out.glob("lfp_baxter-*.whl")
    return path


def _metadata(wheel: Path) -> email.message.Message:
    with zipfile.ZipFile(wheel) as archive:
        name = next(n for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
        return email.message_from_string(archive.read(name).decode())


def test_the_wheel_holds_every_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    data = _data_files()
    for expected in ("lfp/data/tasks/movetopos.toml", "lfp/data/tasks/centre.toml", "lfp/data/recipes/full.toml",
                     "lfp/data/recipes/quick.toml", "robots/workspace.toml", "robots/baxter/arm_limits.toml",
                     "drivers/baxter_ros/definitions/baxter_core_msgs/JointCommand.msg",
                     "drivers/baxter_ros/definitions/control_msgs/FollowJointTrajectory.action"):
        assert expected in data
    # Folder X is the package lfp_baxter.X: the wheel has one import name of ours and nothing else.
    assert sorted({f"lfp_baxter/{name}" for name in data} - names) == []
    assert "lfp_baxter/lfp/app/cli/__init__.py" in names
    assert {n.split("/")[0] for n in names} == {"lfp_baxter", "lfp_baxter-0.1.0.dist-info"}


def test_the_package_list_names_every_package_folder():
    # pyproject.toml lists the packages by hand (each folder X mapped to lfp_baxter.X): a new
    # sub-package missing from the list would be left out of the wheel.
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert tool["package-dir"] == {f"lfp_baxter.{package}": package for package in PACKAGES}
    folders = {"lfp_baxter." + ".".join(init.parent.relative_to(ROOT).parts)
               for package in PACKAGES for init in (ROOT / package).rglob("__init__.py")}
    assert sorted(tool["packages"]) == sorted(folders)


def test_the_unpacked_wheel_finds_its_tasks_recipes_and_definitions(wheel, tmp_path):
    site = tmp_path / "site-packages"
    zipfile.ZipFile(wheel).extractall(site)
    # From the unpacked wheel alone (PYTHONPATH wins over the checkout's editable install), away
    # from the checkout.
    code = ("import json; from lfp_baxter.lfp.tasks.catalogue import task_files, get_task; from lfp_baxter.lfp.app.reproduce.recipes import load_recipe; "
            "from lfp_baxter.drivers.baxter_ros.messages import DEFINITIONS; from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE; "
            "from lfp_baxter.drivers.zenoh_remote.conformance.defaults import default_arm_limits; import lfp_baxter.lfp as lfp; "
            "print(json.dumps({'lfp': lfp.__file__, 'tasks': sorted(task_files()), 'centre': get_task('centre').name, "
            "'quick': len(load_recipe('quick').recipes), 'definitions': sorted(p.name for p in DEFINITIONS.rglob('*.*')), "
            "'workspace': DEFAULT_WORKSPACE_FILE.is_file(), 'limits': default_arm_limits().upper.tolist()}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                            env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(site)})
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found["lfp"].startswith(str(site))
    assert found["tasks"] == sorted(p.stem for p in (ROOT / "lfp" / "data" / "tasks").glob("*.toml"))
    assert found["centre"] == "centre" and found["quick"] > 0 and found["workspace"]
    assert "JointCommand.msg" in found["definitions"] and "FollowJointTrajectory.action" in found["definitions"]
    assert len(found["limits"]) == 7


def _requirements(metadata: email.message.Message) -> dict[str | None, set[str]]:
    """Each extra's requirements (None: the base), by distribution name."""
    by_extra: dict[str | None, set[str]] = {}
    for line in metadata.get_all("Requires-Dist"):
        name = re.match(r"[A-Za-z0-9._-]+", line).group(0).lower()
        extra = re.search(r'extra == "([^"]+)"', line)
        by_extra.setdefault(extra.group(1) if extra else None, set()).add(name)
    return by_extra


def test_the_metadata_keeps_the_base_and_the_bridge_small(wheel):
    metadata = _metadata(wheel)
    assert set(metadata["Requires-Python"].split(",")) == {">=3.11", "<3.13"}
    by_extra = _requirements(metadata)
    assert by_extra[None] == {"numpy"}
    assert by_extra["bridge"] == {"eclipse-zenoh", "ruckig"}
    assert {"bridge", "ros", "sim", "learn", "record", "all", "dev"} <= set(by_extra)
    # No == pins: ranges, so the package installs next to others (the lock file pins).
    assert not [line for line in metadata.get_all("Requires-Dist") if "==" in line.split(";")[0]]
    with zipfile.ZipFile(wheel) as archive:
        entry_points = archive.read(next(n for n in archive.namelist() if n.endswith("entry_points.txt"))).decode()
    assert "lfp = lfp_baxter.lfp.app.cli:main" in entry_points


def test_the_lock_pins_every_range_and_torch_to_the_cpu_build():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lock_name = f"requirements-py{sys.version_info.major}{sys.version_info.minor}.lock"
    lock = {}
    for line in (ROOT / lock_name).read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            lock[name.lower().replace("_", "-")] = version
    wanted = [*project["dependencies"], *(r for extra in project["optional-dependencies"].values() for r in extra)]
    names = {re.match(r"[A-Za-z0-9._-]+", r).group(0).lower() for r in wanted if not r.startswith("lfp-baxter")}
    assert sorted(names - set(lock)) == []
    if sys.version_info[:2] == (3, 11):
        assert lock["torch"] == "2.13.0+cpu"


def test_the_shipped_arm_limits_are_the_urdfs():
    """Baxter's table holds both arms (the envelope's build reads the left's); every robot's arm
    is checked in tests/robots/test_arm_limits.py."""
    from lfp_baxter.robots import robot_model
    from lfp_baxter.robots.baxter import model as baxter

    joints = baxter.RIGHT_ARM_JOINTS + baxter.LEFT_ARM_JOINTS
    robot = baxter.baxter()
    urdf = {j.get("name"): tuple(float(j.find("limit").get(k)) for k in ("lower", "upper", "velocity"))
            for j in ET.parse(robot_model.urdf_path(robot)).getroot().iter("joint") if j.get("name") in joints}
    assert robot.shipped_limits(joints) == urdf
    with pytest.raises(ValueError, match="head_pan"):
        robot.shipped_limits(("head_pan",))


def test_what_the_bridge_imports_loads_no_torch_mujoco_or_opencv():
    # What `lfp bridge --backend baxter` and `lfp bridge-check` import, run and construct before
    # talking to a robot: the CLI with every command's parser, the Baxter bridge, the checks.
    code = ("import json, sys; import lfp_baxter.lfp.app.cli; lfp_baxter.lfp.app.cli.build_parser(); import lfp_baxter.lfp.app.backends; "
            "from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosHardware; from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge; "
            "from lfp_baxter.drivers.cameras.camera_override import with_camera; "
            "from lfp_baxter.drivers.zenoh_remote.conformance import run_conformance, default_arm_limits; default_arm_limits(); "
            "hw = BaxterRosHardware(); "
            f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == []
