"""One action-conditional PredNet in place of the four action networks (lfp/experimental/action_conditional.py):
the network, its read-out as the policy's ActionPredictor, checkpoints, training, and choosing it
at evaluation."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from lfp_baxter.lfp.experimental.action_conditional import (
    CONDITIONAL,
    ConditionalActionPredictor,
    build_conditional_sequences,
    conditional_config,
    load_conditional,
    one_hot,
    train_conditional,
)
from lfp_baxter.lfp.app.cli import main as product_main
from lfp_baxter.lfp.app.cli.experimental import main_experimental as main
from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
from lfp_baxter.lfp.experimental.options import ConditionalActionNetwork, ExperimentalOptions
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.policy.action_selection import ActionPredictors
from lfp_baxter.lfp.prednet import CheckpointError, PredNet, PredNetConfig, load_checkpoint, read_sidecar, save_checkpoint
from lfp_baxter.lfp.training.sequences import EpisodeViews, predictor_episodes
from lfp_baxter.lfp.training.predictor import TrainConfig
from tests.support.prednet_helpers import random_prednet

MODELS = Path(__file__).resolve().parents[3] / "docs" / "results" / "models"
BASE = PredNetConfig(channels=3, height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6))
CONFIG = conditional_config(BASE)


def _condition(k: int, batch: int = 1) -> torch.Tensor:
    return torch.from_numpy(one_hot(k)).expand(batch, -1)


def test_each_action_gives_its_own_prediction_in_actions_order():
    model = random_prednet(CONFIG, seed=3)
    predictor = ConditionalActionPredictor(model)
    assert predictor.frame_shape == (3, 8, 12)
    view = torch.rand(3, 8, 12, generator=torch.Generator().manual_seed(0))
    q = predictor.predict(view)
    assert q.shape == (4, 3, 8, 12)
    # Four separate calls, one action each, through the plain two-step forward pass.
    with torch.no_grad():
        for k in range(len(ACTIONS)):
            alone = model(torch.stack([view, view])[None], actions=_condition(k))[0][0, 1]
            torch.testing.assert_close(q[k], alone, rtol=1e-5, atol=1e-6)
    for j in range(4):
        for k in range(j):
            assert (q[j] - q[k]).abs().max() > 1e-3, f"actions {ACTIONS[j]} and {ACTIONS[k]} predict alike"
    views = torch.rand(2, 3, 8, 12, generator=torch.Generator().manual_seed(1))
    batched = predictor.predict(views)
    assert batched.shape == (2, 4, 3, 8, 12)
    torch.testing.assert_close(batched[1], predictor.predict(views[1]), rtol=1e-5, atol=1e-6)


def test_the_condition_must_be_given_to_a_conditional_network_and_only_to_it():
    frames = torch.rand(1, 2, 3, 8, 12)
    with pytest.raises(ValueError, match="action-conditional: pass actions"):
        PredNet(CONFIG)(frames)
    with pytest.raises(ValueError, match=r"actions must be \[1, 4\]"):
        PredNet(CONFIG)(frames, actions=torch.zeros(1, 3))
    with pytest.raises(ValueError, match="not action-conditional"):
        PredNet(BASE)(frames, actions=_condition(0))
    with pytest.raises(ValueError, match="action_channels = 4"):
        ConditionalActionPredictor(PredNet(BASE))
    with pytest.raises(ValueError, match="action_channels must be an integer >= 0"):
        PredNetConfig(**BASE.to_dict() | {"action_channels": -1})


def test_a_conditional_checkpoint_round_trips(tmp_path):
    model = random_prednet(CONFIG, seed=5)
    save_checkpoint(tmp_path / "actions.safetensors", model, {"predictor": CONDITIONAL})
    sidecar = read_sidecar(tmp_path / "actions.safetensors")
    assert sidecar["architecture"]["action_channels"] == 4
    loaded = load_conditional(tmp_path)
    view = torch.rand(3, 8, 12, generator=torch.Generator().manual_seed(2))
    torch.testing.assert_close(loaded.predict(view), ConditionalActionPredictor(model).predict(view))
    # An unconditional checkpoint in its place is refused, naming the problem.
    save_checkpoint(tmp_path / "actions.safetensors", PredNet(BASE))
    with pytest.raises(CheckpointError, match="not an action-conditional network"):
        load_conditional(tmp_path)


def test_checkpoints_from_before_the_field_load_and_predict_as_before(tmp_path):
    # The committed action predictors were written before action_channels existed.
    raw = json.loads((MODELS / "up.json").read_text())["architecture"]
    assert "action_channels" not in raw
    model, _ = load_checkpoint(MODELS / "up.safetensors")
    assert model.config.action_channels == 0
    assert model.config.to_dict() == raw  # its sidecar, saved again, reads as before
    view = torch.rand(3, 36, 60, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        reference = model(torch.stack([view, view])[None])[0][0, 1]
    predictors = ActionPredictors([model] * 4)
    torch.testing.assert_close(predictors.predict(view)[0], reference, rtol=1e-5, atol=1e-6)


# --- training ------------------------------------------------------------------------------------

SIZE = 8
# The synthetic primitive runs: a dot moving 1 px per frame, each action its own way (row, column).
STEP = {"up": (-1, 0), "down": (1, 0), "left": (0, -1), "right": (0, 1)}


def _dot_frames(start: tuple[int, int], step: tuple[int, int], frames: int = 4) -> np.ndarray:
    yy, xx = np.mgrid[:SIZE, :SIZE]
    out = np.full((frames, 3, SIZE, SIZE), 0.3, np.float32)
    for t in range(frames):
        y, x = start[0] + step[0] * t, start[1] + step[1] * t
        out[t] = np.clip(0.3 + 0.7 * np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / 2.0), 0, 1)
    return out


@pytest.fixture(scope="module")
def synthetic_views() -> dict:
    """Views for every primitive run's name (as lfp_baxter.lfp.training.sequences.load_views gives them): moving dots."""
    rng = np.random.default_rng(0)
    views = {}
    for action in ACTIONS:
        for split in ("train", "val"):
            for spec in predictor_episodes(action.value, split):
                start = tuple(int(v) for v in rng.integers(2, 6, 2))
                views[spec.name] = EpisodeViews(_dot_frames(start, STEP[action.value]))
    return views


