"""lfp/prednet/readout.py: the fused single-image read-out equals two plain steps of each network."""

import pytest
import torch
from tests.support.prednet_helpers import (  # noqa: F401
    SMALL,
    conv_backend,
    one_thread,
    random_frames,
    random_model,
    two_step_predictions,
)

from lfp_baxter.lfp.prednet import PredNetConfig, SingleImageReadout


def test_networks_with_and_without_coordinates_share_one_grouped_read_out(conv_backend):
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


READOUT_CONFIGS = [SMALL, PredNetConfig(height=8, width=12, stack_sizes=(3, 4), r_stack_sizes=(3, 5),
                                        r_filter_size=5, ahat_filter_size=1, a_filter_size=5)]


@pytest.mark.parametrize("config", READOUT_CONFIGS)
@pytest.mark.parametrize("batch", [1, 3])
def test_single_image_readout_equals_two_plain_steps(config, batch, conv_backend):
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


def test_single_image_readout_is_a_copy_of_the_weights():
    model = random_model()
    images = random_frames(2, 1)
    readout = SingleImageReadout([model])
    before = readout(images)
    with torch.no_grad():
        model.ahat[0].bias.add_(0.5)
    torch.testing.assert_close(readout(images), before, atol=0, rtol=0)
    assert not torch.allclose(two_step_predictions(model, images[:, 0]), before[:, 0], atol=1e-3)
