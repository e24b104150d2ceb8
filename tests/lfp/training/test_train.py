import json

import cv2
import numpy as np
import pytest
import torch
from tests.support.prednet_helpers import random_frames, random_model

from lfp_baxter.lfp.prednet import PredNetConfig, load_checkpoint
from lfp_baxter.lfp.training.losses import change_weighted_loss, changed_pixels, default_time_loss_weights, prednet_loss
from lfp_baxter.lfp.training.predictor import TrainConfig, checkpoint_mismatch, copy_last_mse, train_predictor, validation_mse


def _moving_dot(rows, frames=5, size=16):
    """A blurred bright dot crossing a grey field 2 px per frame, one sequence per row."""
    yy, xx = np.mgrid[:size, :size]
    out = np.full((len(rows), frames, 3, size, size), 0.3, np.float32)
    for i, row in enumerate(rows):
        for t in range(frames):
            dot = np.exp(-((yy - row) ** 2 + (xx - (2 + 2 * t)) ** 2) / 2.0)
            out[i, t] = np.clip(0.3 + 0.7 * dot, 0, 1)
    return out


def test_copy_last_mse_is_the_mean_squared_frame_difference():
    seq = np.zeros((1, 3, 1, 1, 2), np.float32)
    seq[0, 1] = 1.0
    assert copy_last_mse(seq) == pytest.approx(1.0)  # frames 0->1 differ by 1, 1->2 by 1


def test_training_keeps_the_best_weights_and_writes_a_checkpoint(tmp_path):
    torch.set_num_threads(1)
    train, val = _moving_dot([3, 5, 7, 9, 11]), _moving_dot([4, 8, 12])
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 8), r_stack_sizes=(3, 8))
    schedule = TrainConfig(max_epochs=12, samples_per_epoch=16, patience_epochs=100, seed=1)
    model, result = train_predictor("up", train, val, config, schedule, tmp_path / "up.safetensors",
                                    progress=False)
    assert result.epochs_run == 12 and len(result.val_history) == 12
    assert result.val_mse == min(result.val_history)
    assert validation_mse(model, val) == pytest.approx(result.val_mse, rel=1e-5)  # the best, not the last
    assert result.val_mse < 0.9 * result.val_history[0]  # it learnt (tests/lfp/prednet/test_prednet_model.py: how well)
    assert result.ratio == pytest.approx(result.val_mse / copy_last_mse(val))
    loaded, sidecar = load_checkpoint(tmp_path / "up.safetensors", expect=config)
    assert sidecar["metadata"]["metrics"]["ratio"] == pytest.approx(result.ratio)
    assert sidecar["metadata"]["training_data"]["window_length"] == 5
    assert validation_mse(loaded, val) == pytest.approx(result.val_mse, rel=1e-6)
    curve = cv2.imread(str(tmp_path / "up.loss.png"))
    assert curve is not None and curve.shape == (360, 640, 3) and curve.min() < 100
    history = json.loads((tmp_path / "up.history.json").read_text())
    assert history["val_history"] == result.val_history and history["val_mse"] == result.val_mse
    # Each file written atomically: nothing half-written or temporary is left beside them.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["up.history.json", "up.json", "up.loss.png",
                                                          "up.safetensors"]


def test_seeds_make_training_repeatable():
    torch.set_num_threads(1)
    train, val = _moving_dot([3, 7, 11]), _moving_dot([5])
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    schedule = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3)
    _, first = train_predictor("up", train, val, config, schedule, progress=False)
    _, second = train_predictor("up", train, val, config, schedule, progress=False)
    assert first.val_history == second.val_history


def test_mismatched_data_is_refused():
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    with pytest.raises(ValueError, match="do not fit a model"):
        train_predictor("up", _moving_dot([3], size=8), _moving_dot([3], size=8), config, progress=False)
    with pytest.raises(ValueError, match="samples_per_epoch"):
        TrainConfig(samples_per_epoch=2, batch_size=4)


