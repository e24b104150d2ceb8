"""Wall time of one grid action in the default mode (IK + trajectory + physics + render) and the
simulated duration of the move, on a random walk over the grid.

    python bench/bench_grid_action.py [--robot baxter] [--actions 100] [--seed 0]

``--robot``: a robot of the catalogue (``--driver sim+robot=NAME``). Writes the "Grid action (sim,
real arm motion)" section of docs/benchmarks.md (Baxter's), "Grid action (sim, real arm motion):
ROBOT" for another.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.grid import ACTIONS, GRID, Cell  # noqa: E402
from lfp_baxter.robots.description import DEFAULT_ROBOT, load_robot, robot_names  # noqa: E402

TITLE = "Grid action (sim, real arm motion)"

GOAL_WALL_S, GOAL_SIM_S = 0.120, 2.5


def random_walk(driver, rng, count, time_planning=False):
    """Perform ``count`` random non-blocked actions; per action: (wall s, sim s, plan s, observe s,
    true placement error m, camera-vs-truth error m, re-grasps, placement error as seen m)."""
    rows = []
    for _ in range(count):
        cell = driver.puck_cell
        action = next(ACTIONS[i] for i in rng.permutation(len(ACTIONS)) if GRID.step(cell, ACTIONS[i])[1])
        plan_s = np.nan
        if time_planning:  # the same plan perform() is about to make, timed on its own
            plan_t0 = time.perf_counter()
            driver.planner.plan(driver.arm_positions(), cell, GRID.step(cell, action)[0])
            plan_s = time.perf_counter() - plan_t0
        t0 = time.perf_counter()
        outcome = driver.perform(action)
        obs_t0 = time.perf_counter()
        driver.observe()
        done = time.perf_counter()
        rows.append((done - t0, outcome.duration_s, plan_s, done - obs_t0, outcome.detail["placement_error_m"],
                     outcome.detail["locator_error_m"], outcome.detail["regrasps"], outcome.detail["observed_error_m"]))
    return np.array(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=DEFAULT_ROBOT, choices=robot_names(), help="a robot of the catalogue")
    parser.add_argument("--actions", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args()

    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    config = SimConfig(robot=args.robot)

    rng = np.random.default_rng(args.seed)
    with tempfile.TemporaryDirectory() as cold_cache:
        os.environ["LFP_CACHE_DIR"] = cold_cache  # first visits: meshes converted, retracts searched
        t0 = time.perf_counter()
        driver = MujocoSimDriver(config).connect()
        connect_cold = time.perf_counter() - t0
        cold = random_walk(driver, rng, args.actions)
        searched_rest = len(list(GRID.cells())) - len(driver.planner.known_retracts())
        t0 = time.perf_counter()
        for cell in GRID.cells():  # the rest of the grid, so the warm walk never searches
            driver.planner.retract_point(cell)
        search_rest = time.perf_counter() - t0
        driver.close()
        t0 = time.perf_counter()
        tolerance_mm = config.placement_tolerance_m * driver.workspace.scale * 1000
        driver = MujocoSimDriver(config).connect()  # the same cache, now warm
        connect_warm = time.perf_counter() - t0
        driver.reset_puck(Cell(7, 4))
        warm = random_walk(driver, rng, args.actions, time_planning=True)
        driver.close()

    def stats(column):
        return f"{np.median(column) * 1000:.1f} / {np.percentile(column, 95) * 1000:.1f} / {column.max() * 1000:.1f}"

    both = np.vstack([cold, warm])  # placement does not depend on the cache
    wall_med, sim_med, sim_max = np.median(warm[:, 0]), np.median(warm[:, 1]), warm[:, 1].max()
    body = f"""
Command: `python bench/bench_grid_action.py{'' if args.robot == DEFAULT_ROBOT else ' --robot ' + args.robot} --actions {args.actions} --seed {args.seed}` ({machine()}, CPU only,
MuJoCo rendering through EGL/llvmpipe); {load_robot(args.robot).title}. A random walk of {args.actions} actions (blocked moves skipped),
default mode: mink IK for the waypoints, ruckig trajectories, MuJoCo physics at 4 ms steps, every
action closed through the camera (the puck located before and after the move, picked where it is
seen; drivers/grid_arm/closed_loop.py), and one 480 x 640 observation after each action as the policy takes
it. Wall time per action includes the looks. Placement errors over both walks ({2 * args.actions} actions).

| figure | median / p95 / max | goal |
|---|---|---|
| wall time per grid action, warm cache (ms) | {stats(warm[:, 0])} | <= {GOAL_WALL_S * 1000:.0f} ms |
| simulated duration of the move (s) | {np.median(warm[:, 1]):.2f} / {np.percentile(warm[:, 1], 95):.2f} / {sim_max:.2f} | <= {GOAL_SIM_S} s |
| of which: planning, IK + ruckig (ms) | {stats(warm[:, 2])} | |
| of which: observation render (ms) | {stats(warm[:, 3])} | |
| wall time per grid action, first visit of each cell (ms) | {stats(cold[:, 0])} | |
| placement error: the puck's true rest position to the target cell's centre (mm) | {stats(both[:, 4])} | driver enforces <= {tolerance_mm:g} (as seen) |
| placement error as the camera saw it: the puck located after the move to the target's centre (mm) | {stats(both[:, 7])} | <= {tolerance_mm:g} |
| the camera's position of the puck vs the truth after the move (mm) | {stats(both[:, 5])} | <= 2 median, <= 4 worst |
| actions that needed a re-grasp | {int(np.count_nonzero(both[:, 6]))} of {len(both)} | |

The first time the arm places the puck in a cell, the driver searches for a retract point from
which the camera sees the puck (two segmentation renders per candidate, the robot included); the
choice is cached on disk (`$LFP_CACHE_DIR`, default `~/.cache/lfp-baxter`), so this cost is paid once
per cell and workspace (searching the {searched_rest} cells the cold walk had not visited took
{search_rest:.1f} s, {search_rest / max(searched_rest, 1) * 1000:.0f} ms a cell). Driver start-up: {connect_cold:.2f} s cold (meshes converted), {connect_warm:.2f} s warm.

Goals: wall {'met' if wall_med <= GOAL_WALL_S else 'MISSED'} (median {wall_med * 1000:.0f} ms);
simulated duration {'met' if sim_max <= GOAL_SIM_S else f'met at the median ({sim_med:.2f} s), not for every move (max {sim_max:.2f} s)' if sim_med <= GOAL_SIM_S else 'MISSED'}.
"""
    print(body)
    if not args.no_write:
        write_section(TITLE if args.robot == DEFAULT_ROBOT else f"{TITLE}: {args.robot}", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
