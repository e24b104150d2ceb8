"""A Baxter behind the bridge, end to end: a real rosmaster, the Baxter stand-in on it (the
simulation behind Baxter's own topics and trajectory action, its own process), ``lfp bridge
--backend baxter`` (BaxterRosHardware over rospy, its own process) and the learning side's
Zenoh driver in this process. The evaluation through the chain must equal the sim-direct one,
the conformance kit must pass it, and an e-stop mid-carry must stop the arm and cost one start."""

import re
import threading
import time
from pathlib import Path

import pytest
import torch

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster, start_stand_in, stop_process, tell
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.tasks.catalogue import get_task

MODELS = Path(__file__).resolve().parents[2] / "docs" / "results" / "models"
PUSHPULL, MOVETOPOS = get_task("pushpull"), get_task("movetopos")


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """rosmaster + stand-in (as fast as the CPU can) + the Baxter bridge; yields the driver URL,
    the stand-in's process and its log."""
    folder = tmp_path_factory.mktemp("baxter-chain")
    log_path = folder / "stand_in.log"
    with rosmaster() as master, open(log_path, "w") as log:
        stand_in = start_stand_in(master, "--realtime-factor", "0", log=log)
        port = free_port()
        try:
            bridge = start_bridge(port, "rosbaxter", "--backend", "baxter", env=ros_environment(master))
        except Exception:
            stop_process(stand_in)
            raise
        try:
            yield f"zenoh://127.0.0.1:{port}/rosbaxter", stand_in, log_path
        finally:
            stop_bridge(bridge)
            stop_process(stand_in)


def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    return threads


@pytest.mark.slow
def test_an_evaluation_through_ros_equals_the_sim_direct_one(chain):
    """A sample of starts here (bench/bench_baxter_chain.py runs every pushpull start in
    single-image mode and a sample of every other group)."""
    url, _, _ = chain
    groups = [(PUSHPULL, "single", (Cell(1, 0), Cell(3, 1))), (MOVETOPOS, "sequence", MOVETOPOS.starts[67:68])]
    threads = _one_thread()
    try:
        results = {}
        for name, spec in (("ros", url), ("direct", "sim")):
            with open_driver(spec) as driver:
                results[name] = [evaluate(driver, CheckpointPolicy(MODELS, mode, PolicyConfig(recovery="none"))(driver, task),
                                          task, starts, 50, progress=False) for task, mode, starts in groups]
    finally:
        torch.set_num_threads(threads)
    for through_ros, direct in zip(results["ros"], results["direct"]):
        assert [r.error for r in through_ros] == [None] * len(direct)
        assert [(r.start, r.success, r.visited) for r in through_ros] == [(r.start, r.success, r.visited)
                                                                           for r in direct]
    assert any(r.steps > 1 for group in results["ros"] for r in group)


@pytest.mark.slow
def test_the_conformance_kit_passes_the_baxter_bridge(chain):
    from lfp_baxter.drivers.zenoh_remote.conformance import Settings, run_conformance

    url, stand_in, _ = chain
    tell(stand_in, "realtime:1")  # a robot runs in real time; the kit checks stops against it
    try:
        results = run_conformance(url, motion=True, gripper=True, settings=Settings(connect_timeout_s=10.0))
    finally:
        tell(stand_in, "realtime:0")
    failed = [(r.name, r.detail) for r in results if not r.passed]
    assert not failed and len(results) >= 19


@pytest.mark.slow
def test_an_estop_mid_carry_stops_the_arm_fails_that_start_and_the_evaluation_goes_on(chain):
    url, stand_in, log_path = chain
    task, starts = PUSHPULL, PUSHPULL.starts[:2]
    policy = CheckpointPolicy(MODELS, "single", PolicyConfig(recovery="none"))
    threads = _one_thread()

    def operator():
        """Waits for the stand-in to say the e-stop was pressed, then releases, resets, enables."""
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and "e-stop pressed" not in log_path.read_text():
            time.sleep(0.05)
        time.sleep(1.0)
        tell(stand_in, "release_estop", "reset", "enable", "realtime:0")

    try:
        tell(stand_in, "realtime:1", "estop_in_carry:0.3")
        helper = threading.Thread(target=operator, daemon=True)
        helper.start()
        with open_driver(url) as driver:
            results = evaluate(driver, policy(driver, task), task, starts, 50, progress=False)
        helper.join(timeout=5)
        with open_driver("sim") as driver:
            direct = evaluate(driver, policy(driver, task), task, starts[1:], 50, progress=False)
    finally:
        tell(stand_in, "realtime:0")
        torch.set_num_threads(threads)
    stopped = re.search(r"the arm still after ([0-9.]+) s", log_path.read_text())
    assert stopped and float(stopped.group(1)) <= 0.5, log_path.read_text()[-2000:]
    assert not results[0].success and "e-stop" in (results[0].error or ""), results[0].error
    assert results[1].error is None and (results[1].success, results[1].visited) == (direct[0].success,
                                                                                       direct[0].visited)
