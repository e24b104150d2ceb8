"""The room watched in every view (the camera's pose, the light): the residual on an unmoved
camera, and what the watch costs a view.

    MUJOCO_GL=egl python bench/bench_view_watch.py [--actions 8] [--seed 0]

The arm sim, calibrated at connect, walks ``--actions`` random grid actions; every view the
driver takes (the looks inside each action included) is checked against the calibrated pose
(``lfp_baxter.calibration.camera.pose_watch``) and its light measured and followed
(``lfp_baxter.calibration.perception.room_model``): the residual's spread on these unmoved frames,
with the arm about, is what ``RESIDUAL_LIMIT_PX`` must stand well above, and no correction may
fire. The watch's cost per view (the pose check and the room's update together) is timed there
(one OpenCV thread); then the same with the light stepped to 80 % after calibration, where the
room's background is remade.
Then a kinematic sim whose camera is knocked by 3 px after that calibration: the cost of the view
that re-estimates the pose, and of a robot image once the camera has moved (registered into the
calibrated view) against an unmoved one. Writes the "The room watched" section of docs/benchmarks.md.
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

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.report import machine, time_call, write_section  # noqa: E402
from lfp_baxter.calibration.camera.pose_watch import RESIDUAL_LIMIT_PX  # noqa: E402
from lfp_baxter.core.grid import ACTIONS, Cell  # noqa: E402
from lfp_baxter.drivers.registry import open_driver  # noqa: E402


def _timed_watch(perception, residuals: list, costs: list, corrections: list, room_costs: list) -> None:
    """Every check of ``perception``'s watch recorded (its residual, its cost, its correction),
    and every update of its room model timed."""
    check, update = perception.camera_watch.check, perception.room.update

    def timed(*args, **kwargs):
        start = time.perf_counter()
        result = check(*args, **kwargs)
        costs.append(time.perf_counter() - start)
        residuals.append(result.residual.residual_px)
        corrections.append(result.correction)
        return result

    def timed_update(*args, **kwargs):
        start = time.perf_counter()
        result = update(*args, **kwargs)
        room_costs.append(time.perf_counter() - start)
        corrections.extend(c for c in result.corrections)
        return result

    perception.camera_watch.check = timed
    perception.room.update = timed_update


def _walk(driver, rng, actions: int) -> int:
    """``actions`` random grid actions that stay on the grid, each followed by a view."""
    driver.reset_puck(Cell(7, 4))
    done = 0
    while done < actions:
        action = ACTIONS[rng.integers(len(ACTIONS))]
        dx, dy = action.delta
        if not driver.grid.contains(Cell(driver.puck_cell.x + dx, driver.puck_cell.y + dy)):
            continue
        driver.perform(action)
        driver.observe()
        done += 1
    return done


def _stats(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{np.median(values):.2f} / {np.percentile(values, 95):.2f} / {values.max():.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--actions", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    residuals, costs, corrections, room_costs = [], [], [], []
    folder = Path(tempfile.mkdtemp()) / "cal"
    with open_driver("sim") as driver:
        driver.calibration.save(folder)
        _timed_watch(driver.perception, residuals, costs, corrections, room_costs)
        done = _walk(driver, rng, args.actions)
    unmoved = [r for r in residuals if r is not None]
    fired = sum(c is not None for c in corrections)
    both = np.array(costs) + np.array(room_costs)  # one update per checked view
    stepped_costs, stepped_room, stepped_corrections = [], [], []
    with open_driver("sim+perturb=light-step=0.8:2", calibration_dir=folder) as driver:
        _timed_watch(driver.perception, [], stepped_costs, stepped_corrections, stepped_room)
        _walk(driver, rng, args.actions)
    stepped = np.array(stepped_costs) + np.array(stepped_room)
    light_kinds = [c["kind"] for c in stepped_corrections if c is not None]

    with open_driver("sim+kinematic", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        frame = _unkeyed(driver.hardware.camera_frame())
        nominal_ms = time_call(lambda: driver.perception.robot_image(frame))
        repeated, repeated_room = [], []
        image = driver.observe().image
        for _ in range(200):  # each alone, one frame over and over: the machine's load shows less
            start = time.perf_counter()
            driver.perception.camera_watch.check(frame.image, None, Cell(4, 3))
            middle = time.perf_counter()
            driver.perception.room.update(image)
            repeated.append((middle - start) * 1000)
            repeated_room.append((time.perf_counter() - middle) * 1000)
    # knocked at frame 2: after the two start-up looks (the puck's measurement), at the frame below
    with open_driver("sim+kinematic+perturb=camera-knock=3:0:2", calibration_dir=folder) as driver:
        driver.reset_puck(Cell(4, 3))
        frame = _unkeyed(driver.hardware.camera_frame())
        start = time.perf_counter()
        driver.perception.robot_image(frame)
        correcting_ms = (time.perf_counter() - start) * 1000
        (correction,) = driver.perception.last_check.corrections
        moved_ms = time_call(lambda: driver.perception.robot_image(frame))

    body = f"""Command: `python bench/bench_view_watch.py --actions {args.actions} --seed {args.seed}` ({machine()},
one OpenCV thread). The arm sim calibrated at connect, {done} random grid actions; every view the
driver took ({len(residuals)}, the looks inside the actions included, the arm in view at its
retract points) checked against the calibrated pose: the grid's paint sampled across each
projected line at {driver.perception.camera_watch.sampler.samples} points, the arm's silhouette and the puck's cell left out.

| figure | median / p95 / max | |
|---|---|---|
| residual on the unmoved camera (px) | {_stats(unmoved)} | the limit: {RESIDUAL_LIMIT_PX} px |
| the camera's check per view (ms) | {_stats(np.array(costs) * 1000)} | |
| the room's update per view (ms) | {_stats(np.array(room_costs) * 1000)} | |
| **the whole watch per view (ms)** | {_stats(both * 1000)} | the goal: <= 2 ms |
| the same, the light stepped to 80 % after calibration (ms) | {_stats(stepped * 1000)} | corrections: {", ".join(light_kinds) or "none"} |

The camera's check and the room's update on one frame 200 times over: median {np.median(repeated):.2f} and
{np.median(repeated_room):.2f} ms, fastest {min(repeated):.2f} and {min(repeated_room):.2f} ms (load average
{os.getloadavg()[0]:.1f} on the machine's cores while it ran).
Corrections fired in the unchanged room: {fired} of {len(residuals)} views.
The camera knocked by 3 px after calibration (kinematic sim): the view that re-estimates the pose
took {correcting_ms:.0f} ms (grid detection, pose, the background carried into the new view, the
arm's model re-posed), and found a move of {correction['moved_cm']:.2f} cm and
{correction['turned_deg']:.2f} degrees. A robot image (arm removal, undistortion, the watch) then
costs {moved_ms:.1f} ms registered into the calibrated view, against {nominal_ms:.1f} ms with the
camera unmoved.
"""
    write_section("The room watched", body)
    print(body)


def _unkeyed(frame):
    """The frame as a new one each time (no key: its robot image is made again, not reused)."""
    import dataclasses

    return dataclasses.replace(frame, key=None)


if __name__ == "__main__":
    main()