def test_window_lengths_cut_contiguous_sequences_in_turn():
    from lfp_baxter.lfp.training.predictor import _draw_batch

    windows = np.arange(3 * 5, dtype=np.float32).reshape(3, 5, 1, 1, 1)  # frame value = 5 * window + t
    config = TrainConfig(batch_size=4, samples_per_epoch=8, window_lengths=(2, 3, 5))
    rng = np.random.default_rng(0)
    for iteration, length in enumerate([2, 3, 5, 2]):
        batch = _draw_batch(windows, config, iteration, rng)
        assert batch.shape == (4, length, 1, 1, 1)
        values = batch[:, :, 0, 0, 0]
        assert (np.diff(values, axis=1) == 1).all()  # consecutive frames
        assert ((values // 5) == (values[:, :1] // 5)).all()  # all from one window
    paper = _draw_batch(windows, TrainConfig(batch_size=4, samples_per_epoch=8), 0, rng)
    assert paper.shape == (4, 5, 1, 1, 1)


def test_window_lengths_are_checked():
    with pytest.raises(ValueError, match="at least 2 frames"):
        TrainConfig(window_lengths=(1, 5))
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    with pytest.raises(ValueError, match="ask for more than the 5 frames"):
        train_predictor("up", _moving_dot([3]), _moving_dot([3]), config, TrainConfig(window_lengths=(6,)),
                        progress=False)


def test_the_first_prediction_can_weigh_more_and_weights_stay_normalised():
    weights = TrainConfig(first_step_weight=4.0).time_loss_weights(5)
    assert torch.allclose(weights, torch.tensor([0.0, 4.0, 1.0, 1.0, 1.0]) / 7)
    assert torch.allclose(TrainConfig().time_loss_weights(5), torch.tensor([0.0, 0.25, 0.25, 0.25, 0.25]))
    assert torch.allclose(TrainConfig(first_step_weight=3.0).time_loss_weights(2), torch.tensor([0.0, 1.0]))
    with pytest.raises(ValueError, match="first_step_weight"):
        TrainConfig(first_step_weight=0.0)
    with pytest.raises(ValueError, match="change_weight"):
        TrainConfig(change_weight=-1.0)


def test_the_change_weighted_loss_trains_and_is_recorded(tmp_path):
    torch.set_num_threads(1)
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    data = _moving_dot([4, 8, 12])
    schedule = TrainConfig(max_epochs=3, samples_per_epoch=8, change_weight=10.0, first_step_weight=2.0)
    _, result = train_predictor("up", data, data, config, schedule, tmp_path / "up.safetensors", progress=False)
    assert len(result.train_loss) == 3 and all(np.isfinite(result.train_loss))
    _, sidecar = load_checkpoint(tmp_path / "up.safetensors")
    assert sidecar["metadata"]["train"]["change_weight"] == 10.0
    assert sidecar["metadata"]["train"]["first_step_weight"] == 2.0
    deeper = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4),
                           layer_loss_weights=(1.0, 0.1))
    with pytest.raises(ValueError, match="layer 0's errors only"):
        train_predictor("up", data, data, deeper, schedule, progress=False)


def _tiny():
    train, val = _moving_dot([3, 7, 11]), _moving_dot([5])
    config = PredNetConfig(channels=3, height=16, width=16, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    return train, val, config


def test_a_run_that_ends_above_the_ratio_is_trained_again_and_the_best_run_kept(tmp_path):
    torch.set_num_threads(1)
    train, val, config = _tiny()
    plain = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3)
    _, first = train_predictor("up", train, val, config, plain, progress=False)
    # No run reaches a ratio of 1e-9: all three run, each from its own initialisation.
    gated = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3, retrain_above_ratio=1e-9, retrains=2)
    assert gated.attempt_seeds() == [3, 1003, 2003]
    model, result = train_predictor("up", train, val, config, gated, tmp_path / "up.safetensors", progress=False)
    assert len(result.attempt_ratios) == 3 and len(set(result.attempt_ratios)) == 3
    assert result.attempt_ratios[0] == pytest.approx(first.ratio)  # the first run is the ungated run
    assert result.ratio == pytest.approx(min(result.attempt_ratios))
    assert validation_mse(model, val) == pytest.approx(result.val_mse, rel=1e-5)
    metrics = load_checkpoint(tmp_path / "up.safetensors", expect=config)[1]["metadata"]["metrics"]
    assert metrics["attempt_ratios"] == result.attempt_ratios
    assert metrics["kept_seed"] == [3, 1003, 2003][result.attempt_ratios.index(min(result.attempt_ratios))]


