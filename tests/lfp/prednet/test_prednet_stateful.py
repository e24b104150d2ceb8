"""lfp/prednet/stateful.py: the stateful predictor's outputs equal the plain forward pass."""

from pathlib import Path

import pytest
import torch
from tests.support.prednet_helpers import conv_backend, one_thread, random_frames, random_model, two_step_predictions  # noqa: F401

from lfp_baxter.lfp.prednet import PredNetConfig, SingleImageReadout, StatefulPredictor, load_checkpoint


def test_observe_gives_forwards_next_frame_predictions(conv_backend):
    model = random_model()
    frames = random_frames(2, 6)
    with torch.no_grad():
        predictions, _ = model(frames)
    predictor = StatefulPredictor(model)
    for _ in range(2):  # and again after a reset
        predictor.reset(batch=2)
        assert torch.allclose(predictor.next_prediction, predictions[:, 0], atol=1e-6)
        for t in range(5):
            next_frame = predictor.observe(frames[:, t])
            assert torch.allclose(next_frame, predictions[:, t + 1], atol=1e-6), t
            assert torch.equal(predictor.next_prediction, next_frame)
        assert predictor.steps_observed == 5
    with pytest.raises(ValueError, match="reset for batch 2"):
        predictor.observe(frames[:1, 0])


def test_observe_unbatched_frames():
    model = random_model()
    frames = random_frames(1, 4)
    with torch.no_grad():
        predictions, _ = model(frames)
    predictor = StatefulPredictor(model)
    predictor.reset()
    for t in range(3):
        next_frame = predictor.observe(frames[0, t])
        assert next_frame.shape == (3, 8, 12)
        assert torch.allclose(next_frame, predictions[0, t + 1], atol=1e-6)


def test_predict_single_is_step_1_of_a_two_frame_sequence():
    model = random_model()
    images = random_frames(4, 1)[:, 0]
    predictor = StatefulPredictor(model)
    batched = predictor.predict_single(images)
    assert batched.shape == images.shape
    with torch.no_grad():
        for anything in (torch.zeros_like(images), torch.rand_like(images)):
            predictions, _ = model(torch.stack([images, anything], dim=1))
            assert torch.allclose(batched, predictions[:, 1], atol=1e-6)
    for n in range(4):
        assert torch.allclose(predictor.predict_single(images[n : n + 1])[0], batched[n], atol=1e-6)
        assert torch.allclose(predictor.predict_single(images[n]), batched[n], atol=1e-6)
    # A trajectory in progress is not disturbed by single-image read-outs.
    frames = random_frames(1, 3)
    with torch.no_grad():
        sequence_predictions, _ = model(frames)
    predictor.reset()
    predictor.observe(frames[:, 0])
    predictor.predict_single(images)
    assert torch.allclose(predictor.observe(frames[:, 1]), sequence_predictions[:, 2], atol=1e-6)


@pytest.mark.parametrize("options", [dict(coordinate_channels=True), dict(top_dilation=2),
                                     dict(coordinate_channels=True, top_dilation=2)])
def test_position_options_keep_the_stateful_and_single_image_read_outs_exact(options, conv_backend):
    config = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6), **options)
    model, frames = random_model(config), random_frames(2, 4, config)
    with torch.no_grad():
        predictions, _ = model(frames)
        stateful = StatefulPredictor(model)
        stateful.reset(2)
        for t in range(3):
            assert torch.allclose(stateful.observe(frames[:, t]), predictions[:, t + 1], atol=1e-6)
        single = SingleImageReadout([model])(frames[:, :1])[:, 0]
        assert torch.allclose(single, model(frames[:, :2])[0][:, 1], atol=1e-6)


def test_stateful_predictor_follows_weight_changes(conv_backend):
    model = random_model()
    images = random_frames(2, 1)[:, 0]
    predictor = StatefulPredictor(model)
    before = predictor.predict_single(images)
    # In place, as an optimiser step or load_state_dict does.
    model.load_state_dict(random_model(seed=7).state_dict())
    after = predictor.predict_single(images)
    assert not torch.allclose(after, before, atol=1e-3)
    torch.testing.assert_close(after, two_step_predictions(model, images), atol=1e-5, rtol=0)
    predictor.reset(batch=2)
    frames = random_frames(2, 2)
    with torch.no_grad():
        predictions, _ = model(frames)
    torch.testing.assert_close(predictor.next_prediction, predictions[:, 0], atol=1e-6, rtol=0)
    # Cast (a new tensor for every parameter): rebuilt in float64.
    model.double()
    assert predictor.predict_single(images).dtype == torch.float64
    torch.testing.assert_close(predictor.predict_single(images), two_step_predictions(model, images.double()),
                               atol=1e-6, rtol=0)


def test_reset_hands_out_its_own_copy_of_the_zero_state():
    model = random_model()
    with torch.no_grad():
        blank = model(random_frames(1, 1))[0][:, 0]
    predictor = StatefulPredictor(model)
    predictor.next_prediction.fill_(7.0)  # a caller scribbling on what it was given
    predictor.reset()
    torch.testing.assert_close(predictor.next_prediction, blank, atol=1e-6, rtol=0)


MODELS = Path(__file__).resolve().parents[3] / "docs" / "results" / "models"


@pytest.mark.skipif(not (MODELS / "pushpull.safetensors").is_file(), reason="no trained checkpoints in docs/results/models")
@pytest.mark.parametrize("name", ["pushpull", "up"])
def test_the_trained_checkpoints_load_and_the_fast_passes_equal_their_forward(name, conv_backend):
    model, _ = load_checkpoint(MODELS / f"{name}.safetensors")
    frames = random_frames(1, 5, model.config)
    with torch.no_grad():
        predictions, _ = model(frames)
    predictor = StatefulPredictor(model)
    predictor.reset()
    for t in range(4):
        torch.testing.assert_close(predictor.observe(frames[:, t]), predictions[:, t + 1], atol=1e-5, rtol=0)
    torch.testing.assert_close(predictor.predict_single(frames[:, 0]), two_step_predictions(model, frames[:, 0]),
                               atol=1e-5, rtol=0)