@pytest.fixture(scope="module")
def trained(synthetic_views, tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("conditional")
    base = PredNetConfig(channels=3, height=SIZE, width=SIZE, stack_sizes=(3, 8), r_stack_sizes=(3, 8))
    schedule = TrainConfig(max_epochs=30, samples_per_epoch=32, patience_epochs=100, learning_rate=1e-2,
                           learning_rate_after_drop=1e-3, drop_at_fraction=0.9)
    summary = train_conditional(synthetic_views, out, base, schedule, window=2, progress=False)
    return out, base, schedule, summary


def test_the_windows_carry_their_runs_action(synthetic_views):
    val = build_conditional_sequences(synthetic_views, "val", 2)
    assert list(val.by_action) == [a.value for a in ACTIONS]
    for k, (action, rows) in enumerate(val.by_action.items()):
        assert rows.stop > rows.start
        assert (val.conditions[rows] == one_hot(k)).all()
        windows = [w for spec in predictor_episodes(action, "val")
                   for w in (synthetic_views[spec.name].frames[i : i + 2] for i in range(3))]
        np.testing.assert_array_equal(val.sequences[rows], np.stack(windows))


def test_training_on_every_run_learns_each_actions_move(trained, synthetic_views, capsys):
    out, base, schedule, summary = trained
    history = json.loads((out / "actions.history.json").read_text())
    assert history["train_loss"][-1] < 0.5 * history["train_loss"][0]
    assert set(summary["per_action"]) == {a.value for a in ACTIONS}
    for action, figures in summary["per_action"].items():
        assert figures["ratio"] < 1.0, f"{action} does not beat copying the last frame"
    _, sidecar = load_checkpoint(out / "actions.safetensors", expect=conditional_config(base))
    assert sidecar["metadata"]["metrics"]["per_action"] == summary["per_action"]
    assert sidecar["metadata"]["actions"] == [a.value for a in ACTIONS]
    assert (out / "actions.loss.png").stat().st_size > 0
    # Each action's prediction moves the dot its own way (the conditions are in ACTIONS order).
    predictor = load_conditional(out)
    view = torch.from_numpy(_dot_frames((4, 4), (0, 0), 1)[0])
    q = predictor.predict(view)
    for k, action in enumerate(ACTIONS):
        bright = q[k, 0] - q[k, 0].mean()
        weights = bright.clamp(min=0)
        ys, xs = torch.meshgrid(torch.arange(SIZE), torch.arange(SIZE), indexing="ij")
        centre = (float((weights * ys).sum() / weights.sum()), float((weights * xs).sum() / weights.sum()))
        dy, dx = STEP[action.value]
        moved = (centre[0] - 4) * np.sign(dy) + (centre[1] - 4) * np.sign(dx)
        assert moved > 0.5, f"{action.value}: predicted dot at {centre}, from (4, 4)"
    # Asked again with the same recipe and data: the checkpoint is kept.
    capsys.readouterr()
    assert train_conditional(synthetic_views, out, base, schedule, 2, progress=False) == summary
    assert "kept the existing checkpoint" in capsys.readouterr().out


def test_lfp_train_actions_names_the_runs_it_needs(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "m"), "--predictors", CONDITIONAL]) == 2
    err = capsys.readouterr().err
    needed = [s.name for a in ACTIONS for split in ("train", "val") for s in predictor_episodes(a.value, split)]
    assert f"{len(needed)} episodes missing" in err and all(name in err for name in needed)


