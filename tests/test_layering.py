"""The layers and what each may import, checked for every module on disk.

    core/                          numpy and the standard library (core.recording: rerun, pyarrow, cv2)
    robots/ <- calibration/ <- drivers/   the hardware side: never lfp/, never torch
    lfp/                           the learning side: core/ and torch; the backends only through
                                   lfp/backends.py, the one composition root, and there only lazily

Two kinds of check: what a module names (every import statement, in functions too), and what a
layer really loads (each layer imported whole in a fresh interpreter: an import through another
module counts too).
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HARDWARE = {"mujoco", "zenoh", "pinocchio", "mink", "ruckig"}
LAYERS = {"core", "lfp", "drivers", "calibration", "robots"}
COMPOSITION_ROOT = "lfp/backends.py"


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    names = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif top_level_only and isinstance(node, (ast.If, ast.Try)):  # guarded imports still load
            names.update(n for child in ast.iter_child_nodes(node) for n in _imports_of(child))
    return names


def _imports_of(node) -> set[str]:
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        return {node.module}
    return set()


def _files(*packages: str) -> list[Path]:
    return [path for package in packages for path in sorted((ROOT / package).rglob("*.py"))]


def _offenders(packages, forbidden: set[str], skip=frozenset()) -> dict:
    found = {}
    for path in _files(*packages):
        name = str(path.relative_to(ROOT))
        if name in skip:
            continue
        bad = sorted(n for n in _imports(path) if n.split(".")[0] in forbidden)
        if bad:
            found[name] = bad
    return found


def test_core_imports_no_layer_and_no_hardware_or_learning_package():
    assert _offenders(["core"], LAYERS - {"core"} | HARDWARE | {"torch"}) == {}


def test_the_hardware_side_never_imports_the_learning_side():
    assert _offenders(["drivers", "calibration", "robots"], {"lfp", "torch"}) == {}


def test_calibration_and_robots_sit_below_the_drivers():
    assert _offenders(["calibration"], {"drivers"}) == {}
    assert _offenders(["robots"], {"drivers", "calibration"}) == {}


def test_lfp_reaches_backends_only_through_the_composition_root():
    # Lazy imports inside functions count too: only lfp/backends.py may name a backend.
    assert _offenders(["lfp"], HARDWARE | {"drivers", "calibration", "robots"}, skip={COMPOSITION_ROOT}) == {}
    root = ROOT / COMPOSITION_ROOT
    assert _imports(root) & {"drivers.registry", "calibration.command"}  # it does compose them ...
    eager = {n for n in _imports(root, top_level_only=True) if n.split(".")[0] in HARDWARE | {"drivers", "calibration", "robots"}}
    assert eager == set()  # ... and only inside the functions that need them


def test_the_policy_only_decides():
    # Algorithm 1 takes an image and gives an action; the loop with a robot and a recorder is
    # lfp/trajectory.py's.
    imports = _imports(ROOT / "lfp" / "policy.py")
    assert not {n for n in imports if n.split(".")[0] == "drivers" or n == "lfp.recording"}


def _modules(*packages: str) -> list[str]:
    """Every module of the packages, by dotted name (found on disk: new modules are covered too)."""
    names = []
    for path in _files(*packages):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__main__":
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _loaded(packages: tuple[str, ...]) -> str:
    return (f"for name in {_modules(*packages)!r}:\n"
            "    importlib.import_module(name)\n"
            "found['loaded'] = sorted({m.split('.')[0] for m in sys.modules})\n")


_CHECKS = {"core": _loaded(("core",)), "hardware side": _loaded(("drivers", "calibration", "robots")),
           "learning side": _loaded(("lfp",))}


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


def _findings(checks, name: str) -> set[str]:
    out, err = checks[name].communicate(timeout=180)
    assert checks[name].returncode == 0, f"{name}: {err[-2000:]}"
    return set(json.loads(out.splitlines()[-1])["loaded"])


def test_what_core_really_loads(checks):
    loaded = _findings(checks, "core")
    assert loaded & (LAYERS - {"core"} | HARDWARE | {"torch"}) == set()
    assert "core" in loaded and "numpy" in loaded  # the imports did happen


def test_what_the_hardware_side_really_loads(checks):
    loaded = _findings(checks, "hardware side")
    assert loaded & {"lfp", "torch"} == set()
    assert {"mujoco", "zenoh", "drivers"} <= loaded  # the backends were among them


def test_what_the_learning_side_really_loads(checks):
    loaded = _findings(checks, "learning side")
    # Every lfp module together, the composition root and the command line included, loads torch
    # but no backend: the root imports them only when one of its functions is called.
    assert loaded & (HARDWARE | {"drivers", "calibration", "robots"}) == set()
    assert "torch" in loaded and "lfp" in loaded
