"""``lfp evaluate --executor ray`` on a two-node Ray cluster on loopback: a head (resource
``node-a``) and a worker node (``node-b``), each its own raylet process (``ray.cluster_utils.Cluster``,
Ray's own multi-node test tool), every node bound to 127.0.0.1 and reached there. The robots'
actors are pinned to the nodes by those resources; the trajectories equal the local executor's
start for start, and a worker node killed mid-run has its start finish on the other node."""

import json
import os
import socket
import threading
import time

import pytest

from lfp_baxter.lfp.runtime.executors.ray_cluster import LOOPBACK, connect, keep_to_loopback

keep_to_loopback()  # before ray is imported
ray = pytest.importorskip("ray")

from lfp_baxter.lfp.app.cli import main  # noqa: E402
from tests.support.prednet_helpers import write_untrained_models  # noqa: E402

LOG = "trajectories-movetopos-sequence.jsonl"


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return write_untrained_models(tmp_path_factory.mktemp("models"))


@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    os.environ.setdefault("MUJOCO_GL", "egl")
    # A lost node is noticed within about a second (the default is about 15 s).
    fast = {"health_check_period_ms": 200, "health_check_timeout_ms": 500, "health_check_failure_threshold": 2}
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "resources": {"node-a": 1}, "include_dashboard": False, "_system_config": fast,
        "node_ip_address": LOOPBACK})
    nodes = {"node-a": cluster.head_node,
             "node-b": cluster.add_node(num_cpus=1, resources={"node-b": 1}, node_ip_address=LOOPBACK)}
    try:
        cluster.wait_for_nodes()
        os.environ["RAY_ADDRESS"] = cluster.address  # what the CLI's executor joins
        yield cluster, nodes
    finally:
        os.environ.pop("RAY_ADDRESS", None)
        ray.shutdown()
        cluster.shutdown()


def arguments(models, out, *extra, sample: int = 4):
    return ["evaluate", "--models", str(models), "--out", str(out), "--task", "movetopos", "--mode", "sequence",
            "--sample", str(sample), "--max-steps", "4", "--threads", "1", *extra]


# Enough starts that node-b still holds work when it is killed after the first line is in: with
# few, a fast machine finished them before the kill took effect (node-b then never left).
KILL_SAMPLE = 12


def without_robot(line: str) -> dict:
    entry = json.loads(line)
    entry.pop("robot", None)
    return entry


def _listening(process) -> list[str]:
    """The addresses ``process`` listens on (TCP) or receives on (UDP)."""
    return [c.laddr.ip for c in process.net_connections(kind="inet")
            if c.status == "LISTEN" or c.type == socket.SOCK_DGRAM]


def test_every_node_binds_and_is_reached_on_loopback(cluster):
    # First in this file: both nodes are still up.
    psutil = pytest.importorskip("psutil")
    the_cluster, nodes = cluster
    connect(progress=False)  # as the CLI's executor joins RAY_ADDRESS
    assert the_cluster.address.startswith(f"{LOOPBACK}:")
    assert ray.get_runtime_context().gcs_address.startswith(f"{LOOPBACK}:")
    assert sorted(n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]) == [LOOPBACK, LOOPBACK]
    assert ray.util.get_node_ip_address() == LOOPBACK  # the driver's own node address
    processes = []
    for node in nodes.values():
        for infos in node.all_processes.values():
            for info in infos:
                process = psutil.Process(info.process.pid)
                processes += [process, *process.children(recursive=True)]  # a raylet's workers too
    listening = {address for process in processes for address in _listening(process)}
    assert listening and listening <= {LOOPBACK, f"::ffff:{LOOPBACK}"}, listening


def test_pinned_robots_give_the_local_trajectories_and_a_killed_node_hands_its_start_over(
        models, cluster, tmp_path, capsys):
    _, nodes = cluster
    assert main(arguments(models, tmp_path / "local", "--driver", "sim+kinematic", "--no-progress",
                          sample=KILL_SAMPLE)) == 0
    expected = (tmp_path / "local" / LOG).read_text().splitlines()

    out = tmp_path / "ray"
    killed = {}

    def kill_node_b_once_the_first_line_is_in() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not ((out / LOG).exists() and (out / LOG).read_text().strip()):
            time.sleep(0.02)
        killed["lines"] = (out / LOG).read_text().count("\n") if (out / LOG).exists() else 0
        nodes["node-b"].kill_raylet()  # its actor dies with it, mid-trajectory

    killer = threading.Thread(target=kill_node_b_once_the_first_line_is_in, daemon=True)
    killer.start()
    code = main(arguments(models, out, "--executor", "ray", "--driver", "sim+kinematic", "--driver", "sim+kinematic",
                          "--robot-resource", "node-a", "--robot-resource", "node-b", sample=KILL_SAMPLE))
    killer.join(10)
    err = capsys.readouterr().err
    assert code == 0, err
    assert 1 <= killed["lines"] < len(expected), "the node was not killed mid-run"

    lines = (out / LOG).read_text().splitlines()
    assert [without_robot(line) for line in lines] == [without_robot(line) for line in expected]
    robots = {r["name"]: r for r in json.loads((out / "summary.json").read_text())["robots"]}
    assert "Ray actor died" in robots["sim+kinematic#2"]["dropped"]  # node-b's robot left the fleet
    assert robots["sim+kinematic#1"]["dropped"] is None
    assert robots["sim+kinematic#1"]["starts"] + robots["sim+kinematic#2"]["starts"] == len(expected)
    by_robot = [json.loads(line)["robot"] for line in lines]
    assert by_robot.count("sim+kinematic#2") == robots["sim+kinematic#2"]["starts"]
    assert "goes to the other robots" in err  # the start node-b held finished on node-a
    # Each robot ran on the node its resource named.
    assert robots["sim+kinematic#1"]["node"] == nodes["node-a"].node_id
    assert robots["sim+kinematic#2"]["node"] == nodes["node-b"].node_id


def test_a_robot_resource_no_node_has_is_refused_by_name(models, cluster, tmp_path, capsys):
    assert main(arguments(models, tmp_path / "e", "--executor", "ray", "--driver", "sim+kinematic",
                          "--driver", "sim+kinematic", "--robot-resource", "node-a",
                          "--robot-resource", "baxter-z")) == 2
    assert "no node of the Ray cluster has the resource 'baxter-z'" in capsys.readouterr().err
