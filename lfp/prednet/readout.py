"""The fused single-image read-out (:class:`SingleImageReadout`): n PredNets' two-step
predictions from one image each, in one grouped pass, built from their weights for inference.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from lfp_baxter.lfp.prednet.config import PredNetConfig
from lfp_baxter.lfp.prednet.kernels import (
    ConvBank,
    gate_affine,
    gate_layout,
    lstm_update,
    max_pool_2x2,
    upsampled_conv_as_subpixel,
)
from lfp_baxter.lfp.prednet.model import GATES, PredNet, _TopDown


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


def gate_constant(model: PredNet, l: int, r: Tensor | None, action: Tensor | None, dtype: torch.dtype) -> Tensor:
    """The share of layer l's gate pre-activations that is the same at every step: the bias and
    the taps on the constant inputs (the coordinate maps, the action planes) and, given ``r``, on
    those R units; ``[1, 4R, h, w]``, with :func:`lfp_baxter.lfp.prednet.kernels.gate_affine` applied."""
    config = model.config
    weight, bias = _stacked_gates(model, l)
    rows, e = config.r_stack_sizes[l], 2 * config.stack_sizes[l]
    up = config.r_stack_sizes[l + 1] if l < config.num_layers - 1 else 0
    h, w = config.height // 2**l, config.width // 2**l
    inputs, taps = [], []
    if r is not None:
        inputs.append(r)
        taps.append(weight[:, :rows])
    if config.coordinate_channels:
        inputs.append(model.coordinates(l, 1))
    if action is not None:
        inputs.append(model.action_planes(l, action.to(weight.device)))
    if len(inputs) > (r is not None):
        taps.append(weight[:, rows + e + up :])  # coordinates, then action planes
    if inputs:
        constant = F.conv2d(torch.cat(inputs, 1), torch.cat(taps, 1), bias, padding=config.dilation(l) * (
            weight.shape[-1] // 2), dilation=config.dilation(l))
    else:
        constant = bias[None, :, None, None].expand(1, -1, h, w)
    scale, shift = gate_affine(rows, dtype, weight.device)
    return constant * scale[:, None, None] + shift[:, None, None]


def gate_input_weights(model: PredNet, l: int) -> tuple[Tensor, Tensor, Tensor | None]:
    """Layer l's gate taps on R_l, on E_l and on the upsampled R_{l+1} (None on the top layer),
    with :func:`lfp_baxter.lfp.prednet.kernels.gate_affine`'s scale; the last in its sub-pixel form
    (:func:`lfp_baxter.lfp.prednet.kernels.upsampled_conv_as_subpixel`)."""
    config = model.config
    weight, _ = _stacked_gates(model, l)
    rows, e = config.r_stack_sizes[l], 2 * config.stack_sizes[l]
    weight = weight * gate_affine(rows, weight.dtype, weight.device)[0][:, None, None, None]
    up = None
    if l < config.num_layers - 1:
        up = upsampled_conv_as_subpixel(weight[:, rows + e : rows + e + config.r_stack_sizes[l + 1]])[0]
    return weight[:, :rows], weight[:, rows : rows + e], up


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
      and only E[0] and the upsampled R[1] are convolved per call, the latter at R[1]'s own
      resolution (:func:`lfp_baxter.lfp.prednet.kernels.upsampled_conv_as_subpixel`).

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
        n = self.n
        weight = models[0].ahat[0].weight
        self.device, self.dtype = weight.device, weight.dtype
        layers = config.num_layers
        zero = [m._top_down(m.initial_state(1, self.device), None if a is None else a.to(self.device))
                for m, a in zip(models, actions)]
        # Along the channels network after network, as the grouped convolutions need them.
        self.zero_top_down = _TopDown([torch.cat([z.r[l] for z in zero], 1) for l in range(layers)],
                                      [torch.cat([z.c[l] for z in zero], 1) for l in range(layers)],
                                      torch.cat([z.prediction for z in zero], 1))
        zero_ahat = [self.zero_top_down.prediction] + [
            torch.cat([F.relu(m.ahat[l](z.r[l])) for m, z in zip(models, zero)], 1) for l in range(1, layers)]
        # E = relu([Ahat, -Ahat] - [A, -A]) in one multiply-add from these [1, n, 2, C, h, w].
        self._sign = torch.tensor([1.0, -1.0], dtype=self.dtype, device=self.device).view(1, 1, 2, 1, 1, 1)
        self._signed_zero_ahat = [z.unflatten(1, (n, 1, -1)) * self._sign[0] for z in zero_ahat]
        # In the layout of each layer's gate arithmetic (see __call__).
        self._zero_c = [c.contiguous(memory_format=gate_layout(rows)).unflatten(1, (n, -1))
                        for c, rows in zip(self.zero_top_down.c, config.r_stack_sizes)]
        self._gate_constant = [torch.cat([gate_constant(m, l, z.r[l], a, self.dtype) for m, z, a in
                                          zip(models, zero, actions)], 1).contiguous(memory_format=torch.channels_last)
                               for l in range(layers)]
        # Per layer: the convolutions of E_l (A_{l+1} and the gates' share), and of R_{l+1}
        # (the gates' share of its upsampled copy).
        self._error_convs, self._up_convs = [], []
        for l in range(layers):
            size = (1, n * 2 * config.stack_sizes[l], config.height // 2**l, config.width // 2**l)
            taps = [gate_input_weights(m, l) for m in models]
            parts = [(torch.cat([t[1] for t in taps]), None, config.dilation(l))]
            if l < layers - 1:
                parts.insert(0, (torch.cat([m.a[l].weight for m in models]), torch.cat([m.a[l].bias for m in models]), 1))
                up_size = (1, n * config.r_stack_sizes[l + 1], size[2] // 2, size[3] // 2)
                self._up_convs.append(ConvBank([(torch.cat([t[2] for t in taps]), None, 1)], n, up_size))
            # Grouped convolutions of few channels per group run faster apart than stacked.
            self._error_convs.append(ConvBank(parts, n, size, fuse=n == 1))
        self._ahat0 = ConvBank([(torch.cat([m.ahat[0].weight for m in models]),
                                 torch.cat([m.ahat[0].bias for m in models]), 1)],
                               n, (1, n * config.r_stack_sizes[0], config.height, config.width))

    def __call__(self, frames: Tensor) -> Tensor:
        """``frames [B, n, C, H, W]`` (network k sees ``frames[:, k]``) -> predictions ``[B, n, C, H, W]``."""
        layers, n = self.config.num_layers, self.n
        # Step 0, bottom-up half: errors of the frame against the constant zero-state predictions.
        # The convolutions' outputs are channels-last (oneDNN's fast layout), where pooling and
        # pixel shuffles are fast too; elementwise arithmetic slices of few channels (the error
        # units, layer 0's gates) run on NCHW copies instead, where their runs are long.
        gate_shares, target = [], frames.unsqueeze(2)
        for l in range(layers):
            error = torch.addcmul(self._signed_zero_ahat[l], self._sign, target, value=-1).relu_().flatten(1, 3)
            outputs = self._error_convs[l](error)
            gate_shares.append(outputs[-1])
            if l < layers - 1:
                pooled = max_pool_2x2(outputs[0]).relu_()
                target = pooled.contiguous().unflatten(1, (n, 1, -1))
        # Step 1, top-down half, from the constant R[0], C[0] and the new errors.
        r = None
        for l in reversed(range(layers)):
            if r is None:
                pre = gate_shares[l] + self._gate_constant[l]
            else:
                pre = F.pixel_shuffle(self._up_convs[l](r)[0], 2).add_(gate_shares[l]).add_(self._gate_constant[l])
            pre = pre.contiguous(memory_format=gate_layout(self.config.r_stack_sizes[l]))
            r = lstm_update(pre.unflatten(1, (n, 4, -1)), self._zero_c[l])[0].flatten(1, 2)
        prediction = self._ahat0(r)[0].clamp_(0.0, self.config.pixel_max)  # relu, then at most pixel_max
        return prediction.contiguous().unflatten(1, (n, -1))
