"""Shared by the PredNet and policy tests."""

import pytest
import torch

from lfp_baxter.lfp.prednet import PredNet, PredNetConfig

SMALL = PredNetConfig(height=8, width=12, stack_sizes=(3, 4, 6), r_stack_sizes=(3, 5, 6))


def write_untrained_models(folder):
    """Six tiny untrained predictors (seed 0) in ``folder``, as ``lfp train`` names them: they
    wander, so every trajectory runs all its steps, cheaply. Returns ``folder``."""
    from lfp_baxter.lfp.prednet import save_checkpoint
    from lfp_baxter.lfp.training.sequences import PREDICTORS

    torch.manual_seed(0)
    config = PredNetConfig(channels=3, height=12, width=20, stack_sizes=(3, 4), r_stack_sizes=(3, 4))
    for name in PREDICTORS:
        save_checkpoint(folder / f"{name}.safetensors", PredNet(config), {"predictor": name})
    return folder


def random_prednet(config: PredNetConfig, seed: int = 0, bias_range: float = 0.5) -> PredNet:
    """A PredNet with random biases too (glorot weights, zero biases by default), so no output is
    trivially zero and a mixed-up bias would show."""
    torch.manual_seed(seed)
    model = PredNet(config)
    with torch.no_grad():
        for name, parameter in model.named_parameters():
            if name.endswith("bias"):
                parameter.uniform_(-bias_range, bias_range)
    return model.eval()


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """These tensors are tiny: a second intra-op thread gains nothing, and when another job
    loads the CPU its spin-waiting made the learning test over ten times slower. (A test module
    uses it by importing it.)"""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(params=["onednn", "aten"])
def conv_backend(request):
    """Every inference convolution through prepacked oneDNN (where it runs), or through
    ``F.conv2d``: the results must not depend on which. (A test uses it by naming it.)"""
    from lfp_baxter.lfp.prednet.kernels import ConvBank

    ConvBank.use_onednn = request.param == "onednn"
    yield request.param
    ConvBank.use_onednn = True


def random_model(config: PredNetConfig = SMALL, seed: int = 0) -> PredNet:
    return random_prednet(config, seed)


def random_frames(batch: int, steps: int, config: PredNetConfig = SMALL, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(batch, steps, config.channels, config.height, config.width, generator=g)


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


def two_step_predictions(model: PredNet, images: torch.Tensor) -> torch.Tensor:
    """The plain single-image read-out: PredNet.forward on [image, noise], output of step 1."""
    with torch.no_grad():
        return model(torch.stack([images, torch.rand_like(images)], dim=1))[0][:, 1]
