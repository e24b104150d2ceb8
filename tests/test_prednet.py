"""PredNet: the reference update (causality, activations, extrapolation), the stateful read-outs,
learning on a synthetic moving dot, and checkpoints."""

import ast
import json
import time
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from prednet_helpers import random_prednet

from lfp.prednet import (
    CheckpointError,
    PredNet,
    PredNetConfig,
    SingleImageReadout,
    StatefulPredictor,
    _upsampled_conv_as_transposed,
    change_weighted_loss,
    changed_pixels,
    coordinate_maps,
    default_time_loss_weights,
    hard_sigmoid,
    images_to_frames,
    load_checkpoint,
    prednet_loss,
    save_checkpoint,
    sidecar_path,
)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """These tensors are tiny: a second intra-op thread gains nothing, and when another job
    loads the CPU its spin-waiting made the learning test over ten times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


SMALL = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6))


def random_model(config: PredNetConfig = SMALL, seed: int = 0) -> PredNet:
    return random_prednet(config, seed)


def random_frames(batch: int, steps: int, config: PredNetConfig = SMALL, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(batch, steps, config.channels, config.height, config.width, generator=g)


# --- the update itself -------------------------------------------------------------------------


def test_hard_sigmoid_is_the_keras_one():
    x = torch.tensor([-3.0, 0.0, 1.0, 3.0])
    assert torch.allclose(hard_sigmoid(x), torch.tensor([0.0, 0.5, 0.7, 1.0]))
    # PyTorch's hardsigmoid has slope 1/6 and would give 0.6667 at 1.
    assert not torch.allclose(hard_sigmoid(x), torch.nn.functional.hardsigmoid(x))


def reference_step(model: PredNet, frame, r, c, e):
    """The notes' update written out plainly, one gate convolution at a time."""
    F = torch.nn.functional
    layers = model.num_layers
    keras_hard_sigmoid = lambda x: torch.clamp(0.2 * x + 0.5, 0, 1)  # noqa: E731
    r_new, c_new = [None] * layers, [None] * layers
    for l in reversed(range(layers)):
        parts = [r[l], e[l]] + ([F.interpolate(r_new[l + 1], scale_factor=2.0)] if l < layers - 1 else [])
        x = torch.cat(parts, dim=1)
        i, f, o = (keras_hard_sigmoid(model.gates[g][l](x)) for g in "ifo")
        c_new[l] = f * c[l] + i * torch.tanh(model.gates["c"][l](x))
        r_new[l] = o * torch.tanh(c_new[l])
    a, e_new = frame, []
    for l in range(layers):
        ahat = F.relu(model.ahat[l](r_new[l]))
        if l == 0:
            ahat = torch.minimum(ahat, torch.tensor(model.config.pixel_max))
            prediction = ahat
        e_new.append(torch.cat([F.relu(ahat - a), F.relu(a - ahat)], dim=1))
        if l < layers - 1:
            a = F.max_pool2d(F.relu(model.a[l](e_new[l])), 2)
    return prediction, r_new, c_new, e_new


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


# --- position -----------------------------------------------------------------------------------


def test_coordinate_maps_run_from_minus_one_to_one():
    maps = coordinate_maps(4, 6)
    assert maps.shape == (2, 4, 6)
    assert torch.allclose(maps[0, 2], torch.linspace(-1, 1, 6)) and torch.allclose(maps[1, :, 3], torch.linspace(-1, 1, 4))


def test_position_options_off_leave_the_computation_as_the_reference():
    # Old checkpoints (no position fields) load as the reference network, bit for bit.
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


@pytest.mark.parametrize("options", [dict(coordinate_channels=True), dict(top_dilation=2),
                                     dict(coordinate_channels=True, top_dilation=2)])
def test_position_options_keep_the_stateful_and_single_image_read_outs_exact(options):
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


def test_networks_with_and_without_coordinates_share_one_grouped_read_out():
    with_coordinates = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6),
                                     coordinate_channels=True)
    models = [random_model(SMALL, seed=1), random_model(with_coordinates, seed=2)]
    frames = random_frames(2, 2)
    with torch.no_grad():
        fused = SingleImageReadout(models)(frames[:, :1].expand(-1, 2, -1, -1, -1))
        for k, model in enumerate(models):
            assert torch.allclose(fused[:, k], model(frames)[0][:, 1], atol=1e-6)
    dilated = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6), top_dilation=2)
    with pytest.raises(ValueError, match="share one architecture"):
        SingleImageReadout([models[0], random_model(dilated)])


