"""lfp/prednet/model.py: the reference update (causality, activations, extrapolation), position
options, and learning on a synthetic moving dot."""

import time

import pytest
import torch
from tests.support.prednet_helpers import SMALL, one_thread, random_frames, random_model, reference_step  # noqa: F401

from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, StatefulPredictor, coordinate_maps, hard_sigmoid, images_to_frames
from lfp_baxter.lfp.training.losses import prednet_loss

# --- the update itself -------------------------------------------------------------------------


def test_hard_sigmoid_is_the_keras_one():
    x = torch.tensor([-3.0, 0.0, 1.0, 3.0])
    assert torch.allclose(hard_sigmoid(x), torch.tensor([0.0, 0.5, 0.7, 1.0]))
    # PyTorch's hardsigmoid has slope 1/6 and would give 0.6667 at 1.
    assert not torch.allclose(hard_sigmoid(x), torch.nn.functional.hardsigmoid(x))


def test_forward_matches_the_reference_update_written_out():
    model = random_model()
    frames = random_frames(2, 4)
    state = model.initial_state(2)
    r, c, e = state.r, state.c, state.e
    with torch.no_grad():
        predictions, errors = model(frames)
        for t in range(4):
            prediction, r, c, e = reference_step(model, frames[:, t], r, c, e)
            assert torch.allclose(predictions[:, t], prediction, atol=1e-6), t
            layer_means = torch.stack([x.mean(dim=(1, 2, 3)) for x in e], dim=1)
            assert torch.allclose(errors[:, t], layer_means, atol=1e-6), t


def test_initialisation_is_glorot_uniform_with_zero_biases():
    model = PredNet(SMALL)
    conv = model.gates["i"][1]  # 5 + 2*4 + 6 = 19 input channels, 5 outputs, 3x3
    limit = (6 / (19 * 9 + 5 * 9)) ** 0.5
    assert conv.weight.shape == (5, 19, 3, 3)
    assert conv.weight.abs().max() <= limit and conv.weight.abs().max() > 0.9 * limit
    assert all(torch.count_nonzero(p) == 0 for n, p in model.named_parameters() if n.endswith("bias"))


def test_shapes_clipping_and_non_negative_errors():
    config = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6), pixel_max=0.5)
    model = random_model(config)
    with torch.no_grad():
        model.ahat[0].bias.fill_(3.0)  # push the raw prediction above pixel_max everywhere
        predictions, errors = model(random_frames(2, 4, config))
    assert predictions.shape == (2, 4, 3, 8, 12)
    assert errors.shape == (2, 4, 3)
    assert predictions.min() >= 0.0 and predictions.max() == 0.5
    assert (errors >= 0).all() and (errors[:, 1:] > 0).all()


def test_layer_0_error_is_half_the_mean_absolute_prediction_error():
    # E_0 = concat(relu(Ahat - A), relu(A - Ahat)): its mean over 2C channels is mean|A - Ahat| / 2.
    frames = random_frames(2, 4)
    with torch.no_grad():
        predictions, errors = random_model()(frames)
    expected = 0.5 * (frames - predictions).abs().mean(dim=(2, 3, 4))
    assert torch.allclose(errors[:, :, 0], expected, atol=1e-6)


def test_prediction_at_step_t_ignores_frames_from_t_on():
    model = random_model()
    frames = random_frames(2, 5)
    with torch.no_grad():
        predictions, _ = model(frames)
        for t in range(5):
            changed = frames.clone()
            changed[:, t:] = torch.rand_like(changed[:, t:])
            changed_predictions, _ = model(changed)
            assert torch.equal(changed_predictions[:, : t + 1], predictions[:, : t + 1]), t
            if t + 1 < 5:
                assert not torch.allclose(changed_predictions[:, t + 1], predictions[:, t + 1])


def test_first_output_is_the_zero_state_prediction_whatever_the_input():
    model = random_model()
    with torch.no_grad():
        zero_state_prediction = model.predict_next(model.initial_state(3))
        assert zero_state_prediction.abs().sum() > 0  # random biases: not trivially blank
        for seed in (1, 2):
            predictions, _ = model(random_frames(3, 2, seed=seed))
            assert torch.equal(predictions[:, 0], zero_state_prediction)
            assert torch.equal(predictions[0, 0], predictions[2, 0])


