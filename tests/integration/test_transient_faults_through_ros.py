"""The robot side recovering by itself through the ROS chain: rosmaster, the Baxter stand-in in
real time and ``lfp bridge --backend baxter`` (as tests/integration/test_baxter_chain.py starts
them), the real client, a second link watching every status and result. The stand-in's console
drops ``/robot/joint_states`` for 3 s mid-carry and restores it; nothing is restarted, nobody acts.
Measured figures are printed: run with -s."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import torch

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster, start_stand_in, stop_process, tell
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
from lfp_baxter.lfp.tasks.catalogue import get_task
from tests.support.bridge_watch import (BACK_WITHIN_S, CarryWatch, back_after, figure, no_nan, pick_place_from,
                                        smooth_move, watch)

MODELS = Path(__file__).resolve().parents[2] / "docs" / "results" / "models"

@pytest.fixture
def ros_chain(tmp_path):
    """rosmaster, the Baxter stand-in in real time and ``lfp bridge --backend baxter`` (as
    tests/integration/test_baxter_chain.py starts them); yields the stand-in, the client and a watcher."""
    with rosmaster() as master, open(tmp_path / "stand_in.log", "w") as log:
        stand_in = start_stand_in(master, "--realtime-factor", "1", log=log)
        port, bridge = free_port(), None
        try:
            bridge = start_bridge(port, "rostransient", "--backend", "baxter", env=ros_environment(master))
            client = ZenohHardware(ZenohLink(robot_id="rostransient", endpoint=f"tcp/127.0.0.1:{port}",
                                             connect_timeout_s=30.0, transient_timeout_s=30.0))
            client.open()
            watcher, everything = watch(port, "rostransient")
            try:
                yield stand_in, client, everything, watcher, f"zenoh://127.0.0.1:{port}/rostransient"
            finally:
                watcher.close()
                client.close()
        finally:
            if bridge is not None:
                stop_bridge(bridge)
            stop_process(stand_in)


@pytest.mark.slow
def test_joint_states_dropped_mid_carry_through_ros_and_the_chain_recovers_by_itself(ros_chain):
    stand_in, client, everything, _, _ = ros_chain
    seconds, dropped_for = 1.5, 3.0
    dropped = {}

    def robot_side():
        """Once the pick_place executes: its carry begins after segment 1 and the gripper's close."""
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not any(s.state == "executing"
                                                      for _, s in everything.statuses_since(started)):
            time.sleep(0.01)
        time.sleep(seconds + 1.0)  # into the carry
        tell(stand_in, "drop:joint_states")
        dropped["at"] = time.monotonic()
        time.sleep(dropped_for)
        tell(stand_in, "restore:joint_states")
        dropped["back"] = time.monotonic()

    helper = threading.Thread(target=robot_side, daemon=True)
    started = time.monotonic()
    helper.start()
    with pytest.raises(DriverError) as failure:  # no state mid-carry: this pick_place fails, saying why
        client.pick_place(pick_place_from(client.arm_position(), seconds))
    figure("ROS chain: the client's error", f"{type(failure.value).__name__}: {failure.value}")
    client.recover()  # no restart, nobody at the robot
    recovered = time.monotonic()
    helper.join(timeout=10)
    assert "back" in dropped
    results = everything.results_since(started)
    assert len(results) == 1 and no_nan(results[0]) and results[0].outcome != "succeeded", results
    figure("ROS chain: the pick_place's result", f"{results[0].outcome}: {results[0].error}")
    assert not everything.malformed
    faults = [s for _, s in everything.statuses_since(started) if s.state == "fault"]
    assert faults and all(s.fault_kind == "transient" for s in faults), faults
    back = back_after(everything, dropped["back"])
    assert back is not None and back[0] - dropped["back"] <= BACK_WITHIN_S, back
    figure("ROS chain: status out of fault after restore:joint_states (s)", f"{back[0] - dropped['back']:.2f}")
    figure("ROS chain: recover() returned after restore:joint_states (s)", f"{recovered - dropped['back']:.2f}")
    q = client.arm_position()
    assert client.follow(smooth_move(q, q + [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0))


@pytest.mark.slow
def test_an_evaluation_through_ros_runs_every_start_though_joint_states_drop_mid_carry(ros_chain):
    """What the independent check saw, end to end: joint states gone for 3 s in a carry; the
    evaluation goes on through every start, nobody restarting anything."""
    stand_in, _, everything, watcher, url = ros_chain
    task = get_task("pushpull")
    starts = task.starts[:2]
    policy = CheckpointPolicy(MODELS, "single", PolicyConfig(recovery="none"))
    dropped = {}

    def drop_for_3_s():
        time.sleep(0.3)
        tell(stand_in, "drop:joint_states")
        dropped["at"] = time.monotonic()
        time.sleep(3.0)
        tell(stand_in, "restore:joint_states")
        dropped["back"] = time.monotonic()

    carry = CarryWatch(drop_for_3_s)
    watcher.add_listener(carry)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with open_driver(url) as driver:
            results = evaluate(driver, policy(driver, task), task, starts, 50, progress=False)
        watcher.remove_listener(carry)
        with open_driver("sim") as driver:
            direct = evaluate(driver, policy(driver, task), task, starts[1:], 50, progress=False)
    finally:
        torch.set_num_threads(threads)
    assert "back" in dropped, "no carry seen"
    assert len(results) == len(starts), results  # every start run: the robot side recovered by itself
    first = results[0]  # failed as a robot fault, or handed back and run again (lfp.evaluation.evaluate)
    assert first.error is None or first.error.startswith("StaleFrameError"), first.error
    assert results[1].error is None and (results[1].success, results[1].visited) == (direct[0].success,
                                                                                       direct[0].visited)
    faults = [s for at, s in list(everything.statuses) if s.state == "fault" and at >= dropped["at"]]
    assert faults and all(s.fault_kind == "transient" for s in faults), faults
    hit = everything.results_since(dropped["at"])[0]  # the command the drop ended: one well-formed result
    assert no_nan(hit) and hit.outcome != "succeeded", hit
    figure("ROS chain, evaluation: the dropped command's result", f"{hit.outcome} in segment "
           f"{getattr(hit, 'segment', '-')}: {hit.error}")
