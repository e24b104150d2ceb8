"""The job graph of :mod:`lfp_baxter.lfp.runtime.job_graph` on a two-node Ray cluster on loopback: spread, and a node that dies.

    python bench/ray_two_nodes.py [--out /tmp/ray-two-nodes]

Starts a head with no CPUs and two worker nodes of one CPU each (``ray.cluster_utils.Cluster``,
Ray's own multi-node harness, here on one machine, every node bound to 127.0.0.1), then with ``RAY_ADDRESS`` set to it, as a
user's shell would be: (1) four jobs of 1.5 s through ``run_jobs(executor="ray")``: they must run
on both nodes (each job records the raylet that started its worker), two at a time; (2) one job of
4 s whose node is removed while it runs: Ray runs it again on the other node and it finishes, its
log holding the retry's output alone. Exit status 0 when both hold.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lfp_baxter.lfp.runtime.executors.ray_cluster import LOOPBACK, keep_to_loopback  # noqa: E402
from lfp_baxter.lfp.runtime.job_graph import Job, run_jobs  # noqa: E402

# A job: records which raylet (node) started the Ray worker that started it, then sleeps.
STEP = ("import os, subprocess, sys, time; worker = os.getppid(); raylet = subprocess.run("
        "['ps', '-o', 'ppid=', '-p', str(worker)], capture_output=True, text=True).stdout.strip(); "
        "open(sys.argv[1], 'a').write(f'{raylet}\\n'); print('running', flush=True); time.sleep(float(sys.argv[2])); "
        "print('done')")


def _job(out: Path, label: str, seconds: float) -> Job:
    return Job(label, [sys.executable, "-c", STEP, str(out / f"{label}.nodes"), str(seconds)], out / f"{label}.log")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/ray-two-nodes"))
    args = parser.parse_args()
    keep_to_loopback()  # before ray is imported
    import ray
    from ray.cluster_utils import Cluster

    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "node_ip_address": LOOPBACK})
    nodes = [cluster.add_node(num_cpus=1, node_ip_address=LOOPBACK) for _ in range(2)]
    cluster.wait_for_nodes()
    os.environ["RAY_ADDRESS"] = cluster.address
    ok = True
    try:
        started = time.perf_counter()
        jobs = [_job(args.out, f"spread{k}", 1.5) for k in range(4)]
        run_jobs(jobs, workers=4, threads=1, every_s=1, executor="ray")
        raylets = {(args.out / f"{j.label}.nodes").read_text().split()[0] for j in jobs}
        seconds = time.perf_counter() - started
        print(f"ray_two_nodes: 4 jobs of 1.5 s on 2 nodes of 1 CPU: {seconds:.1f} s, on {len(raylets)} nodes")
        ok &= len(raylets) == 2

        long = _job(args.out, "long", 4)
        record = args.out / "long.nodes"

        def remove_its_node():
            while not record.exists():
                time.sleep(0.05)
            raylet = record.read_text().split()[0]
            cluster.remove_node(next(n for n in nodes if str(n.all_processes["raylet"][0].process.pid) == raylet),
                                allow_graceful=False)

        killer = threading.Thread(target=remove_its_node)
        killer.start()
        run_jobs([long], workers=1, threads=1, every_s=1, executor="ray")
        killer.join()
        ran_on = record.read_text().split()
        log = (args.out / "long.log").read_text().split()
        print(f"ray_two_nodes: the long job ran on {ran_on} (its first node removed), log {log}")
        ok &= len(ran_on) == 2 and ran_on[0] != ran_on[1] and log == ["running", "done"]
    finally:
        ray.shutdown()
        cluster.shutdown()
    print("ray_two_nodes:", "ok" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