def test_frames_must_be_float_and_of_the_configured_size():
    model = random_model()
    with pytest.raises(ValueError, match="floating point"):
        model((random_frames(1, 2) * 255).to(torch.uint8))
    with pytest.raises(ValueError, match="C, H, W"):
        model(torch.rand(1, 2, 3, 8, 16))
    with pytest.raises(ValueError, match="B, T, C, H, W"):
        model(torch.rand(2, 3, 8, 12))


def test_images_to_frames_scales_rgb_by_255():
    images = torch.randint(0, 256, (2, 4, 6, 3), dtype=torch.uint8).numpy()
    frames = images_to_frames(images)
    assert frames.shape == (2, 3, 4, 6) and frames.dtype == torch.float32
    assert abs(frames[1, 2, 3, 5].item() - images[1, 3, 5, 2] / 255.0) < 1e-7
    with pytest.raises(ValueError, match="uint8"):
        images_to_frames(images.astype("float32"))


# --- position -----------------------------------------------------------------------------------


def test_coordinate_maps_run_from_minus_one_to_one():
    maps = coordinate_maps(4, 6)
    assert maps.shape == (2, 4, 6)
    assert torch.allclose(maps[0, 2], torch.linspace(-1, 1, 6)) and torch.allclose(maps[1, :, 3], torch.linspace(-1, 1, 4))


def test_position_options_off_leave_the_computation_as_the_reference():
    # Checkpoints without the position fields load as the reference network, bit for bit.
    plain = random_model()
    as_json = {k: v for k, v in SMALL.to_dict().items() if k not in ("coordinate_channels", "top_dilation")}
    again = PredNetConfig.from_dict(as_json)
    assert again == SMALL and not again.coordinate_channels and again.top_dilation == 1
    copy = PredNet(again)
    copy.load_state_dict(plain.state_dict())
    frames = random_frames(2, 3)
    with torch.no_grad():
        assert torch.equal(copy(frames)[0], plain(frames)[0])
        r, c, e = plain.initial_state(2)
        for t in range(3):  # and the plain update written out still describes it
            prediction, r, c, e = reference_step(plain, frames[:, t], r, c, e)
        assert torch.allclose(plain(frames)[0][:, 2], prediction, atol=1e-6)


def test_coordinate_channels_are_two_more_inputs_of_every_convlstm():
    config = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6), coordinate_channels=True)
    model, plain = random_model(config), random_model(SMALL)
    assert model.gates["i"][0].weight.shape[1] == 3 + 6 + 5 + 2  # R, E, upsampled R, then x and y
    assert "coordinates_0" not in model.state_dict()  # constants, not part of the checkpoint
    frames = random_frames(2, 3)
    with torch.no_grad():
        # The plain network's weights, and the coordinates' own taps set to zero: the plain output.
        for name, parameter in model.named_parameters():
            source = dict(plain.named_parameters())[name]
            parameter.zero_()
            parameter[tuple(slice(0, n) for n in source.shape)] = source
        assert torch.allclose(model(frames)[0], plain(frames)[0], atol=1e-6)
        model.gates["o"][1].weight[:, -2:] = 0.3  # taps on x and y: the output now depends on them
        assert not torch.allclose(model(frames)[0], plain(frames)[0], atol=1e-4)


# --- extrapolation -------------------------------------------------------------------------------


@pytest.mark.parametrize("start", [0, 1, 3])
def test_extrapolation_never_reads_frames_from_its_start(start):
    model = random_model()
    frames = random_frames(2, 5)
    changed = frames.clone()
    changed[:, start:] = torch.rand_like(changed[:, start:])
    with torch.no_grad():
        predictions, errors = model(frames, extrap_start_time=start)
        changed_predictions, changed_errors = model(changed, extrap_start_time=start)
        plain_predictions, plain_errors = model(frames)
    assert torch.equal(predictions, changed_predictions) and torch.equal(errors, changed_errors)
    # Before the start it is the plain model.
    assert torch.equal(predictions[:, :start], plain_predictions[:, :start])
    assert torch.equal(errors[:, :start], plain_errors[:, :start])