# --- configuration -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(r_stack_sizes=(3, 5)), "r_stack_sizes has 2 entries"),
        (dict(stack_sizes=(1, 4, 6)), r"stack_sizes\[0\] = 1 must equal"),
        (dict(height=10), "must divide by 2\\*\\*\\(layers-1\\) = 4"),
        (dict(width=6), "must divide by"),
        (dict(layer_loss_weights=(1.0, 0.0)), "layer_loss_weights has 2 entries"),
        (dict(r_filter_size=4), "r_filter_size must be a positive odd integer"),
        (dict(stack_sizes=(3, 0, 6)), "positive integers"),
        (dict(pixel_max=0.0), "pixel_max"),
    ],
)
def test_config_validation(changes, message):
    fields = SMALL.to_dict() | {"layer_loss_weights": None} | changes
    with pytest.raises(ValueError, match=message):
        PredNetConfig(**fields)


def test_config_defaults_and_dict_round_trip():
    assert SMALL.layer_loss_weights == (1.0, 0.0, 0.0)
    as_json = json.loads(json.dumps(SMALL.to_dict()))
    assert PredNetConfig.from_dict(as_json) == SMALL
    with pytest.raises(ValueError, match="unknown PredNetConfig fields"):
        PredNetConfig.from_dict(as_json | {"peepholes": True})


# --- loss ----------------------------------------------------------------------------------------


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


# --- stateful inference --------------------------------------------------------------------------


def test_observe_gives_forwards_next_frame_predictions():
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


def two_step_predictions(model: PredNet, images: torch.Tensor) -> torch.Tensor:
    """The plain single-image read-out: PredNet.forward on [image, noise], output of step 1."""
    with torch.no_grad():
        return model(torch.stack([images, torch.rand_like(images)], dim=1))[0][:, 1]


# 5 x 5 gate filters and mixed filter sizes exercise the general cases of the read-out's algebra.
READOUT_CONFIGS = [SMALL, PredNetConfig(height=8, width=12, stack_sizes=(3, 4), r_stack_sizes=(3, 5),
                                        r_filter_size=5, ahat_filter_size=1, a_filter_size=5)]


@pytest.mark.parametrize("config", READOUT_CONFIGS)
@pytest.mark.parametrize("batch", [1, 3])
def test_single_image_readout_equals_two_plain_steps(config, batch):
    models = [random_model(config, seed) for seed in range(3)]
    frames = random_frames(batch, 3, config)  # network k reads frames[:, k]
    readout = SingleImageReadout(models)
    together = readout(frames)
    assert together.shape == frames.shape
    for k, model in enumerate(models):
        torch.testing.assert_close(together[:, k], two_step_predictions(model, frames[:, k]), atol=1e-5, rtol=0)
    assert together[:, 0].sub(together[:, 1]).abs().max() > 1e-2  # the networks really differ
    # Its cached step 0 is the zero-state top-down half of each network.
    with torch.no_grad():
        zero = models[1]._top_down(models[1].initial_state(1))
    r = config.r_stack_sizes[0]
    torch.testing.assert_close(readout.zero_top_down.r[0][:, r : 2 * r], zero.r[0], atol=0, rtol=0)
    torch.testing.assert_close(readout.zero_top_down.prediction[:, 3:6], zero.prediction, atol=0, rtol=0)


