"""What the robot's workstation installs for the bridge: ``pip install ".[bridge]"`` in a fresh
venv (non-editable, as a user installs it), its size on disk, how fast ``lfp bridge`` starts,
that torch, MuJoCo and OpenCV are absent, and ``lfp bridge-check`` run from that venv against a
sim bridge served from this venv on loopback.

    python bench/bench_bridge_install.py [--repeats 5] [--no-motion] [--keep DIR]

Writes the "Bridge install" section of docs/benchmarks.md. Goals: the venv < 150 MB on disk,
``lfp bridge --help`` < 1 s, every conformance check passed. Needs PyPI or a mirror for the
install (pip's own settings); run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge  # noqa: E402

SIZE_GOAL_MB = 150.0
START_GOAL_S = 1.0
#: What the bridge must not bring (the learning side's and the simulation's packages).
ABSENT = ("torch", "mujoco", "cv2", "mink", "pinocchio", "rerun", "trimesh")


def _run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({result.returncode}):\n{result.stdout[-3000:]}{result.stderr[-3000:]}")
    return result


def _size_mb(folder: Path) -> float:
    total = sum(p.lstat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())
    return total / 1e6


def _largest(site_packages: Path, n: int = 6) -> list[tuple[str, float]]:
    sizes = [(p.name, _size_mb(p) if p.is_dir() else p.stat().st_size / 1e6) for p in site_packages.iterdir()
             if not p.name.endswith((".dist-info", ".pth")) and p.name != "__pycache__"]
    return sorted(sizes, key=lambda item: -item[1])[:n]


def _median_wall_s(command: list[str], repeats: int, env: dict) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _run(command, env=env, cwd=tempfile.gettempdir())
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def _import_ms(python: Path, env: dict) -> float:
    """``python -X importtime``: the cumulative import time (ms) of ``lfp_baxter.lfp.app.cli`` and its parser's imports."""
    result = _run([str(python), "-X", "importtime", "-c", "import lfp_baxter.lfp.app.cli; lfp_baxter.lfp.app.cli.build_parser()"], env=env,
                  cwd=tempfile.gettempdir())
    cumulative = [int(m.group(1)) for m in re.finditer(r"import time:\s+\d+ \|\s+(\d+) \|\s?(\S+)", result.stderr)
                  if m.group(2) == "lfp_baxter.lfp.app.cli"]
    return cumulative[-1] / 1000 if cumulative else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs of lfp bridge --help to take the median of")
    parser.add_argument("--no-motion", action="store_true", help="bridge-check without the checks that move the arm")
    parser.add_argument("--python", default=getattr(sys, "_base_executable", sys.executable),
                        help="the interpreter to make the fresh venv with (default: this venv's base)")
    parser.add_argument("--keep", type=Path, help="make the venv here and keep it (default: a temp dir, removed)")
    args = parser.parse_args()

    load_before = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    work = Path(tempfile.mkdtemp(prefix="lfp-bridge-install-")) if args.keep is None else args.keep
    venv = work / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    try:
        print(f"bench: a fresh venv in {venv} ({args.python})", flush=True)
        _run([args.python, "-m", "venv", str(venv)])
        python, pip = venv / "bin" / "python", venv / "bin" / "pip"
        bare_mb = _size_mb(venv)
        print("bench: pip install '.[bridge]' (non-editable)", flush=True)
        t0 = time.perf_counter()
        _run([str(pip), "install", "-q", "--disable-pip-version-check", f"{ROOT}[bridge]"], env=env)
        install_s = time.perf_counter() - t0
        venv_mb = _size_mb(venv)
        site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
        packages = sorted(p["name"] for p in json.loads(_run([str(pip), "list", "--format=json"], env=env).stdout))
        present = json.loads(_run([str(python), "-c", "import importlib.util, json, sys; "
                                   f"print(json.dumps([m for m in {list(ABSENT)!r} if importlib.util.find_spec(m)]))"],
                                  env=env, cwd=tempfile.gettempdir()).stdout)
        lfp = str(venv / "bin" / "lfp")
        print("bench: lfp bridge --help, lfp bridge-check --help", flush=True)
        help_s = _median_wall_s([lfp, "bridge", "--help"], args.repeats, env)
        check_help_s = _median_wall_s([lfp, "bridge-check", "--help"], args.repeats, env)
        import_ms = _import_ms(python, env)

        port = free_port()
        print(f"bench: a sim bridge from {sys.executable} on 127.0.0.1:{port}; lfp bridge-check from the fresh venv",
              flush=True)
        bridge = start_bridge(port, "bench")
        try:
            report = work / "bridge-check.json"
            check = subprocess.run([lfp, "bridge-check", f"zenoh://127.0.0.1:{port}/bench", "--json", str(report),
                                    *(["--no-motion"] if args.no_motion else [])], capture_output=True, text=True,
                                   env=env, cwd=tempfile.gettempdir(), timeout=600)
        finally:
            stop_bridge(bridge)
        print(check.stdout[-4000:], check.stderr[-2000:], flush=True)
        checks = json.loads(report.read_text())["checks"] if report.exists() else []
        passed = sum(1 for c in checks if c.get("passed"))
        loaded = json.loads(_run([str(python), "-c", "import json, sys, lfp_baxter.lfp.app.cli; lfp_baxter.lfp.app.cli.build_parser(); "
                                  "import lfp_baxter.lfp.app.backends, lfp_baxter.drivers.zenoh_remote.bridge.server, lfp_baxter.drivers.baxter_ros.hardware; "
                                  f"print(json.dumps([m for m in {list(ABSENT)!r} if m in sys.modules]))"],
                                 env=env, cwd=tempfile.gettempdir()).stdout)
        largest = ", ".join(f"{name} {mb:.1f}" for name, mb in _largest(site))
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)

    load_after = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    goals = [f"venv < {SIZE_GOAL_MB:.0f} MB: {'met' if venv_mb < SIZE_GOAL_MB else 'missed'} ({venv_mb:.1f} MB)",
             f"`lfp bridge --help` < {START_GOAL_S:.0f} s: {'met' if help_s < START_GOAL_S else 'missed'} ({help_s:.2f} s)",
             f"torch, MuJoCo, OpenCV absent: {'met' if not present else 'missed (' + ', '.join(present) + ')'}",
             f"conformance checks: {passed} of {len(checks)} passed"
             + (" (--no-motion)" if args.no_motion else "") + f" (exit {check.returncode})"]
    body = f"""Written by `python bench/bench_bridge_install.py --repeats {args.repeats}{' --no-motion' if args.no_motion else ''}` on {machine()}: a fresh venv ({Path(args.python).name}), `pip install ".[bridge]"` from this checkout (non-editable), then `lfp bridge-check` from that venv against `lfp bridge --backend sim` served from the development venv on loopback.

| | figure |
|---|---|
| the venv on disk (MB) | **{venv_mb:.1f}** (a bare venv: {bare_mb:.1f}) |
| packages installed | {len(packages)}: {', '.join(packages)} |
| `pip install` (s) | {install_s:.1f} |
| `lfp bridge --help`, median of {args.repeats} (s) | **{help_s:.2f}** |
| `lfp bridge-check --help`, median of {args.repeats} (s) | {check_help_s:.2f} |
| `python -X importtime`: `lfp_baxter.lfp.app.cli` with its parser (ms) | {import_ms:.0f} |
| of {', '.join(ABSENT)}: installed / loaded by the bridge's imports | {', '.join(present) or 'none'} / {', '.join(loaded) or 'none'} |
| `lfp bridge-check` | {passed} of {len(checks)} checks passed (exit {check.returncode}) |
| largest in site-packages (MB) | {largest} |

Load average while it ran: {load_before} before, {load_after} after (the times are only comparable on a quiet machine).
Goals: {'; '.join(goals)}.
"""
    write_section("Bridge install", body)
    print(body)


if __name__ == "__main__":
    main()
