"""A Baxter behind the bridge, end to end, against the sim-direct driver, in one run.

    MUJOCO_GL=egl python bench/bench_baxter_chain.py [--repeats 10] [--sample 8]

The chain: a real ``rosmaster``, the Baxter stand-in on it (``lfp baxter-sim``: the simulation
behind Baxter's topics and trajectory action, as fast as the CPU can), ``lfp bridge --backend
baxter`` (BaxterRosHardware over rospy) and the Zenoh driver in this process, against
``open_driver("sim")`` in this process. Measured: one grid action (the two paths taking turns
call by call); every start of pushpull in single-image mode, and every ``--sample``-th start of
the other three groups, on both paths (success start for start; the evaluation's wall time, the
paths taking turns in chunks of starts); the stand-in's joint-state rate and the bridge's state
rate while the evaluation runs; and an e-stop pressed 0.3 s into a carry at real time (how long
until the arm is still, and that the start fails and the next one runs). Writes the "Baxter over
ROS" section of docs/benchmarks.md. Goals: a grid action and an evaluation <= 1.3x the sim-direct
one; joint states >= 100 Hz, bridge states >= 50 Hz under load; the arm still within 0.5 s of the
e-stop. Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.grid import Action, Cell  # noqa: E402
from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster, start_stand_in, stop_process, tell  # noqa: E402
from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT, free_port, start_bridge, stop_bridge  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import evaluate  # noqa: E402
from lfp_baxter.lfp.policy.config import PolicyConfig  # noqa: E402
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import get_task  # noqa: E402

MODELS = ROOT / "docs" / "results" / "models"
METRIC = "mse-minus-change"
GOAL = 1.3
CHUNK = 14  # starts per turn when the two paths take turns over an evaluation


def _grid_actions(drivers: dict, repeats: int) -> dict[str, list[float]]:
    times = {name: [] for name in drivers}
    for driver in drivers.values():
        driver.reset_puck(Cell(7, 4))
        driver.observe()
    for k in range(repeats):
        for name, driver in drivers.items():
            t0 = time.perf_counter()
            driver.perform(Action.UP if k % 2 == 0 else Action.DOWN)
            times[name].append((time.perf_counter() - t0) * 1000)
    return times


def _evaluate_in_turns(drivers: dict, task, mode: str, starts) -> tuple[dict, dict]:
    """Every start on both paths, in chunks taking turns; the results and wall time per path."""
    results = {name: [] for name in drivers}
    wall = {name: 0.0 for name in drivers}
    for first in range(0, len(starts), CHUNK):
        for name, driver in drivers.items():
            policy = CheckpointPolicy(MODELS, mode, PolicyConfig(metric=METRIC))(driver, task)
            t0 = time.perf_counter()
            results[name] += evaluate(driver, policy, task, starts[first:first + CHUNK], 50, progress=False)
            wall[name] += time.perf_counter() - t0
        done = min(first + CHUNK, len(starts))
        print(f"bench: {task.name} {mode}: {done}/{len(starts)} starts on both paths", file=sys.stderr, flush=True)
    return results, wall


def _joint_state_rate(master: str, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "lfp_baxter.drivers.baxter_ros.topic_rate", "/robot/joint_states",
                             str(seconds)], cwd=ROOT, env=ros_environment(master), stdout=subprocess.PIPE, text=True)


def _estop(url: str, stand_in, log_path: Path) -> dict:
    """An e-stop 0.3 s into the first carry at real time, the operator clearing it after 1 s."""
    task = get_task("pushpull")
    starts = task.starts[:2]

    def operator() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and "e-stop pressed" not in log_path.read_text():
            time.sleep(0.05)
        time.sleep(1.0)
        tell(stand_in, "release_estop", "reset", "enable", "realtime:0")

    tell(stand_in, "realtime:1", "estop_in_carry:0.3")
    helper = threading.Thread(target=operator, daemon=True)
    helper.start()
    with open_driver(url) as driver:
        results = evaluate(driver, CheckpointPolicy(MODELS, "single", PolicyConfig(metric=METRIC))(driver, task), task, starts, 50,
                           progress=False)
    helper.join(timeout=5)
    tell(stand_in, "realtime:0")
    stopped = re.search(r"the arm still after ([0-9.]+) s", log_path.read_text())
    return {"still_after_s": float(stopped.group(1)) if stopped else None, "first": results[0].error,
            "second_success": results[1].success, "second_error": results[1].error}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="grid actions per path")
    parser.add_argument("--sample", type=int, default=8, help="every N-th start of the three other groups")
    args = parser.parse_args()
    torch.set_num_threads(1)
    log_path = Path(tempfile.mkdtemp(prefix="bench-baxter-")) / "stand_in.log"
    figures: dict = {}
    with rosmaster() as master, open(log_path, "w") as log:
        stand_in = start_stand_in(master, "--realtime-factor", "0", log=log)
        port = free_port()
        bridge = start_bridge(port, "benchbaxter", "--backend", "baxter", env=ros_environment(master))
        url = f"zenoh://127.0.0.1:{port}/benchbaxter"
        try:
            with open_driver("sim") as direct, open_driver(url) as ros:
                drivers = {"direct": direct, "ros": ros}
                figures["action_ms"] = _grid_actions(drivers, args.repeats)
                pushpull = get_task("pushpull")
                rate = _joint_state_rate(master, 5.0)
                link = ros.hardware._bridge
                recording = link.record_states()
                t0 = time.monotonic()
                figures["main"] = _evaluate_in_turns(drivers, pushpull, "single", pushpull.starts)
                states = recording.stop()
                span = states[-1].stamp - states[0].stamp if len(states) > 1 else float("nan")
                # The bridge's rate while the evaluation ran (its states are stamped on the robot's clock).
                figures["bridge_hz"] = (len({s.stamp for s in states}) - 1) / span
                figures["evaluation_span_s"] = time.monotonic() - t0
                figures["joint_state_rate"] = json.loads(rate.communicate(timeout=60)[0])
                figures["others"] = {}
                for task_name, mode in (("pushpull", "sequence"), ("movetopos", "single"), ("movetopos", "sequence")):
                    task = get_task(task_name)
                    figures["others"][(task_name, mode)] = _evaluate_in_turns(drivers, task, mode,
                                                                              task.starts[::args.sample])[0]
            figures["estop"] = _estop(url, stand_in, log_path)
        finally:
            stop_bridge(bridge)
            stop_process(stand_in)

    results, wall = figures["main"]
    action = {name: float(np.median(times)) for name, times in figures["action_ms"].items()}
    action_ratio = action["ros"] / action["direct"]
    ratio = wall["ros"] / wall["direct"]

    def agreement(group: dict) -> tuple[int, int, int, int]:
        same = sum(a.success == b.success for a, b in zip(group["ros"], group["direct"]))
        return (same, len(group["direct"]), sum(r.success for r in group["ros"]),
                sum(r.success for r in group["direct"]))

    rows = [f"| pushpull single | every start ({len(results['direct'])}) | {agreement(results)[2]} | "
            f"{agreement(results)[3]} | {agreement(results)[0]} of {agreement(results)[1]} | "
            f"{sum(a.visited == b.visited for a, b in zip(results['ros'], results['direct']))} |"]
    for (task_name, mode), group in figures["others"].items():
        same, n, ros_ok, direct_ok = agreement(group)
        rows.append(f"| {task_name} {mode} | every {args.sample}th ({n}) | {ros_ok} | {direct_ok} | {same} of {n} | "
                    f"{sum(a.visited == b.visited for a, b in zip(group['ros'], group['direct']))} |")
    errors = [r.error for group in (results, *figures["others"].values()) for r in group["ros"] if r.error]
    rate = figures["joint_state_rate"]
    estop = figures["estop"]
    met = lambda ok: "met" if ok else "missed"  # noqa: E731
    body = "\n".join([
        f"Written by `python bench/bench_baxter_chain.py --repeats {args.repeats} --sample {args.sample}` on "
        f"{machine()}: a real rosmaster, the Baxter stand-in on it (`lfp baxter-sim --realtime-factor 0`), "
        "`lfp bridge --backend baxter` (rospy; its own process) and the Zenoh driver here, against the sim "
        "driver in this process, in the same run. The committed predictors, `mse-minus-change`, one torch thread.",
        "",
        "| | sim-direct | through ROS + Zenoh | ratio |",
        "|---|---|---|---|",
        f"| one grid action, median of {args.repeats} (ms) | {action['direct']:.1f} | {action['ros']:.1f} | "
        f"**{action_ratio:.2f}** |",
        f"| evaluation of every pushpull start, single-image (s) | {wall['direct']:.1f} | {wall['ros']:.1f} | "
        f"**{ratio:.2f}** |",
        "",
        "| group | starts | successes through ROS | successes sim-direct | same verdict | same cells visited |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"Driver errors through ROS: {len(errors)}" + (f" ({'; '.join(errors[:3])})" if errors else "") + ".",
        f"The stand-in's `/robot/joint_states` while the evaluation ran: {rate['hz']:.1f} Hz "
        f"({rate['distinct_stamps']} distinct stamps in {rate['seconds']:g} s, largest gap "
        f"{rate['largest_gap_s'] * 1000:.1f} ms); the bridge's Zenoh joint states: {figures['bridge_hz']:.1f} Hz "
        f"over the {figures['evaluation_span_s']:.0f} s of the evaluation.",
        f"An e-stop pressed 0.3 s into a carry at real time: the arm still (<= 0.01 rad/s) after "
        f"{estop['still_after_s']} s of robot time; that start: {estop['first']!r}; the next start, after the operator released, "
        f"reset and enabled the robot: {'success' if estop['second_success'] else 'failure'}"
        f"{'' if estop['second_error'] is None else ' (' + estop['second_error'] + ')'}.",
        "",
        f"Goals: a grid action <= {GOAL}x: {met(action_ratio <= GOAL)} ({action_ratio:.2f}x); an evaluation <= "
        f"{GOAL}x: {met(ratio <= GOAL)} ({ratio:.2f}x); joint states >= 100 Hz: {met(rate['hz'] >= 99.5)}; bridge "
        f"states >= 50 Hz under load: {met(figures['bridge_hz'] >= 50)}; the arm still within 0.5 s of the e-stop: "
        f"{met(estop['still_after_s'] is not None and estop['still_after_s'] <= 0.5)}.",
    ])
    write_section("Baxter over ROS", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