@pytest.mark.parametrize("start", [0, 2])
def test_extrapolation_feeds_the_previous_steps_prediction(start):
    # Keras: at step t >= k the input is the prediction output at step t-1 (zeros before step 0),
    # so replaying those inputs as real frames must reproduce every output.
    model = random_model()
    frames = random_frames(2, 5)
    with torch.no_grad():
        predictions, errors = model(frames, extrap_start_time=start)
        previous = torch.cat([torch.zeros_like(predictions[:, :1]), predictions[:, :-1]], dim=1)
        fed = frames.clone()
        fed[:, start:] = previous[:, start:]
        replayed_predictions, replayed_errors = model(fed)
    assert torch.allclose(replayed_predictions, predictions, atol=1e-6)
    assert torch.allclose(replayed_errors, errors, atol=1e-6)
    with pytest.raises(ValueError, match="extrap_start_time"):
        model(frames, extrap_start_time=-1)


# --- learning ------------------------------------------------------------------------------------


def moving_dot_sequences(size: int, steps: int, speed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A bright blurred dot on a grey background moving right by ``speed`` pixels per frame.

    Returns ``(sequences [N, T, 1, size, size], is_validation [N])``: every start row and column
    that keeps the dot inside; rows 1, 5, 9, ... are held out for validation.
    """
    yy, xx = torch.meshgrid(torch.arange(size).float(), torch.arange(size).float(), indexing="ij")
    background, peak, sigma = 0.3, 1.0, 1.5
    sequences, is_validation = [], []
    for row in range(2, size - 2):
        for column in range(1, size - 1 - speed * (steps - 1)):
            frames = [
                background + (peak - background)
                * torch.exp(-((yy - row) ** 2 + (xx - column - speed * t) ** 2) / (2 * sigma**2))
                for t in range(steps)
            ]
            sequences.append(torch.stack(frames)[:, None])
            is_validation.append(row % 4 == 1)
    return torch.stack(sequences), torch.tensor(is_validation)


@pytest.mark.slow
def test_learns_a_moving_dot_better_than_copying_the_last_frame():
    # Bright on grey rather than on black: with a black background the L1 loss first pushes every
    # prediction to zero, where the ReLU on Ahat_0 has no gradient, and some seeds never recover.
    sequences, is_validation = moving_dot_sequences(size=16, steps=5, speed=2)
    train, validation = sequences[~is_validation], sequences[is_validation]
    config = PredNetConfig(channels=1, height=16, width=16, stack_sizes=(1, 8, 16), r_stack_sizes=(1, 8, 16))
    torch.manual_seed(0)
    model = PredNet(config)
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
    batches = torch.Generator().manual_seed(0)
    started = time.perf_counter()
    for _ in range(400):
        batch = train[torch.randint(len(train), (4,), generator=batches)]
        _, errors = model(batch)
        loss = prednet_loss(errors, config.layer_loss_weights)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    seconds = time.perf_counter() - started
    with torch.no_grad():
        predictions, _ = model(validation)
    prednet_mse = (predictions[:, 1:] - validation[:, 1:]).pow(2).mean().item()
    copy_last_mse = (validation[:, :-1] - validation[:, 1:]).pow(2).mean().item()
    single_image = StatefulPredictor(model).predict_single(validation[:, 0])
    single_mse = (single_image - validation[:, 1]).pow(2).mean().item()
    single_copy_mse = (validation[:, 0] - validation[:, 1]).pow(2).mean().item()
    print(f"moving dot, {seconds:.1f} s training: val MSE {prednet_mse:.5f}, copy-last {copy_last_mse:.5f}, "
          f"ratio {prednet_mse / copy_last_mse:.3f}; single image ratio {single_mse / single_copy_mse:.3f}")
    assert prednet_mse <= 0.5 * copy_last_mse
    assert single_mse <= 0.5 * single_copy_mse
