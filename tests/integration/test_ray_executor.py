"""``--executor``'s choices and what the Ray executor makes of the drivers, without a cluster
(the cluster itself: tests/integration/test_ray_cluster.py)."""

import pytest

from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.runtime.executors.ray_evaluation import placements_for, robot_resource


def test_one_sim_makes_a_pool_whose_results_name_no_robot():
    pool = placements_for(["sim"], None, 3)
    assert [p.name for p in pool] == ["sim-actor-1", "sim-actor-2", "sim-actor-3"]
    assert all(p.spec == "sim" and p.resource is None and not p.name_results for p in pool)


def test_robots_are_pinned_by_their_resource_or_their_zenoh_robot_id():
    specs = ["zenoh://10.0.0.5:7447/baxter-a", "zenoh://10.0.0.6:7447/baxter-b", "sim"]
    robots = placements_for(specs, None, 1)
    assert [(p.name, p.resource, p.name_results) for p in robots] == [
        (specs[0], "baxter-a", True), (specs[1], "baxter-b", True), ("sim", None, True)]
    assert [p.resource for p in placements_for(specs, ["ws-1", "ws-2", "ws-3"], 1)] == ["ws-1", "ws-2", "ws-3"]
    assert robot_resource("zenoh://h:1") == "baxter"  # the default robot id
    with pytest.raises(ValueError, match="--robot-resource is given 1 times for 3 --driver"):
        placements_for(specs, ["ws-1"], 1)
    with pytest.raises(ValueError, match="given 2 times"):  # one robot cannot run two starts at once
        placements_for([specs[0], specs[0]], None, 1)


def test_the_executor_options_are_checked_before_any_work(tmp_path, capsys):
    base = ["evaluate", "--models", str(tmp_path), "--out", str(tmp_path / "e")]
    with pytest.raises(SystemExit):
        main([*base, "--executor", "dask"])
    assert "invalid choice: 'dask'" in capsys.readouterr().err
    assert main([*base, "--actors", "2"]) == 2  # the local executor has no actors
    assert "--actors and --robot-resource are for --executor ray" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()  # refused before any work



def test_without_ray_installed_the_ray_executor_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    import sys

    import torch

    from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, save_checkpoint
    from lfp_baxter.lfp.training.sequences import PREDICTORS

    config = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    torch.manual_seed(0)
    for name in PREDICTORS:
        save_checkpoint(tmp_path / "models" / f"{name}.safetensors", PredNet(config), {"predictor": name})
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    assert main(["evaluate", "--models", str(tmp_path / "models"), "--out", str(tmp_path / "e"), "--task", "movetopos",
                 "--mode", "single", "--sample", "2", "--executor", "ray"]) == 2
    assert "--executor ray needs Ray: pip install 'ray>=2.61,<3'" in capsys.readouterr().err
