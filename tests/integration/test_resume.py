"""Resumable ``lfp evaluate``: a run killed with SIGKILL keeps its finished starts, the rerun runs
only the rest, and the result equals an uninterrupted run's (lfp/evaluation/resume.py)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lfp_baxter.lfp.app.cli import main
from tests.support.prednet_helpers import write_untrained_models

ROOT = Path(__file__).resolve().parents[2]
LOG = "trajectories-movetopos-sequence.jsonl"


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return write_untrained_models(tmp_path_factory.mktemp("models"))


def arguments(models: Path, out: Path, max_steps: int = 4) -> list[str]:
    return ["evaluate", "--models", str(models), "--out", str(out), "--task", "movetopos", "--mode", "sequence",
            "--driver", "sim+kinematic", "--sample", "4", "--max-steps", str(max_steps), "--threads", "1"]


def test_a_killed_evaluation_resumes_with_only_the_starts_it_had_not_finished(models, tmp_path, capsys, monkeypatch):
    # The straight run. The local executor never imports Ray: here an `import ray` fails.
    straight = tmp_path / "straight"
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "ray", None)
        assert main(arguments(models, straight) + ["--no-progress"]) == 0
    expected = (straight / LOG).read_text().splitlines()
    total = len(expected)
    assert total >= 5

    # The same run killed once a few lines are in its log.
    out = tmp_path / "resumed"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    killed = subprocess.Popen([sys.executable, "-m", "lfp_baxter.lfp.app.cli", *arguments(models, out), "--no-progress"],
                              cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and killed.poll() is None:
            if (out / LOG).exists() and (out / LOG).read_text().count("\n") >= 1:
                break
            time.sleep(0.02)
        killed.send_signal(signal.SIGKILL)
    finally:
        killed.wait(10)
    assert killed.returncode == -signal.SIGKILL, "the run ended before it was killed"
    kept = (out / LOG).read_text().count("\n")
    assert 1 <= kept < total
    assert (out / LOG.replace(".jsonl", ".spec.json")).exists()

    capsys.readouterr()
    assert main(arguments(models, out)) == 0
    err = capsys.readouterr().err
    assert f"{kept} of {total} starts kept" in err
    progress = [line for line in err.splitlines() if line.startswith("[")]
    assert len(progress) == total - kept  # only the starts the killed run had not finished ran
    assert progress[0].startswith(f"[1/{total - kept}]")
    assert (out / LOG).read_text().splitlines() == expected  # in the order of the starts, line for line
    assert json.loads((out / "summary.json").read_text()) == json.loads((straight / "summary.json").read_text())

    # A rerun with everything kept runs nothing (and opens no robot).
    assert main(arguments(models, out)) == 0
    assert f"{total} of {total} starts kept" in capsys.readouterr().err


def test_a_torn_last_line_is_dropped_and_a_spec_change_starts_afresh(tmp_path, capsys):
    from lfp_baxter.core.grid import Cell
    from lfp_baxter.lfp.evaluation.resume import ResumableLog, spec_path
    from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult

    def result(x: int) -> TrajectoryResult:
        return TrajectoryResult("movetopos", "single", "mse", Cell(x, 0), [Cell(x, 0)], [], [], False, 0, 3,
                                False, None, False)

    starts = [Cell(x, 0) for x in range(4)]
    spec = {"version": 1, "task": "movetopos", "mode": "single", "max_steps": 5}
    path = tmp_path / "trajectories-movetopos-single.jsonl"
    log = ResumableLog.open(path, spec, starts)
    assert log.todo == starts and json.loads(spec_path(path).read_text()) == spec
    path.write_text(result(2).to_json() + "\n" + result(0).to_json() + "\n" + result(1).to_json()[:30])
    log = ResumableLog.open(path, spec, starts)
    assert "dropped a torn last line" in capsys.readouterr().err
    assert log.todo == [Cell(1, 0), Cell(3, 0)]
    assert path.read_text().count("\n") == 2 and path.read_text().endswith("\n")  # ready to append to
    merged = log.finish([result(3), result(1)])
    assert [r.start for r in merged] == starts
    assert path.read_text().splitlines() == [result(x).to_json() for x in range(4)]

    changed = ResumableLog.open(path, {**spec, "mode": "sequence"}, starts)
    assert "its spec differs in mode" in capsys.readouterr().err
    assert changed.todo == starts and not path.exists()

    path.write_text("not json\n")  # a log that is not one is refused, not silently overwritten
    with pytest.raises(ValueError, match="line 1 is not a trajectory"):
        ResumableLog.open(path, {**spec, "mode": "sequence"}, starts)


def test_every_field_of_the_policy_config_reaches_the_spec_a_new_one_too(tmp_path):
    """The spec is built from PolicyConfig's fields: a field added to it (here by a subclass) is in
    the spec without a line in resume.py, and a change of its value starts the log afresh."""
    import dataclasses

    from lfp_baxter.core.grid import Cell
    from lfp_baxter.lfp.evaluation.resume import evaluation_spec
    from lfp_baxter.lfp.policy.checkpoint_policy import CheckpointPolicy
    from lfp_baxter.lfp.policy.config import PolicyConfig
    from lfp_baxter.lfp.tasks.catalogue import get_task

    models = tmp_path / "models"
    models.mkdir()
    for name in ("movetopos", "up", "down", "left", "right"):
        (models / f"{name}.safetensors").write_bytes(name.encode())
    Extended = dataclasses.make_dataclass(
        "Extended", [("patience", int, dataclasses.field(default=3))], bases=(PolicyConfig,), frozen=True)
    task, starts = get_task("movetopos"), [Cell(0, 0)]

    def spec(config):
        return evaluation_spec(CheckpointPolicy(models, "single", config), task, starts, 5, ["sim"])

    plain, extended = spec(PolicyConfig(horizon=2)), spec(Extended(horizon=2, patience=4))
    assert {f.name: plain[f.name] for f in dataclasses.fields(PolicyConfig)} == PolicyConfig(horizon=2).spec()
    assert extended["patience"] == 4 and "patience" not in plain
    assert {k: v for k, v in extended.items() if k != "patience"} == plain
    assert spec(Extended(patience=5)) != spec(Extended(patience=4))
