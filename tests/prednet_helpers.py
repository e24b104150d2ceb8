"""Shared by the PredNet and policy tests."""

import torch

from lfp.prednet import PredNet, PredNetConfig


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
