"""The simulated Baxter before and after a change: the same ``MujocoSimDriver`` run, compared.

    python bench/baxter_unchanged.py record OUT.npz [--actions up,right,right,down]
    python bench/baxter_unchanged.py compare BEFORE.npz AFTER.npz

``record`` runs the default sim (real arm motion, arm removal) in a fresh cache folder (the
converted meshes copied in, so the retract points are searched, not read back), and keeps every
camera frame and observation image, every pick-and-place's joint trajectory, the joint state
after each action and the retract points the planner chose. ``compare`` says whether two
recordings are identical: images byte for byte, trajectories and retract points exactly.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def record(out: Path, actions: list[str]) -> None:
    from lfp_baxter.robots.cache import cache_dir

    meshes = cache_dir() / "baxter_meshes"
    with tempfile.TemporaryDirectory() as fresh:
        if meshes.is_dir():
            shutil.copytree(meshes, Path(fresh) / "baxter_meshes")
        os.environ["LFP_CACHE_DIR"] = fresh
        from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver

        arrays: dict[str, np.ndarray] = {}
        driver = MujocoSimDriver().connect()
        hardware = driver.hardware
        motions = []
        run_pick_place = hardware.pick_place

        def recorded_pick_place(motion, keep_going=None):
            motions.append(motion)
            return run_pick_place(motion, keep_going)

        hardware.pick_place = recorded_pick_place  # a bench's tap on what the driver commands
        try:
            arrays["observation_0"] = driver.observe().image
            arrays["frame_0"] = hardware.camera_frame().image
            for number, action in enumerate(actions, 1):
                outcome = driver.perform(action)
                print(f"action {number} {action}: {driver.puck_cell}", file=sys.stderr)
                arrays[f"observation_{number}"] = driver.observe().image
                arrays[f"frame_{number}"] = hardware.camera_frame().image
                state = hardware.joint_state()
                arrays[f"joint_state_{number}"] = np.asarray(state.position)
            for index, motion in enumerate(motions):
                arrays[f"motion_{index}_times"] = np.asarray(motion.trajectory.times)
                arrays[f"motion_{index}_positions"] = np.asarray(motion.trajectory.positions)
                arrays[f"motion_{index}_events"] = np.array([motion.grasp_time, motion.release_time])
            for cell, point in sorted(driver.planner.known_retracts().items()):
                arrays[f"retract_{cell.x}_{cell.y}"] = np.asarray(point)
                arrays[f"retract_pose_{cell.x}_{cell.y}"] = driver.planner.retract_pose(cell)
        finally:
            driver.close()
    np.savez(out, **arrays)
    print(f"recorded {len(arrays)} arrays ({len(motions)} motions) into {out}")


def compare(before: Path, after: Path) -> int:
    a, b = np.load(before), np.load(after)
    differ = []
    for name in sorted(set(a.files) | set(b.files)):
        if name not in a.files or name not in b.files:
            differ.append(f"{name}: only in {'after' if name not in a.files else 'before'}")
        elif a[name].shape != b[name].shape or a[name].dtype != b[name].dtype:
            differ.append(f"{name}: shape/dtype {a[name].shape} {a[name].dtype} vs {b[name].shape} {b[name].dtype}")
        elif a[name].tobytes() != b[name].tobytes():
            worst = float(np.abs(a[name].astype(float) - b[name].astype(float)).max())
            differ.append(f"{name}: differs (largest difference {worst:g})")
    for line in differ:
        print(line)
    kinds = sorted({n.rsplit("_", 1)[0].split("_")[0] for n in a.files})
    print(f"{len(a.files)} arrays compared ({', '.join(kinds)}): "
          f"{'identical, byte for byte' if not differ else f'{len(differ)} differ'}")
    return 1 if differ else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("out", type=Path)
    rec.add_argument("--actions", default="up,right,right,down")
    cmp = sub.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        record(args.out, args.actions.split(","))
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    raise SystemExit(main())
