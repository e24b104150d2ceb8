"""Building blocks of the inference passes (:mod:`lfp_baxter.lfp.prednet.readout`, :mod:`lfp_baxter.lfp.prednet.stateful`).

At 3-16-32 channels and 36 x 60 pixels a PredNet step costs more in per-operator overhead,
layout changes and poorly vectorised small kernels than in arithmetic, so these blocks keep the
operator count low and each tensor in the layout its consumers run fastest on:

* :class:`ConvBank` - several 'same' convolutions of one input as few oneDNN calls: convolutions
  of one kernel size and dilation share a call (their output channels stacked), with weights
  reordered once into oneDNN's own layout. Their outputs are channels-last, where pooling and
  pixel shuffles are fast; float64, GPUs and dense convolutions of few input channels run
  through ``F.conv2d`` instead.
* :func:`upsampled_conv_as_subpixel` - a convolution of a 2x nearest-upsampled input as a
  convolution at the low resolution followed by ``pixel_shuffle`` (no upsampled copy; oneDNN
  runs it faster than the equivalent transposed convolution, whose grouped form it runs slowly).
* :func:`gate_affine` - Keras' hard sigmoid folded into the i, f, o rows of a gate convolution,
  so that the gates need only a clamp.
* :func:`lstm_update`, :func:`error_units`, :func:`max_pool_2x2` - the ConvLSTM update, the error
  units and the pooling in a few elementwise operators. Elementwise slices of few channels run
  slowly on channels-last tensors (short strided runs): the callers give them NCHW copies below
  :data:`GATE_ROWS_CHANNELS_LAST` channels.

Everything here is a rearrangement of the reference computation: the results equal
``PredNet.forward``'s up to float rounding (the tests hold them to 1e-5).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

# Keras' hard_sigmoid is clip(0.2 x + 0.5, 0, 1).
HARD_SIGMOID_SLOPE, HARD_SIGMOID_SHIFT = 0.2, 0.5
#: From this many R channels per layer on, the gate arithmetic runs on channels-last tensors
#: (a copy to NCHW costs more than the shorter runs); below it, on an NCHW copy.
GATE_ROWS_CHANNELS_LAST = 16
#: Dense convolutions of at most this many input channels run faster through ``F.conv2d`` (an
#: unfold and a matrix product, in NCHW) than through oneDNN.
SMALL_INPUT_CHANNELS = 8


def gate_layout(rows: int) -> torch.memory_format:
    """The layout a layer of ``rows`` R channels runs its gate arithmetic in."""
    return torch.channels_last if rows >= GATE_ROWS_CHANNELS_LAST else torch.contiguous_format


def _onednn_runs(weight: Tensor, groups: int) -> bool:
    """Whether a convolution of these weights runs through the prepacked oneDNN operator."""
    return (ConvBank.use_onednn and weight.device.type == "cpu" and weight.dtype == torch.float32
            and not (groups == 1 and weight.shape[1] <= SMALL_INPUT_CHANNELS)
            and torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_convolution_pointwise"))


class _FixedConv:
    """One grouped 'same' convolution whose weights never change."""

    def __init__(self, weight: Tensor, bias: Tensor | None, groups: int, dilation: int, input_size: Sequence[int]):
        self.padding = [dilation * (weight.shape[-1] // 2)] * 2
        self.dilation, self.groups = [dilation] * 2, groups
        self.macs_per_output = weight[0].numel()  # multiply-accumulates per output value
        self.bias = None if bias is None else bias.contiguous()
        self.onednn = _onednn_runs(weight, groups)
        if self.onednn:
            # Reordered once for an input of this size (other sizes still run, reordered per call).
            self.weight = torch._C._nn.mkldnn_reorder_conv2d_weight(
                weight.contiguous().to_mkldnn(), self.padding, [1, 1], self.dilation, groups, list(input_size))
        else:
            self.weight = weight.contiguous()

    def __call__(self, x: Tensor) -> Tensor:
        if self.onednn:  # the output is channels-last
            return torch.ops.mkldnn._convolution_pointwise(x, self.weight, self.bias, self.padding, [1, 1],
                                                          self.dilation, self.groups, "none", [], "")
        return F.conv2d(x, self.weight, self.bias, padding=self.padding, dilation=self.dilation, groups=self.groups)


class ConvBank:
    """Convolutions of one input ``[B, n * C, h, w]``, grouped by network (``groups = n``).

    ``parts``: ``(weight [n * out, C, k, k], bias [n * out] or None, dilation)`` per output, network
    after network in every part. Calling the bank returns each part's output ``[B, n * out, h, w]``;
    parts of one kernel size and dilation share a call unless ``fuse`` is False (grouped
    convolutions of few channels per group run faster apart than stacked).
    """

    #: False runs every bank through ``F.conv2d`` (the tests compare both).
    use_onednn = True

    def __init__(self, parts: Sequence[tuple[Tensor, Tensor | None, int]], groups: int, input_size: Sequence[int],
                 fuse: bool = True):
        self.groups = groups
        self.sizes = [weight.shape[0] // groups for weight, _, _ in parts]
        calls: dict[object, list[int]] = {}
        for index, (weight, _, dilation) in enumerate(parts):
            calls.setdefault((weight.shape[-1], dilation) if fuse else index, []).append(index)
        self._calls, self._where = [], [(0, 0)] * len(parts)
        for members in calls.values():
            weight = torch.cat([parts[i][0].unflatten(0, (groups, -1)) for i in members], 1).flatten(0, 1)
            bias = None
            if any(parts[i][1] is not None for i in members):
                biases = [parts[i][1] if parts[i][1] is not None else parts[i][0].new_zeros(parts[i][0].shape[0])
                          for i in members]
                bias = torch.cat([b.unflatten(0, (groups, -1)) for b in biases], 1).flatten()
            offset = 0
            for i in members:
                self._where[i] = (len(self._calls), offset)
                offset += self.sizes[i]
            self._calls.append((_FixedConv(weight, bias, groups, parts[members[0]][2], input_size), offset))

    def __call__(self, x: Tensor) -> list[Tensor]:
        if self._calls[0][0].onednn:
            x = x.contiguous(memory_format=torch.channels_last)  # once, not in every oneDNN call
        outputs = [conv(x) for conv, _ in self._calls]
        parts = []
        for (call, offset), size in zip(self._where, self.sizes):
            total = self._calls[call][1]
            if total == size:
                parts.append(outputs[call])
            else:  # a view for one network; the channels gathered for several
                part = outputs[call].unflatten(1, (self.groups, total))[:, :, offset : offset + size]
                parts.append(part.reshape(part.shape[0], -1, *part.shape[3:]))
        return parts


def upsampled_conv_as_subpixel(weight: Tensor) -> tuple[Tensor, int]:
    """Weights of the convolution at low resolution whose ``pixel_shuffle(., 2)`` equals the 'same'
    k x k convolution ``weight [out, in, k, k]`` of the input upsampled 2x by nearest neighbour.

    Output pixel 2y + a of that convolution reads its tap j from input pixel
    y + floor((a + j - k // 2) / 2): for each phase (a, b) a small kernel at low resolution,
    the k x k taps that land on one input pixel summed. Returns the weights ``[4 * out, in, K, K]``
    (each output channel's four phases in ``pixel_shuffle`` order) and K, the low-resolution
    kernel size (3 for k = 3 or 5), whose 'same' padding is K // 2.
    """
    k = weight.shape[-1]
    p = k // 2
    q = (p + 1) // 2
    taps = torch.zeros(2, 2 * q + 1, k, dtype=weight.dtype, device=weight.device)
    for a in (0, 1):
        for j in range(k):
            taps[a, (a + j - p) // 2 + q, j] = 1
    kernel = torch.einsum("ayj,bxi,ocji->oabcyx", taps, taps, weight)  # [out, 2, 2, in, K, K]
    return kernel.flatten(0, 2), 2 * q + 1


def gate_affine(rows: int, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor]:
    """Per-row scale and shift of a stacked gate convolution (i, f, o, c of ``rows`` channels each)
    that put Keras' hard-sigmoid slope and offset into the i, f, o rows; c is unchanged."""
    scale = torch.tensor([HARD_SIGMOID_SLOPE] * (3 * rows) + [1.0] * rows, dtype=dtype, device=device)
    shift = torch.tensor([HARD_SIGMOID_SHIFT] * (3 * rows) + [0.0] * rows, dtype=dtype, device=device)
    return scale, shift


def lstm_update(pre: Tensor, c: Tensor) -> tuple[Tensor, Tensor]:
    """The ConvLSTM update from gate pre-activations ``pre [B, n, 4, R, h, w]`` (i, f, o rows through
    :func:`gate_affine`; overwritten) and the previous cell ``c [B or 1, n, R, h, w]``: returns
    ``(R, C)``, each ``[B, n, R, h, w]``. ``C = f c + i tanh(c_pre)``, ``R = o tanh(C)``."""
    ifo = pre[:, :, :3].clamp_(0.0, 1.0)
    cell = torch.addcmul(pre[:, :, 3].tanh_().mul_(ifo[:, :, 0]), ifo[:, :, 1], c)
    return ifo[:, :, 2] * torch.tanh(cell), cell


def max_pool_2x2(x: Tensor) -> Tensor:
    """``F.max_pool2d(x, 2)`` as two elementwise maxima of strided views: as fast whatever the
    layout (the pooling kernel is slow on NCHW tensors and on channel slices)."""
    rows = torch.maximum(x[:, :, 0::2], x[:, :, 1::2])
    return torch.maximum(rows[:, :, :, 0::2], rows[:, :, :, 1::2])


def error_units(prediction: Tensor, target: Tensor) -> Tensor:
    """``[relu(prediction - target), relu(target - prediction)]`` along the channels,
    ``[B, C, h, w] -> [B, 2C, h, w]``: one subtraction, one broadcast multiply by (1, -1), one relu."""
    difference = (prediction - target).unsqueeze(1)
    return torch.mul(difference, _SIGNS.to(difference)).relu_().flatten(1, 2)


_SIGNS = torch.tensor([1.0, -1.0]).view(1, 2, 1, 1, 1)
