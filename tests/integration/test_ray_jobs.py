"""The job graph on Ray (lfp/runtime/executors/ray_jobs.py) against the local executor, on a real one-node
Ray instance: the same files in the same order, failures named as before, progress shown as the
jobs go, a crashed worker's job run again, an interrupted run's processes stopped, and a real
training giving the very weights the local executor gives."""

import hashlib
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lfp_baxter.lfp.runtime.executors.ray_cluster import LOOPBACK, connect, keep_to_loopback
from lfp_baxter.lfp.runtime.job_graph import Job, WorkerError, call_command, run_jobs

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def up_episodes(tmp_path_factory):
    """The "up" predictor's episodes as the sim records them, in a thread of their own (begun
    before Ray starts, so the two overlap); call it for their folder."""
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
    from lfp_baxter.lfp.datasets.collect import collect
    from lfp_baxter.lfp.datasets.episodes import EpisodeStore
    from lfp_baxter.lfp.training.sequences import predictor_episodes

    data, errors = tmp_path_factory.mktemp("episodes"), []

    def record():
        try:
            with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
                collect(driver, EpisodeStore(data), [*predictor_episodes("up", "train"),
                                                     *predictor_episodes("up", "val")], progress=False)
        except BaseException as error:  # raised in the test that waits for them
            errors.append(error)

    thread = threading.Thread(target=record)
    thread.start()

    def ready() -> Path:
        thread.join()
        if errors:
            raise errors[0]
        return data

    yield ready
    thread.join()


@pytest.fixture(scope="module")
def ray_instance(up_episodes):
    keep_to_loopback()  # before ray is imported
    ray = pytest.importorskip("ray")  # the optional extra: lfp-baxter[ray]

    os.environ.pop("RAY_ADDRESS", None)  # a one-node instance of this test's own
    was_running = ray.is_initialized()
    connect(progress=False)
    yield ray
    if not was_running:
        ray.shutdown()


@pytest.fixture
def in_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # the jobs' processes import tests.support.ray_job_steps from the working directory


def _step(function: str, *arguments) -> list[str]:
    return call_command(f"tests.support.ray_job_steps:{function}", *map(str, arguments))


def _graph(folder: Path) -> list[Job]:
    first, second = folder / "first.txt", folder / "second.txt"
    return [Job("second", _step("stamp", second, "second done", 0, first), folder / "second.log", needs=("first",)),
            Job("first", _step("stamp", first, "first done", 0.15), folder / "first.log"),
            Job("bad", _step("fail", "boom"), folder / "bad.log"),
            Job("after bad", _step("stamp", folder / "never.txt", "-"), folder / "after.log", needs=("bad",))]


def _read(path: Path) -> dict[str, str]:
    return dict(line.split(" ", 1) for line in path.read_text().splitlines())


def test_the_one_node_instance_is_bound_to_loopback(ray_instance):
    assert [n["NodeManagerAddress"] for n in ray_instance.nodes()] == [LOOPBACK]
    assert ray_instance.get_runtime_context().gcs_address.startswith(f"{LOOPBACK}:")


def test_a_graph_runs_on_ray_as_it_runs_locally(ray_instance, in_root, tmp_path, capsys):
    outcome = {}
    for executor in ("local", "ray"):
        folder = tmp_path / executor
        started = []
        with pytest.raises(WorkerError) as error:
            run_jobs(_graph(folder), workers=2, threads=1, every_s=0.2, executor=executor,
                     on_start=lambda job: started.append(job.label))
        err = capsys.readouterr().err
        first, second = _read(folder / "first.txt"), _read(folder / "second.txt")
        assert float(second["start"]) >= float(first["end"])  # after what it needs, and it saw its file
        assert second["saw"] == f"start {first['start']}"
        assert sorted(started) == ["bad", "first", "second"] and started[-1] == "second"
        assert not (folder / "never.txt").exists()
        assert (folder / "second.log").read_text().endswith("second done\n")
        assert "bad: FAILED (exit 3)" in err and ": boom" in err and "after bad: not started" in err
        assert re.search(r"reproduce: \[.*first: step [0-3]/4", err)  # the running job's progress, as it went
        outcome[executor] = (str(error.value).replace(str(folder), "FOLDER"),
                             {p.name for p in folder.iterdir()}, first["parent"])
    assert outcome["ray"][:2] == outcome["local"][:2]
    assert outcome["local"][0] == "bad failed, see FOLDER/bad.log; after bad failed, see FOLDER/after.log"
    # Locally this process started the job's; on Ray, a Ray worker did.
    assert outcome["local"][2] == str(os.getpid()) != outcome["ray"][2]


