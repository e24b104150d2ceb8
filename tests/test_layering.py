"""The learning side never touches simulators or transports; drivers never touch torch."""

import ast
import subprocess
import sys
from pathlib import Path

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
ALLOWED = {"lfp/cli.py": {"calibration.command"}}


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


def test_loading_episodes_and_tasks_pulls_in_no_simulator():
    code = (
        "import sys, lfp.episodes, lfp.tasks, lfp.collect, lfp.cli, drivers.base, drivers.registry\n"
        "bad = sorted(m for m in ('mujoco', 'zenoh', 'pinocchio', 'mink', 'ruckig', 'torch') if m in sys.modules)\n"
        "print(','.join(bad))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert result.stdout.strip() == ""


def test_the_policy_only_decides():
    # Algorithm 1 takes an image and gives an action; the loop with a robot and a recorder is
    # lfp/trajectory.py's.
    imports = _imports(ROOT / "lfp" / "policy.py")
    assert not {n for n in imports if n.split(".")[0] == "drivers" or n == "lfp.recording"}
