"""The fused single-image read-out (:class:`SingleImageReadout`): n PredNets' two-step
predictions from one image each, in one grouped pass, built from their weights for inference.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from lfp.prednet.config import PredNetConfig
from lfp.prednet.model import GATES, PredNet, _TopDown, hard_sigmoid


def _readout_shape(config: PredNetConfig) -> PredNetConfig:
    """What two PredNets must share to run as one grouped read-out."""
    return dataclasses.replace(config, coordinate_channels=False, layer_loss_weights=None)


def share_one_readout(models: Sequence[PredNet]) -> bool:
    """Whether ``models`` can run as one :class:`SingleImageReadout` (one architecture, coordinate
    channels aside)."""
    return len({_readout_shape(m.config) for m in models}) == 1


def _stacked_gates(model: PredNet, l: int) -> tuple[Tensor, Tensor]:
    """Layer l's four gate convolutions as one (i, f, o, c stacked), as :meth:`PredNet._top_down` runs them."""
    convs = [model.gates[gate][l] for gate in GATES]
    return torch.cat([conv.weight for conv in convs]), torch.cat([conv.bias for conv in convs])


def _upsampled_conv_as_transposed(weight: Tensor, groups: int) -> Tensor:
    """Weights of the stride-2 transposed convolution (kernel k + 1, padding k // 2) of x that
    equals the 'same' k x k convolution ``weight`` of x upsampled 2x by nearest neighbour.

    Output pixel 2i + a (a = 0, 1) of that convolution reads its tap j from input pixel
    i + (a + j - k // 2) // 2; in the transposed convolution's terms this is tap
    a + k // 2 - 2 * ((a + j - k // 2) // 2), so each such tap sums the k x k taps that land on
    it. Same result, (k + 1)^2 / (4 k^2) of the multiplications (4/9 for 3 x 3), no upsampled copy.
    """
    k = weight.shape[-1]
    taps = torch.zeros(k + 1, k, dtype=weight.dtype, device=weight.device)
    for j in range(k):
        for a in (0, 1):
            taps[a + k // 2 - 2 * ((a + j - k // 2) // 2), j] = 1
    kernel = torch.einsum("ty,sx,oiyx->oits", taps, taps, weight)
    # conv_transpose2d takes [in, out / groups, ...]: swap in and out within each group.
    return kernel.unflatten(0, (groups, -1)).transpose(1, 2).flatten(0, 1)


class SingleImageReadout:
    """Two-step single-image predictions of ``n`` PredNets of one architecture, for inference.

    Equals feeding each image at step 0 from the all-zero state and reading the prediction made
    at step 1 (``PredNet.forward`` on ``[image, anything]``), but skips what does not depend on
    the image:

    * step 0's top-down half starts from the zero state, so its R, C and Ahat of every layer are
      constants of the weights, computed once here; step 0 then costs only its bottom-up half;
    * of step 1 only the top-down half leads to the prediction, and its gates convolve
      ``concat(R[0], E[0], upsampled R[1])`` where R[0] is one of those constants: convolution is
      linear in its input channels, so the R[0] channels' share (plus the bias) is a constant too
      and only E[0] and the upsampled R[1] are convolved per call, the latter as one transposed
      convolution of R[1] (:func:`_upsampled_conv_as_transposed`).

    Network k's channels form group k of every convolution (``groups=n``), so one pass gives all
    n predictions. The weights are copied at construction: later changes to the models do not
    reach this object (build a new one).

    ``actions`` (one entry per model, ``[1, action_channels]`` or None) fixes the condition of
    action-conditional networks: like the coordinate maps it is a constant input, folded into
    the constants above. One conditional network given n times under n actions reads out all n
    actions' predictions in one pass.
    """

    @torch.no_grad()
    def __init__(self, models: Sequence[PredNet], actions: Sequence[Tensor | None] | None = None):
        if not models:
            raise ValueError("need at least one PredNet")
        actions = [None] * len(models) if actions is None else list(actions)
        if len(actions) != len(models):
            raise ValueError(f"need one condition per PredNet: {len(models)} PredNets, {len(actions)} actions")
        for model, action in zip(models, actions):
            model.check_actions(action, 1)
        config = models[0].config
        for model in models[1:]:
            # Coordinate maps are constant inputs, folded into each network's own gate constant
            # below, so networks with and without them fuse; everything else must agree.
            if _readout_shape(model.config) != _readout_shape(config):
                raise ValueError(f"the PredNets must share one architecture: {model.config} != {config}")
        self.config, self.n = config, len(models)
        weight = models[0].ahat[0].weight
        self.device, self.dtype = weight.device, weight.dtype
        layers = config.num_layers
        zero = [m._top_down(m.initial_state(1, self.device), None if a is None else a.to(self.device))
                for m, a in zip(models, actions)]
        # Along the channels network after network, as the grouped convolutions need them.
        self.zero_top_down = _TopDown([torch.cat([z.r[l] for z in zero], 1) for l in range(layers)],
                                      [torch.cat([z.c[l] for z in zero], 1) for l in range(layers)],
                                      torch.cat([z.prediction for z in zero], 1))
        self._zero_ahat = [self.zero_top_down.prediction] + [
            torch.cat([F.relu(m.ahat[l](z.r[l])) for m, z in zip(models, zero)], 1) for l in range(1, layers)]
        # Weights in channels-last order: oneDNN then picks its faster NHWC kernels (about 12% on this CPU).
        last = torch.channels_last
        self._a = [(torch.cat([m.a[l].weight for m in models]).contiguous(memory_format=last),
                    torch.cat([m.a[l].bias for m in models])) for l in range(layers - 1)]
        self._ahat0 = (torch.cat([m.ahat[0].weight for m in models]).contiguous(memory_format=last),
                       torch.cat([m.ahat[0].bias for m in models]))
        # Gate weights by input: R[0], the coordinate maps and the action planes (folded into a
        # constant per network), E[0], upsampled R[1] (if any).
        self._gate_constant, self._gate_error_weight, self._gate_up_weight = [], [], []
        self._dilation = [config.dilation(l) for l in range(layers)]
        for l in range(layers):
            r, e = config.r_stack_sizes[l], 2 * config.stack_sizes[l]
            up = config.r_stack_sizes[l + 1] if l < layers - 1 else 0
            weights, constants = [], []
            for model, z, action in zip(models, zero, actions):
                weight, bias = _stacked_gates(model, l)
                inputs, taps = [z.r[l]], [weight[:, :r]]
                if model.config.coordinate_channels:
                    inputs.append(model.coordinates(l, 1))
                if action is not None:
                    inputs.append(model.action_planes(l, action.to(self.device)))
                if len(inputs) > 1:
                    taps.append(weight[:, r + e + up :])  # coordinates, then action planes
                constants.append(F.conv2d(torch.cat(inputs, 1), torch.cat(taps, 1), bias,
                                          padding=self._dilation[l] * (weight.shape[-1] // 2),
                                          dilation=self._dilation[l]))
                weights.append(weight[:, r : r + e + up])
            weight = torch.cat(weights)
            self._gate_constant.append(torch.cat(constants, 1))
            self._gate_error_weight.append(weight[:, :e].contiguous(memory_format=last))
            if l < layers - 1:
                up_weight = _upsampled_conv_as_transposed(weight[:, e:], self.n)
                self._gate_up_weight.append(up_weight.contiguous(memory_format=last))

    def _conv(self, x: Tensor, weight: Tensor, bias: Tensor | None, dilation: int = 1) -> Tensor:
        """Grouped 'same' convolution of ``x [B, n * C, h, w]``."""
        return F.conv2d(x, weight, bias, padding=dilation * (weight.shape[-1] // 2), dilation=dilation,
                        groups=self.n)

    def _grouped(self, x: Tensor) -> Tensor:
        """``[B, n * C, h, w]`` as ``[B, n, C, h, w]``, to concatenate within each network."""
        return x.unflatten(1, (self.n, -1))

    def __call__(self, frames: Tensor) -> Tensor:
        """``frames [B, n, C, H, W]`` (network k sees ``frames[:, k]``) -> predictions ``[B, n, C, H, W]``."""
        layers = self.config.num_layers
        # Step 0, bottom-up half: errors of the frame against the constant zero-state predictions.
        errors, target = [], frames.flatten(1, 2)
        for l in range(layers):
            difference = self._grouped(self._zero_ahat[l] - target)
            error = torch.cat([F.relu(difference), F.relu(-difference)], dim=2).flatten(1, 2)
            errors.append(error.contiguous(memory_format=torch.channels_last))  # convolved twice
            if l < layers - 1:
                weight, bias = self._a[l]
                target = F.max_pool2d(F.relu(self._conv(errors[l], weight, bias)), 2)
        # Step 1, top-down half, from the constant R[0], C[0] and the new errors.
        r = None
        for l in reversed(range(layers)):
            pre = self._conv(errors[l], self._gate_error_weight[l], None, self._dilation[l]).add_(self._gate_constant[l])
            if r is not None:
                pre.add_(F.conv_transpose2d(r, self._gate_up_weight[l], stride=2,
                                            padding=self.config.r_filter_size // 2, groups=self.n))
            # The gate arithmetic in NCHW order: sliced per gate, channels-last tensors of few
            # channels (3 on layer 0) give short strided runs that elementwise kernels do slowly.
            pre = pre.contiguous().unflatten(1, (self.n, 4, -1))
            gates = hard_sigmoid(pre[:, :, :3])  # i, f, o
            c = gates[:, :, 1] * self._grouped(self.zero_top_down.c[l]) + gates[:, :, 0] * torch.tanh(pre[:, :, 3])
            r = (gates[:, :, 2] * torch.tanh(c)).flatten(1, 2)
        weight, bias = self._ahat0
        prediction = torch.clamp(F.relu(self._conv(r, weight, bias)), max=self.config.pixel_max)
        # Contiguous (not channels-last) so that callers' reductions over C, H, W run at full speed.
        return self._grouped(prediction).contiguous()

