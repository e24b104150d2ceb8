"""The layers and what each may import, checked for every module on disk.

Every folder X of the repository is the package ``lfp_baxter.X``:

    core/                     numpy and the standard library (core/recording/: rerun-sdk, cv2, pyarrow too)
    robots/ <- calibration/ <- drivers/   the hardware side: never lfp/, never torch
    lfp/ (the library)        core/ and torch: observation/, policy/, prednet/, tasks/, datasets/,
                              training/, evaluation/, runtime/, experimental/; never lfp/app/
    lfp/app/ (the application)  the library; the backends only through lfp/app/backends.py, the one
                              composition root, and there only lazily

Inside the tree: no import cycle between modules, none between packages, no private name
(``_x``) imported from another package, no import of a folder by its bare name (``import drivers``
would load a second copy of it beside ``lfp_baxter.drivers``).

Two kinds of check: what a module names (every import statement, in functions too), and what a
layer really loads (each layer imported whole in a fresh interpreter: an import through another
module counts too).
"""

import json
import subprocess
import sys

import pytest

from tests.import_graph import (ROOT, LAYERS, NAMESPACE, import_graph, imports_of, modules, package_graph, package_of,
                                strongly_connected)

HARDWARE = {"mujoco", "zenoh", "pinocchio", "mink", "ruckig"}
COMPOSITION_ROOT = f"{NAMESPACE}.lfp.app.backends"
APP = f"{NAMESPACE}.lfp.app"


def _layer(name: str) -> str:
    """``lfp_baxter.lfp.app.cli`` -> ``lfp.app``; ``lfp_baxter.drivers.x`` -> ``drivers``; a third-party module -> its top name."""
    parts = name.split(".")
    if parts[0] != NAMESPACE:
        return parts[0]
    if parts[1:3] == ["lfp", "app"]:
        return "lfp.app"
    return parts[1] if len(parts) > 1 else NAMESPACE


def _offenders(layer: str, forbidden: set[str], skip=frozenset(), lazy_too: bool = True) -> dict:
    found = {}
    for name, path in modules().items():
        if _layer(name) != layer or name in skip:
            continue
        bad = sorted(n for n in imports_of(path, lazy_too) if _layer(n) in forbidden)
        if bad:
            found[name] = bad
    return found


def test_core_imports_no_layer_and_no_hardware_or_learning_package():
    assert _offenders("core", LAYERS - {"core"} | HARDWARE | {"torch"}) == {}


def test_core_needs_only_numpy_and_the_standard_library_but_for_recordings():
    allowed = {"numpy", "__future__", *sys.stdlib_module_names}
    found = {name: sorted(_layer(n) for n in imports_of(path) if _layer(n) not in allowed | {NAMESPACE, "core"})
             for name, path in modules().items()
             if _layer(name) == "core" and not name.startswith(f"{NAMESPACE}.core.recording")}
    assert {name: bad for name, bad in found.items() if bad} == {}


def test_the_hardware_side_never_imports_the_learning_side():
    for layer in ("drivers", "calibration", "robots"):
        assert _offenders(layer, {"lfp", "lfp.app", "torch"}) == {}, layer


def test_calibration_and_robots_sit_below_the_drivers():
    assert _offenders("calibration", {"drivers"}) == {}
    assert _offenders("robots", {"drivers", "calibration"}) == {}


def test_the_library_never_imports_the_application_nor_a_backend():
    assert _offenders("lfp", {"lfp.app"} | HARDWARE | {"drivers", "calibration", "robots"}) == {}


def test_the_application_reaches_backends_only_through_the_composition_root():
    backends = HARDWARE | {"drivers", "calibration", "robots"}
    assert _offenders("lfp.app", backends, skip={COMPOSITION_ROOT}) == {}
    path = modules()[COMPOSITION_ROOT]
    assert {f"{NAMESPACE}.drivers.registry", f"{NAMESPACE}.calibration.camera.command"} <= imports_of(path)  # it composes them ...
    assert {n for n in imports_of(path, lazy_too=False) if _layer(n) in backends} == set()  # ... only in the functions that need them