# --- choosing it at evaluation -----------------------------------------------------------------


def test_lfp_evaluate_runs_the_conditional_network_and_names_it_when_missing(tmp_path, capsys):
    torch.manual_seed(0)
    models = tmp_path / "models"
    base = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    save_checkpoint(models / "movetopos.safetensors", PredNet(base), {"predictor": "movetopos"})
    args = ["evaluate", "--models", str(models), "--out", str(tmp_path / "eval"), "--task", "movetopos",
            "--mode", "single", "--driver", "sim+kinematic", "--sample", "1", "--max-steps", "1", "--threads", "1",
            "--no-progress"]
    # Nothing but the expert: each choice names the checkpoint it needs.
    assert main([*args, "--action-predictor", "conditional"]) == 2
    err = capsys.readouterr().err
    assert "actions.safetensors is missing" in err and "--predictors actions" in err
    assert main(args) == 2 and "up.safetensors" in capsys.readouterr().err  # the default: the four
    conditional = random_prednet(conditional_config(base), seed=1)
    save_checkpoint(models / "actions.safetensors", conditional, {"predictor": CONDITIONAL})
    policy = CheckpointPolicy(models, "single", PolicyConfig(), action_networks=ConditionalActionNetwork())
    _, actions = policy.load("movetopos")
    view = torch.rand(3, 12, 20, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(actions.predict(view), ConditionalActionPredictor(conditional).predict(view))
    # The whole command, through the sim, with no per-action networks in the folder.
    assert main([*args, "--action-predictor", "conditional"]) == 0
    line = json.loads((tmp_path / "eval" / "trajectories-movetopos-single.jsonl").read_text().splitlines()[0])
    assert len(line["actions"]) == 1
    with pytest.raises(ValueError, match="unknown action predictor 'two'"):
        ExperimentalOptions(action_predictor="two").action_networks()
    # The product's lfp evaluate has no such option: it is the experimental entry's.
    with pytest.raises(SystemExit):
        product_main([*args, "--action-predictor", "conditional"])
    shutil.rmtree(models)