def test_a_run_below_the_ratio_is_kept_as_the_ungated_schedule_gives_it():
    torch.set_num_threads(1)
    train, val, config = _tiny()
    _, plain = train_predictor("up", train, val, config, TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3),
                               progress=False)
    gated = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3, retrain_above_ratio=1e9, retrains=2)
    _, result = train_predictor("up", train, val, config, gated, progress=False)
    assert result.val_history == plain.val_history and result.attempt_ratios == [plain.ratio]
    assert "attempt_ratios" not in result.summary()
    with pytest.raises(ValueError, match="retrain_above_ratio"):
        TrainConfig(retrain_above_ratio=-1.0)


def test_a_checkpoint_trained_without_retraining_is_kept_where_the_retraining_would_keep_it(tmp_path):
    torch.set_num_threads(1)
    train, val, config = _tiny()
    checkpoint = tmp_path / "up.safetensors"
    plain = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3)
    _, result = train_predictor("up", train, val, config, plain, checkpoint, progress=False)
    # Its sidecar written as before the setting existed: no retrain keys at all.
    sidecar_path = checkpoint.with_suffix(".json")
    sidecar = json.loads(sidecar_path.read_text())
    for key in ("retrain_above_ratio", "retrains"):
        del sidecar["metadata"]["train"][key]
    sidecar_path.write_text(json.dumps(sidecar))
    above = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3, retrain_above_ratio=result.ratio * 2, retrains=2)
    below = TrainConfig(max_epochs=2, samples_per_epoch=8, seed=3, retrain_above_ratio=result.ratio / 2, retrains=2)
    assert checkpoint_mismatch(checkpoint, config, plain, train, val, "keep") is None
    assert checkpoint_mismatch(checkpoint, config, above, train, val, "keep") is None
    why = checkpoint_mismatch(checkpoint, config, below, train, val, "keep")
    assert why is not None and "retrain_above_ratio None ->" in why


# --- losses ----------------------------------------------------------------------------------


def test_loss_is_weighted_like_keras():
    assert torch.allclose(default_time_loss_weights(5), torch.tensor([0.0, 0.25, 0.25, 0.25, 0.25]))
    errors = torch.rand(4, 5, 3)
    expected = (errors[:, 1:, 0].sum(dim=1) / 4).mean()
    assert torch.allclose(prednet_loss(errors, (1.0, 0.0, 0.0)), expected)
    changed = errors.clone()
    changed[:, 0] += 10.0  # t = 0 is not a prediction
    changed[:, :, 1:] += 10.0  # "L_0": higher layers carry no weight
    assert torch.allclose(prednet_loss(changed, (1.0, 0.0, 0.0)), expected)
    all_layers = prednet_loss(errors, (1.0, 0.1, 0.1), time_loss_weights=(1, 1, 1, 1, 1))
    assert torch.allclose(all_layers, (errors @ torch.tensor([1.0, 0.1, 0.1])).sum(dim=1).mean())
    with pytest.raises(ValueError, match="at least 2 time steps"):
        prednet_loss(errors[:, :1], (1.0, 0.0, 0.0))


def test_change_weighted_loss_without_weight_is_the_reference_loss():
    model, frames = random_model(), random_frames(3, 4)
    predictions, errors = model(frames)
    weights = default_time_loss_weights(4)
    reference = prednet_loss(errors, (1.0, 0.0, 0.0), weights)
    assert torch.allclose(change_weighted_loss(frames, predictions, weights, 0.0), reference, atol=1e-7)


def test_change_weighted_loss_weighs_the_pixels_that_changed():
    frames = torch.zeros(1, 2, 3, 8, 12)
    frames[0, 1, :, 4, 6] = 1.0  # one pixel appears in frame 1
    changed = changed_pixels(frames)
    assert changed.shape == (1, 1, 1, 8, 12) and changed.sum() == 9  # grown to 3 x 3
    predictions = torch.zeros_like(frames)  # misses the new pixel: error 1 there, 0 elsewhere
    weights = torch.tensor([0.0, 1.0])
    uniform = change_weighted_loss(frames, predictions, weights, 0.0)
    assert torch.isclose(uniform, torch.tensor(0.5 / 96))
    weighted = change_weighted_loss(frames, predictions, weights, 10.0)
    assert torch.isclose(weighted, torch.tensor(0.5 * 11 / (87 + 9 * 11)))
    predictions[0, 1, :, 0, 0] = 1.0  # an error where nothing changed counts less than before
    assert change_weighted_loss(frames, predictions, weights, 10.0) - weighted < 0.5 / 96