def test_a_job_whose_worker_dies_is_run_again(ray_instance, in_root, tmp_path, capsys):
    attempts = tmp_path / "attempts.txt"
    run_jobs([Job("crashes once", _step("crash_once", attempts), tmp_path / "crash.log")], workers=1, threads=1,
             executor="ray")
    parents = attempts.read_text().split()
    assert len(parents) == 2 and parents[0] != parents[1]  # a new worker ran it again
    assert (tmp_path / "crash.log").read_text().strip() == "attempt 2"  # its log is the retry's alone
    assert re.search(r"crashes once: done in \d+ s: attempt 2", capsys.readouterr().err)


def test_an_interrupted_ray_run_stops_its_jobs(ray_instance, in_root, tmp_path):
    marker = tmp_path / "alive"

    def interrupt(job):
        deadline = time.monotonic() + 20
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_jobs([Job("forever", _step("forever", marker), tmp_path / "f.log")], workers=1, threads=1,
                 executor="ray", on_start=interrupt)
    time.sleep(1.0)
    last = marker.read_text()
    time.sleep(0.5)
    assert marker.read_text() == last  # the job's process is gone with its task


def test_a_training_on_ray_gives_the_local_executors_weights(ray_instance, up_episodes, tmp_path):
    # Training is deterministic on one CPU thread (seeded): the same request gives the same bytes.
    from lfp_baxter.lfp.prednet import PredNetConfig
    from lfp_baxter.lfp.training.predictor import TrainConfig
    from lfp_baxter.lfp.training.models_folder import TrainRequest, worker_payload

    data = up_episodes()
    model = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))

    def job(executor):
        request = TrainRequest(data=data, out=tmp_path / executor, model=model,
                               schedule=TrainConfig(max_epochs=1, samples_per_epoch=4), predictors=("up",))
        return [Job("train up", call_command("lfp_baxter.lfp.training.models_folder:train_worker", worker_payload(request, 1, False)),
                    tmp_path / executor / "up.log")]

    # Side by side, one CPU each: the local run in a thread while Ray runs the other.
    local = threading.Thread(target=run_jobs, args=(job("local"), 1, 1))
    local.start()
    run_jobs(job("ray"), 1, 1, executor="ray")
    local.join()
    weights = {e: hashlib.sha256((tmp_path / e / "up.safetensors").read_bytes()).hexdigest() for e in ("local", "ray")}
    assert weights["ray"] == weights["local"]
    assert "train up: val MSE" in (tmp_path / "ray" / "up.log").read_text()


def test_the_local_executor_never_imports_ray(tmp_path):
    # In a fresh interpreter: lfp reproduce's options and modules, and a job run by the default executor.
    code = f"""
import sys
from pathlib import Path
import lfp_baxter.lfp.app.reproduce
from lfp_baxter.lfp.app.cli import build_parser
from lfp_baxter.lfp.runtime.job_graph import Job, run_jobs
args = build_parser().parse_args(["reproduce", "--out", {str(tmp_path)!r}])
run_jobs([Job("a", [sys.executable, "-c", "print('ran')"], Path({str(tmp_path)!r}) / "a.log")], 1, 1,
         executor=args.executor)
print(args.executor, sorted(m for m in sys.modules if m.split(".")[0] == "ray"))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out.strip() == "local []" and (tmp_path / "a.log").read_text() == "ran\n"


def test_reproduce_on_a_ray_cluster_that_is_not_there_fails_before_any_work(tmp_path):
    run = subprocess.run([sys.executable, "-m", "lfp_baxter.lfp.app.cli", "reproduce", "--quick", "--out", str(tmp_path / "out"),
                          "--executor", "ray"], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "RAY_ADDRESS": "127.0.0.1:1"}, timeout=60)
    assert run.returncode == 2  # bad input
    assert run.stderr.startswith("lfp reproduce: error: could not join the Ray cluster at 127.0.0.1:1: nothing answers")
    assert not (tmp_path / "out").exists()  # nothing collected


def test_an_unknown_executor_or_a_cycle_is_refused(tmp_path):
    job = Job("a", [sys.executable, "-c", "pass"], tmp_path / "a.log")
    with pytest.raises(ValueError, match="unknown executor 'dask'; expected one of: local, ray"):
        run_jobs([job], 1, 1, executor="dask")
    cycle = [Job("a", job.command, job.log, needs=("b",)), Job("b", job.command, job.log, needs=("a",))]
    with pytest.raises(ValueError, match=r"a cycle among \['a', 'b'\]"):
        run_jobs(cycle, 1, 1)


def test_training_workers_side_by_side_keep_every_entry_of_training_json(tmp_path):
    # Jobs training into one models folder at the same time (on any executor) each merge their
    # predictor into training.json: none may be lost to another's write.
    from lfp_baxter.lfp.training.models_folder import merge_training_summary

    path = tmp_path / "training.json"

    def worker(k):
        for j in range(6):
            merge_training_summary(path, {f"p{k}-{j}": {"ratio": j}})

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(json.loads(path.read_text())) == 24
