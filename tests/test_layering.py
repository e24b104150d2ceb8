"""The learning side never touches simulators or transports; drivers never touch torch."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HARDWARE_SIDE = {"mujoco", "zenoh", "pinocchio", "mink", "ruckig", "robots", "calibration"}
LEARNING_SIDE = {"torch", "lfp.prednet"}


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


# The command line is the composition root: ``lfp calibrate`` runs calibration.command (lazily,
# inside the command), as drivers.registry picks a backend. Nothing else in lfp/ may.
ALLOWED = {"lfp/backends.py": {"calibration.command"}}


def _offenders(package: str, forbidden: set[str], allowed_files: set[str] = frozenset()) -> dict:
    found = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        if path.name in allowed_files:
            continue
        allowed = ALLOWED.get(str(path.relative_to(ROOT)), set())
        bad = {n for n in _imports(path) - allowed if n.split(".")[0] in forbidden or n in forbidden}
        if bad:
            found[str(path.relative_to(ROOT))] = sorted(bad)
    return found


def test_lfp_imports_no_simulator_or_transport():
    # cli.py picks a backend by name at start-up (drivers.registry), importing it lazily.
    assert _offenders("lfp", HARDWARE_SIDE) == {}


def test_drivers_import_no_torch():
    assert _offenders("drivers", {"torch"}) == {}


def test_calibration_imports_no_torch():
    assert _offenders("calibration", {"torch"}) == {}


def _modules(*packages: str) -> list[str]:
    """Every module of the packages, by dotted name (found on disk: new modules are covered too)."""
    names = []
    for package in packages:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


# What a module loads, not what it names: an import through another module counts too. Each
# check runs in a fresh interpreter; both start at once (they take seconds, mostly importing).
_HARDWARE = ("mujoco", "zenoh", "pinocchio", "mink", "ruckig", "calibration", "robots")
_CHECKS = {
    "hardware side": (
        "before = set(sys.modules)\n"
        "import core.atomic_files\n"
        "found['atomic_files'] = sorted(m for m in set(sys.modules) - before\n"
        "                               if m.split('.')[0] not in (*sys.stdlib_module_names, 'core'))\n"
        f"for name in {_modules('drivers', 'calibration', 'robots')!r}:\n"
        "    importlib.import_module(name)\n"
        "found['torch'] = sorted(m for m in sys.modules if m.split('.')[0] == 'torch')[:3]\n"
        "found['mujoco'] = 'mujoco' in sys.modules\n"
    ),
    "learning side": (
        "import lfp.episodes, lfp.tasks, lfp.collect, lfp.cli, drivers.base, drivers.registry\n"
        "found['data side'] = sorted(m for m in sys.modules if m.split('.')[0] in\n"
        f"                           {(*_HARDWARE, 'torch')!r})[:5]\n"
        f"for name in {_modules('lfp')!r}:\n"
        "    importlib.import_module(name)\n"
        f"found['lfp'] = sorted(m for m in sys.modules if m.split('.')[0] in {_HARDWARE!r})[:5]\n"
        "found['torch'] = 'torch' in sys.modules\n"
    ),
}


@pytest.fixture(scope="module")
def checks():
    """The checks' interpreters, all started at once; :func:`_findings` waits for one."""
    running = {
        name: subprocess.Popen(
            [sys.executable, "-c", f"import importlib, json, sys\nfound = {{}}\n{code}\nprint(json.dumps(found))\n"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        for name, code in _CHECKS.items()
    }
    yield running
    for process in running.values():
        if process.poll() is None:
            process.kill()
            process.communicate()


def _findings(checks, name: str) -> dict:
    """What the check ``name`` left (JSON) in ``found``."""
    out, err = checks[name].communicate(timeout=120)
    assert checks[name].returncode == 0, f"{name}: {err[-2000:]}"
    return json.loads(out.splitlines()[-1])


def test_what_the_hardware_side_really_loads(checks):
    found = _findings(checks, "hardware side")
    assert found["atomic_files"] == []  # the writes every side shares pull in only the standard library
    assert found["torch"] == []  # drivers, calibration and robots never load torch
    assert found["mujoco"]  # the imports did happen (the sim backend was among them)


def test_what_the_learning_side_really_loads(checks):
    found = _findings(checks, "learning side")
    # Collecting data and the command line (its backends are imported inside the commands) load
    # neither a simulator nor torch; every lfp module together loads torch but no hardware side.
    assert found["data side"] == []
    assert found["lfp"] == []
    assert found["torch"]  # the learning modules were imported


def test_the_policy_only_decides():
    # Algorithm 1 takes an image and gives an action; the loop with a robot and a recorder is
    # lfp/trajectory.py's.
    imports = _imports(ROOT / "lfp" / "policy.py")
    assert not {n for n in imports if n.split(".")[0] == "drivers" or n == "lfp.recording"}