@pytest.mark.parametrize("kernel", [1, 3, 5])
def test_convolution_of_an_upsampled_input_as_one_transposed_convolution(kernel):
    torch.manual_seed(0)
    x, weight = torch.rand(2, 6, 4, 5), torch.randn(8, 3, kernel, kernel)  # 2 groups
    upsampled = F.interpolate(x, scale_factor=2, mode="nearest")
    expected = F.conv2d(upsampled, weight, padding=kernel // 2, groups=2)
    transposed = _upsampled_conv_as_transposed(weight, groups=2)
    assert transposed.shape == (6, 4, kernel + 1, kernel + 1)
    got = F.conv_transpose2d(x, transposed, stride=2, padding=kernel // 2, groups=2)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)


def test_single_image_readout_is_a_copy_of_the_weights():
    model = random_model()
    images = random_frames(2, 1)
    readout = SingleImageReadout([model])
    before = readout(images)
    with torch.no_grad():
        model.ahat[0].bias.add_(0.5)
    torch.testing.assert_close(readout(images), before, atol=0, rtol=0)
    assert not torch.allclose(two_step_predictions(model, images[:, 0]), before[:, 0], atol=1e-3)


def test_stateful_predictor_follows_weight_changes():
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


# --- checkpoints ---------------------------------------------------------------------------------


@pytest.fixture()
def checkpoint(tmp_path: Path) -> tuple[Path, PredNet]:
    model = random_model()
    path = tmp_path / "expert.safetensors"
    save_checkpoint(path, model, {"data_fingerprint": "abc123", "val_mse": 0.01, "copy_last_mse": 0.03})
    return path, model


def test_checkpoint_round_trip(checkpoint):
    path, model = checkpoint
    loaded, sidecar = load_checkpoint(path, expect=SMALL)
    frames = random_frames(2, 4)
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(model(frames), loaded(frames)))
    assert loaded.config == SMALL
    assert sidecar["metadata"] == {"data_fingerprint": "abc123", "val_mse": 0.01, "copy_last_mse": 0.03}
    assert sidecar["architecture"] == SMALL.to_dict()
    assert sidecar["image_size"] == {"channels": 3, "height": 8, "width": 12}
    assert sidecar["normalisation"] == "rgb/255"
    assert sorted(p.name for p in path.parent.iterdir()) == ["expert.json", "expert.safetensors"]  # no temp files
    # Loss weights are a training choice, not architecture: a different expectation still loads.
    load_checkpoint(path, expect=PredNetConfig(**SMALL.to_dict() | {"layer_loss_weights": (1.0, 0.1, 0.1)}))


def test_checkpoint_rejects_another_image_size(checkpoint):
    path, _ = checkpoint
    with pytest.raises(CheckpointError, match=r"expert.safetensors.*image size 8x12 differs from the expected 16x24"):
        load_checkpoint(path, expect=PredNetConfig(**SMALL.to_dict() | {"height": 16, "width": 24}))


def test_checkpoint_rejects_another_architecture(checkpoint):
    path, _ = checkpoint
    other = PredNetConfig(**SMALL.to_dict() | {"stack_sizes": (3, 4, 8), "layer_loss_weights": None})
    with pytest.raises(CheckpointError, match=r"expert.safetensors.*architecture differs: stack_sizes"):
        load_checkpoint(path, expect=other)


def test_checkpoint_rejects_a_missing_sidecar(checkpoint):
    path, _ = checkpoint
    sidecar_path(path).unlink()
    with pytest.raises(CheckpointError, match=r"expert.json is missing"):
        load_checkpoint(path)


def test_checkpoint_rejects_a_corrupt_sidecar(checkpoint):
    path, _ = checkpoint
    sidecar_path(path).write_text('{"format_version": 1, "archi')
    with pytest.raises(CheckpointError, match=r"expert.json is corrupt"):
        load_checkpoint(path)


def test_checkpoint_rejects_another_format_version(checkpoint):
    path, _ = checkpoint
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar_path(path).write_text(json.dumps(sidecar | {"format_version": 99}))
    with pytest.raises(CheckpointError, match=r"expert.safetensors: format version 99"):
        load_checkpoint(path)


def test_checkpoint_rejects_truncated_or_altered_weights(checkpoint):
    path, _ = checkpoint
    original = path.read_bytes()
    path.write_bytes(original[: len(original) // 2])
    with pytest.raises(CheckpointError, match=r"expert.safetensors: weights file is truncated"):
        load_checkpoint(path)
    altered = bytearray(original)
    altered[-3] ^= 0xFF
    path.write_bytes(bytes(altered))
    with pytest.raises(CheckpointError, match=r"weights file is corrupt: its sha256"):
        load_checkpoint(path)


def test_checkpoint_rejects_weights_that_do_not_fit_the_architecture(checkpoint):
    path, _ = checkpoint
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["architecture"]["r_stack_sizes"] = [3, 7, 6]  # the sidecar now claims another network
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"expert.safetensors: weights do not match the architecture"):
        load_checkpoint(path)


def test_checkpoint_metadata_must_be_json_and_nothing_is_written_otherwise(tmp_path):
    with pytest.raises(TypeError):
        save_checkpoint(tmp_path / "bad.safetensors", random_model(), {"when": object()})
    assert list(tmp_path.iterdir()) == []


# --- layering ------------------------------------------------------------------------------------


def test_module_imports_only_torch_numpy_safetensors_and_stdlib():
    source = (Path(__file__).resolve().parents[1] / "lfp" / "prednet.py").read_text()
    imported = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            imported.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split(".")[0])
    import sys

    third_party = {name for name in imported if name not in sys.stdlib_module_names and name != "__future__"}
    assert third_party <= {"torch", "numpy", "safetensors", "lfp"}
    # ... and of this project only the atomic writes, which import the standard library alone
    first_party = {node.module for node in ast.walk(ast.parse(source))
                   if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] == "lfp"}
    assert first_party <= {"core.atomic_files"}
    assert ".cuda(" not in source