def test_no_folder_is_imported_by_its_bare_name():
    bare = {}
    for folder in ("lfp", "drivers", "calibration", "robots", "core", "tests", "bench", "launch_scripts"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            names = sorted(n for n in imports_of(path) if n.split(".")[0] in LAYERS)
            if names:
                bare[str(path.relative_to(ROOT))] = names
    assert bare == {}


def test_no_import_cycle_between_modules():
    assert strongly_connected(import_graph()) == []


def test_no_import_cycle_between_packages():
    assert strongly_connected(package_graph()) == []


def test_no_private_name_is_imported_from_another_package():
    found = {}
    graph_modules = modules()
    for name, path in graph_modules.items():
        for module, imported in imports_of(path, names=True):
            if module in graph_modules and package_of(module) != package_of(name):
                private = sorted(n for n in imported if n.startswith("_") and not n.startswith("__"))
                if private:
                    found.setdefault(name, []).append(f"{module}: {', '.join(private)}")
    assert found == {}


def test_the_checks_see_what_they_should():
    # The graph is the real one: a known edge is there, and a cycle made on purpose is found.
    graph = import_graph()
    assert f"{NAMESPACE}.lfp.prednet.model" in graph[f"{NAMESPACE}.lfp.prednet.readout"]
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _layer(f"{NAMESPACE}.lfp.app.cli.evaluate") == "lfp.app" and _layer(f"{NAMESPACE}.lfp.policy") == "lfp"


def test_the_policy_only_decides():
    # Algorithm 1 takes an image and gives an action; the loop with a robot and a recorder is
    # lfp/evaluation/trajectory.py's.
    imports = imports_of(modules()[f"{NAMESPACE}.lfp.policy.action_selection"])
    assert not {n for n in imports if _layer(n) == "drivers" or n.startswith(f"{NAMESPACE}.lfp.evaluation")}


def _loaded(layers: tuple[str, ...]) -> str:
    names = [name for name in modules() if _layer(name) in layers and not name.endswith("__main__")]
    return (f"for name in {names!r}:\n"
            "    importlib.import_module(name)\n"
            "found['loaded'] = sorted(sys.modules)\n")


_CHECKS = {"core": _loaded(("core",)), "hardware side": _loaded(("drivers", "calibration", "robots")),
           "learning library": _loaded(("lfp",)), "application": _loaded(("lfp", "lfp.app"))}


@pytest.fixture(scope="module")
def checks():
    """The checks' interpreters, all started at once; :func:`_findings` waits for one."""
    running = {
        name: subprocess.Popen(
            [sys.executable, "-c", f"import importlib, json, sys\nfound = {{}}\n{code}\nprint(json.dumps(found))\n"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/")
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
    return {_layer(name) for name in json.loads(out.splitlines()[-1])["loaded"]}


def test_what_core_really_loads(checks):
    loaded = _findings(checks, "core")
    assert loaded & (LAYERS - {"core"} | {"lfp.app"} | HARDWARE | {"torch"}) == set()
    assert "core" in loaded and "numpy" in loaded  # the imports did happen


def test_what_the_hardware_side_really_loads(checks):
    loaded = _findings(checks, "hardware side")
    assert loaded & {"lfp", "lfp.app", "torch"} == set()
    assert {"mujoco", "zenoh", "drivers", "calibration", "robots"} <= loaded  # the backends were among them


def test_what_the_learning_library_really_loads(checks):
    loaded = _findings(checks, "learning library")
    assert loaded & (HARDWARE | {"drivers", "calibration", "robots", "lfp.app"}) == set()
    assert "torch" in loaded and "lfp" in loaded


def test_what_the_application_really_loads(checks):
    # Every lfp module together, the composition root and the command line included, loads torch
    # but no backend: the root imports them only when one of its functions is called.
    loaded = _findings(checks, "application")
    assert loaded & (HARDWARE | {"drivers", "calibration", "robots"}) == set()
    assert {"torch", "lfp", "lfp.app"} <= loaded


def test_the_tests_mirror_the_packages_and_a_unit_test_imports_one_side():
    # tests/lfp/ may not import the hardware side, tests/{core,robots,calibration,drivers}/ not the
    # learning side; what tests both is in tests/integration/ (marked `integration`).
    hardware_side = {"drivers", "calibration", "robots", *HARDWARE, "rospy"}
    learning_side = {"lfp", "lfp.app", "torch"}
    found, folders = {}, set()
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        folder = path.relative_to(ROOT / "tests").parts[0]
        folders.add(folder if path.parent != ROOT / "tests" else "")
        forbidden = {"lfp": hardware_side, "core": hardware_side | learning_side}.get(
            folder, learning_side if folder in ("robots", "calibration", "drivers") else set())
        bad = sorted(n for n in imports_of(path) if _layer(n) in forbidden)
        if bad:
            found[str(path.relative_to(ROOT))] = bad
    assert found == {}
    assert folders == {"", "core", "robots", "calibration", "drivers", "lfp", "integration"}
