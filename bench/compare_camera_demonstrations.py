"""Demonstrations watched from the camera against the sim demonstrator's, episode for episode.

    python bench/compare_camera_demonstrations.py OUT [--task T ...] [--hold S]

Records every demonstration of the tasks (default: the paper's two) twice in one sim: by the sim's
demonstrator, told each move (``OUT/sim``), and by ``lfp_baxter.lfp.datasets.camera_demonstrations`` watching the sim's
human move on its own clock (``drivers/mujoco_sim/self_timed_human.py``, ``OUT/camera``), the
recorder given only the camera's looks. Prints a markdown table per episode: frames, whether the
cells and moves agree, whether every frame (hand in view, hand withdrawn) is the same pixels, and
the wall time watched. Equal episodes give equal training data: ``lfp train --data OUT/sim`` and
``--data OUT/camera`` (the primitives added to both) then train the same experts, seed for seed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig  # noqa: E402
from lfp_baxter.drivers.mujoco_sim.self_timed_human import HumanTiming, SelfTimedHuman  # noqa: E402
from lfp_baxter.lfp.datasets.camera_demonstrations import CameraDemonstrations, WatchSettings  # noqa: E402
from lfp_baxter.lfp.datasets.collect import collect  # noqa: E402
from lfp_baxter.lfp.datasets.episodes import EpisodeStore  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import TASKS, demonstration_episodes, get_task  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--task", action="append")
    parser.add_argument("--hold", type=float, default=1.0, help="the human's hold and away time, s")
    args = parser.parse_args(argv)
    tasks = [get_task(t) for t in args.task] if args.task else list(TASKS.values())
    specs = [s for task in tasks for s in demonstration_episodes(task)]
    timing = HumanTiming(take_s=0.2, carry_s=0.2, hold_s=args.hold, away_s=args.hold)
    sim, watched = EpisodeStore(args.out / "sim"), EpisodeStore(args.out / "camera")
    rows, total = [], 0.0
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        driver.park_arm_clear()
        collect(driver, sim, specs, progress=False)
        camera = CameraDemonstrations(WatchSettings(timeout_s=30), say=lambda m: print("   ", m, file=sys.stderr))
        for spec in specs:
            started = time.perf_counter()
            with SelfTimedHuman(driver.hardware, spec.cells, timing):
                collect(driver, watched, [spec], progress=False, camera=camera)
            seconds = time.perf_counter() - started
            total += seconds
            a, b = sim.load(spec.name), watched.load(spec.name)
            same_labels = a.cells == b.cells == spec.cells and a.actions == b.actions
            same_pixels = np.array_equal(a.frames(), b.frames()) and \
                np.array_equal(a.frames(withdrawn=True), b.frames(withdrawn=True))
            rows.append(f"| {spec.name} | {len(spec.cells)} | {'yes' if same_labels else 'NO'} | "
                        f"{'yes' if same_pixels else 'NO'} | {seconds:.1f} |")
            print(rows[-1], flush=True)
    print("\n| episode | frames | cells and moves equal | pixels equal | watched (s) |\n|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\n{len(rows)} episodes, {sum(len(s.cells) for s in specs)} frames, {total:.0f} s watched "
          f"(the human holding and away {args.hold:g} s a frame)")
    return 0 if all("NO" not in r for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
