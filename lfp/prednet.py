"""PredNet (Lotter, Kreiman & Cox 2016) in PyTorch, following the authors' Keras code.

This is the hardware-independent learning core: it imports only torch, numpy, safetensors and
the standard library (:mod:`core.atomic_files` is standard library only), and never hard-codes a
device (everything defaults to the CPU).

What is faithful to the reference (coxlab/prednet ``prednet.py``, ``kitti_train.py``):

* One time step runs the representation (R) units top-down, then predictions and errors
  bottom-up. Layer l's ConvLSTM sees ``concat(R_l[t-1], E_l[t-1], upsample2x(R_{l+1}[t]))``
  (no upsampled term on the top layer). Its gates i, f, o, c are separate 'same'-padded
  convolutions (own parameters and initialisation; evaluated as one stacked conv for speed);
  i, f, o use Keras' ``hard_sigmoid`` = clip(0.2 x + 0.5, 0, 1) (not
  ``torch.nn.functional.hardsigmoid``, which is x/6 + 1/2), c uses tanh;
  ``C = f*C[t-1] + i*tanh(conv_c)`` and ``R = o*tanh(C)``; no peepholes.
* ``Ahat_l = relu(conv(R_l))``, clipped at ``pixel_max`` on layer 0 (the frame prediction);
  ``E_l = concat(relu(Ahat_l - A_l), relu(A_l - Ahat_l))``;
  ``A_{l+1} = maxpool2x2(relu(conv(E_l)))``; ``A_0`` is the frame scaled to [0, 1] ("rgb/255").
* All states are zero at t = 0, so the output at t = 0 is the same blank prediction whatever the
  input; the output at step t predicts frame t from frames 0..t-1. Predicting the next frame from
  a single image therefore takes two steps (:meth:`StatefulPredictor.predict_single`).
* The "error" output is the per-layer mean of the error units at each step; the training loss
  (:func:`prednet_loss`) weights it by layer (default "L_0": (1, 0, ..., 0)) and by time
  (1/(nt-1) for t >= 1, 0 at t = 0), averaged over the batch, as ``kitti_train.py`` does.
* Extrapolation (``extrap_start_time = k``): from step k on, the prediction output at the
  previous step is fed in place of the real frame (zeros before any step), exactly as the Keras
  layer does; see coxlab/prednet issue #30 for the authors' reading of this.
* Convolution weights are Glorot-uniform, biases zero (Keras' defaults).

Deliberate differences, none of which changes the computation:

* Filter sizes must be odd, so that 'same' padding is symmetric as in Keras (TensorFlow and
  PyTorch pad even kernels differently).
* The A convolution takes ``2 * stack_sizes[l]`` input channels (the actual size of E_l); the
  Keras ``build`` sized it from ``R_stack_sizes``, which only agrees when both stacks are equal.

Stack sizes and image size are configuration (:class:`PredNetConfig`). The KITTI recipe used
(3, 48, 96, 192) at 128 x 160; the project's CPU default (``lfp train``, ``lfp reproduce``) is
(3, 16, 32) at 36 x 60, chosen by measurement on a 2-core CPU:

* 36 x 60 is 4 pixels per grid cell, the puck about 4 x 4 pixels: enough to place it, and the
  size must divide by 2**(layers - 1) = 4.
* One training step (batch 4, nt = 5, forward + backward + Adam) costs 0.25 s on one thread at
  (3, 16, 32), 0.45 s at (3, 24, 48), 0.71 s at (3, 32, 64); the KITTI sizes take seconds. Six
  networks must train in about 18 of the reproduction's 30 minutes, which (3, 16, 32) allows for
  80 epochs of the paper's 64 samples; the larger stacks would allow under 30.
* Three layers (not four) because 36 does not divide by 8; the top layer at 9 x 15 still gives
  the two-step read-out a receptive field of about +-15 pixels (nearly 4 cells).

Checkpoints are a safetensors file of the state_dict plus a JSON sidecar (same name, ``.json``)
recording the format version, architecture, image size, normalisation, a checksum of the weights
and the caller's metadata; :func:`load_checkpoint` refuses anything inconsistent with a
:class:`CheckpointError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
import safetensors
import safetensors.torch
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from core.atomic_files import write_bytes_atomic

CHECKPOINT_FORMAT_VERSION = 1
NORMALISATION = "rgb/255"  # A_0 = RGB uint8 / 255, in [0, 1]
KITTI_STACK_SIZES = (3, 48, 96, 192)  # the reference recipe, for comparison only

GATES = ("i", "f", "o", "c")
COORDINATE_CHANNELS = 2  # x and y


def coordinate_maps(height: int, width: int, dtype: torch.dtype = torch.float32) -> Tensor:
    """``[2, height, width]``: x from -1 (left) to 1 (right), y from -1 (top) to 1 (bottom),
    at pixel centres."""
    ys = torch.linspace(-1.0, 1.0, height, dtype=dtype) if height > 1 else torch.zeros(1, dtype=dtype)
    xs = torch.linspace(-1.0, 1.0, width, dtype=dtype) if width > 1 else torch.zeros(1, dtype=dtype)
    return torch.stack([xs.expand(height, width), ys[:, None].expand(height, width)])


def hard_sigmoid(x: Tensor) -> Tensor:
    """Keras' hard_sigmoid, clip(0.2 x + 0.5, 0, 1); PyTorch's hardsigmoid has slope 1/6."""
    return torch.clamp(0.2 * x + 0.5, 0.0, 1.0)


@dataclass(frozen=True, kw_only=True)
class PredNetConfig:
    """Architecture and input resolution of a PredNet.

    ``stack_sizes[l]`` is the number of A / Ahat channels of layer l (``stack_sizes[0]`` is the
    number of image channels), ``r_stack_sizes[l]`` that of its R units. ``height`` and
    ``width`` are the model's resolution and must divide by 2**(layers - 1).
    ``layer_loss_weights`` defaults to (1, 0, ..., 0) ("L_0").
    """

    channels: int = 3
    height: int
    width: int
    stack_sizes: tuple[int, ...]
    r_stack_sizes: tuple[int, ...]
    a_filter_size: int = 3
    ahat_filter_size: int = 3
    r_filter_size: int = 3
    pixel_max: float = 1.0
    layer_loss_weights: tuple[float, ...] | None = None
    # Position made learnable (off: the reference computation, unchanged). With
    # ``coordinate_channels`` every ConvLSTM input also gets two constant maps, x and y in [-1, 1]
    # across the image (CoordConv, Liu et al. 2018): a convolution alone cannot tell one cell of a
    # uniform grid from another, and the expert's rule depends on where the puck is.
    coordinate_channels: bool = False
    # Dilation of the top layer's ConvLSTM convolutions: widens what the read-out sees (at 2, a
    # 3 x 3 gate on the 9 x 15 top layer spans 5 x 5 of its cells) at no extra cost.
    top_dilation: int = 1
    # An action-conditional network (0: none, the paper's one network per action). With
    # ``action_channels = n`` every ConvLSTM input also gets n constant planes holding the
    # condition (a one-hot action), after the coordinate maps; every forward call then names it
    # (``actions [B, n]``). Every layer, not the bottom one only: a move of one cell is 4 pixels
    # at 36 x 60, which only the upper layers' receptive fields span (lfp.action_conditional).
    action_channels: int = 0

    def __post_init__(self) -> None:
        # Accept lists (e.g. from JSON) but store tuples, so the config stays hashable.
        object.__setattr__(self, "stack_sizes", tuple(self.stack_sizes))
        object.__setattr__(self, "r_stack_sizes", tuple(self.r_stack_sizes))
        layers = len(self.stack_sizes)
        if self.layer_loss_weights is None:
            object.__setattr__(self, "layer_loss_weights", (1.0,) + (0.0,) * (layers - 1))
        else:
            object.__setattr__(self, "layer_loss_weights", tuple(float(w) for w in self.layer_loss_weights))
        self._validate()

    def _validate(self) -> None:
        layers = len(self.stack_sizes)
        if layers < 1:
            raise ValueError("stack_sizes must name at least one layer")
        if len(self.r_stack_sizes) != layers:
            raise ValueError(
                f"r_stack_sizes has {len(self.r_stack_sizes)} entries but stack_sizes has {layers}; "
                "there must be one per layer")
        if len(self.layer_loss_weights) != layers:
            raise ValueError(
                f"layer_loss_weights has {len(self.layer_loss_weights)} entries, expected one per layer ({layers})")
        sizes = (self.channels, self.height, self.width) + self.stack_sizes + self.r_stack_sizes
        if not all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s > 0 for s in sizes):
            raise ValueError(f"channels, height, width and stack sizes must be positive integers: {self}")
        if self.stack_sizes[0] != self.channels:
            raise ValueError(
                f"stack_sizes[0] = {self.stack_sizes[0]} must equal the number of image channels ({self.channels})")
        for name in ("a_filter_size", "ahat_filter_size", "r_filter_size"):
            size = getattr(self, name)
            if not isinstance(size, (int, np.integer)) or size < 1 or size % 2 == 0:
                raise ValueError(f"{name} must be a positive odd integer (symmetric 'same' padding), got {size}")
        factor = 2 ** (layers - 1)
        if self.height % factor or self.width % factor:
            raise ValueError(
                f"image size {self.height}x{self.width} must divide by 2**(layers-1) = {factor} "
                f"for {layers} layers")
        if not self.pixel_max > 0:
            raise ValueError(f"pixel_max must be positive, got {self.pixel_max}")
        if not isinstance(self.coordinate_channels, bool):
            raise ValueError(f"coordinate_channels must be true or false, got {self.coordinate_channels!r}")
        if not isinstance(self.top_dilation, (int, np.integer)) or isinstance(self.top_dilation, bool) \
                or self.top_dilation < 1:
            raise ValueError(f"top_dilation must be a positive integer, got {self.top_dilation!r}")
        if not isinstance(self.action_channels, (int, np.integer)) or isinstance(self.action_channels, bool) \
                or self.action_channels < 0:
            raise ValueError(f"action_channels must be an integer >= 0, got {self.action_channels!r}")

    @property
    def num_layers(self) -> int:
        return len(self.stack_sizes)

    @property
    def coordinate_count(self) -> int:
        """Channels of coordinate maps added to each ConvLSTM input (0 or 2)."""
        return COORDINATE_CHANNELS if self.coordinate_channels else 0

    def dilation(self, layer: int) -> int:
        """Dilation of layer ``layer``'s gate convolutions."""
        return self.top_dilation if layer == self.num_layers - 1 else 1

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists); inverse of :meth:`from_dict`.

        ``action_channels`` appears only when set: an unconditional network's sidecar stays as
        it was before the field existed."""
        data = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
        if not data["action_channels"]:
            del data["action_channels"]
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PredNetConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown PredNetConfig fields: {sorted(unknown)}")
        return cls(**data)


class PredNetState(NamedTuple):
    """Recurrent state after a step: per layer R (ConvLSTM output), C (cell), E (error units)."""

    r: list[Tensor]
    c: list[Tensor]
    e: list[Tensor]


class _TopDown(NamedTuple):
    """The part of a step that depends only on the previous state: new R, C and the prediction."""

    r: list[Tensor]
    c: list[Tensor]
    prediction: Tensor


def _conv(in_channels: int, out_channels: int, kernel: int, dilation: int = 1) -> nn.Conv2d:
    conv = nn.Conv2d(in_channels, out_channels, kernel, padding=dilation * (kernel // 2), dilation=dilation)
    nn.init.xavier_uniform_(conv.weight)  # Keras glorot_uniform
    nn.init.zeros_(conv.bias)
    return conv


class PredNet(nn.Module):
    """PredNet with the reference update; see the module docstring.

    Frames are float tensors ``[B, T, C, H, W]`` in [0, 1] at the configured resolution.
    """

    def __init__(self, config: PredNetConfig):
        super().__init__()
        self.config = config
        stack, r_stack, layers = config.stack_sizes, config.r_stack_sizes, config.num_layers
        # Parameter names (gates.i.0.weight, ahat.0.weight, a.0.weight) are part of the checkpoint format.
        self.gates = nn.ModuleDict()
        for gate in GATES:
            convs = []
            for l in range(layers):
                # Input order: R_l, E_l, upsampled R_{l+1} (not on the top layer), coordinates (if
                # any), action planes (if any).
                in_channels = (r_stack[l] + 2 * stack[l] + (r_stack[l + 1] if l < layers - 1 else 0)
                               + config.coordinate_count + config.action_channels)
                convs.append(_conv(in_channels, r_stack[l], config.r_filter_size, config.dilation(l)))
            self.gates[gate] = nn.ModuleList(convs)
        self.ahat = nn.ModuleList(_conv(r_stack[l], stack[l], config.ahat_filter_size) for l in range(layers))
        self.a = nn.ModuleList(_conv(2 * stack[l], stack[l + 1], config.a_filter_size) for l in range(layers - 1))
        # Constants, not parameters: non-persistent buffers follow the module's device and dtype
        # but stay out of the state_dict, so the checkpoint format is unchanged.
        if config.coordinate_channels:
            for l in range(layers):
                self.register_buffer(f"coordinates_{l}", coordinate_maps(config.height // 2**l, config.width // 2**l),
                                     persistent=False)

    def coordinates(self, layer: int, batch: int) -> Tensor:
        """Layer ``layer``'s coordinate maps for a batch, ``[batch, 2, h, w]``."""
        return getattr(self, f"coordinates_{layer}").unsqueeze(0).expand(batch, -1, -1, -1)

    def check_actions(self, actions: Tensor | None, batch: int) -> None:
        """Raise ValueError unless ``actions`` fits the network: ``[batch, action_channels]`` for an
        action-conditional one, None for any other."""
        n = self.config.action_channels
        if n == 0:
            if actions is not None:
                raise ValueError("this PredNet is not action-conditional (action_channels = 0); pass no actions")
            return
        if actions is None:
            raise ValueError(f"this PredNet is action-conditional: pass actions [batch, {n}] (e.g. one-hot)")
        if tuple(actions.shape) != (batch, n):
            raise ValueError(f"actions must be [{batch}, {n}] (one row per sequence), got {tuple(actions.shape)}")

    def action_planes(self, layer: int, actions: Tensor) -> Tensor:
        """``actions [B, n]`` as constant planes of layer ``layer``'s size, ``[B, n, h, w]``."""
        h, w = self.config.height // 2**layer, self.config.width // 2**layer
        return actions.to(self.ahat[0].weight.dtype)[:, :, None, None].expand(-1, -1, h, w)

    @property
    def num_layers(self) -> int:
        return self.config.num_layers

    def initial_state(self, batch: int, device: torch.device | str = "cpu") -> PredNetState:
        """All-zero state (the state before step 0)."""
        cfg = self.config
        dtype = self.ahat[0].weight.dtype
        r, c, e = [], [], []
        for l in range(cfg.num_layers):
            h, w = cfg.height // 2**l, cfg.width // 2**l
            r.append(torch.zeros(batch, cfg.r_stack_sizes[l], h, w, device=device, dtype=dtype))
            c.append(torch.zeros(batch, cfg.r_stack_sizes[l], h, w, device=device, dtype=dtype))
            e.append(torch.zeros(batch, 2 * cfg.stack_sizes[l], h, w, device=device, dtype=dtype))
        return PredNetState(r, c, e)

    def _top_down(self, state: PredNetState, actions: Tensor | None = None) -> _TopDown:
        """ConvLSTM update from the top layer down, and the frame prediction Ahat_0.

        Depends on the previous state (and the condition ``actions``, if the network has one)
        only, never on this step's frame.
        """
        r_new: list[Tensor] = [None] * self.num_layers  # type: ignore[list-item]
        c_new: list[Tensor] = [None] * self.num_layers  # type: ignore[list-item]
        for l in reversed(range(self.num_layers)):
            parts = [state.r[l], state.e[l]]
            if l < self.num_layers - 1:
                parts.append(F.interpolate(r_new[l + 1], scale_factor=2, mode="nearest"))
            if self.config.coordinate_channels:
                parts.append(self.coordinates(l, state.r[l].shape[0]))
            if actions is not None:
                parts.append(self.action_planes(l, actions))
            inputs = torch.cat(parts, dim=1)
            # The four gate convolutions run as one conv over their stacked weights: the same
            # result as four calls, about 20% faster on a CPU.
            convs = [self.gates[gate][l] for gate in GATES]
            pre = F.conv2d(inputs, torch.cat([conv.weight for conv in convs]),
                           torch.cat([conv.bias for conv in convs]), padding=convs[0].padding,
                           dilation=convs[0].dilation)
            pre_i, pre_f, pre_o, pre_c = pre.chunk(4, dim=1)
            i, f, o = hard_sigmoid(pre_i), hard_sigmoid(pre_f), hard_sigmoid(pre_o)
            c_new[l] = f * state.c[l] + i * torch.tanh(pre_c)
            r_new[l] = o * torch.tanh(c_new[l])
        prediction = torch.clamp(F.relu(self.ahat[0](r_new[0])), max=self.config.pixel_max)
        return _TopDown(r_new, c_new, prediction)

    def _bottom_up(self, frame: Tensor, top_down: _TopDown) -> list[Tensor]:
        """Error units of every layer, from the frame (A_0) and the new R units."""
        errors = []
        target = frame
        for l in range(self.num_layers):
            ahat = top_down.prediction if l == 0 else F.relu(self.ahat[l](top_down.r[l]))
            errors.append(torch.cat([F.relu(ahat - target), F.relu(target - ahat)], dim=1))
            if l < self.num_layers - 1:
                target = F.max_pool2d(F.relu(self.a[l](errors[l])), 2)
        return errors

    def step(self, frame: Tensor, state: PredNetState, actions: Tensor | None = None) -> tuple[Tensor, PredNetState]:
        """One time step: returns the prediction of ``frame`` (made from ``state`` alone) and the new state."""
        top_down = self._top_down(state, actions)
        errors = self._bottom_up(frame, top_down)
        return top_down.prediction, PredNetState(top_down.r, top_down.c, errors)

    def predict_next(self, state: PredNetState, actions: Tensor | None = None) -> Tensor:
        """The prediction the next step will output, i.e. of the next frame, given the state so far."""
        return self._top_down(state, actions).prediction

    def check_frames(self, frames: Tensor) -> None:
        """Raise ValueError unless ``frames`` ends in (C, H, W) of this model and is floating point."""
        cfg = self.config
        expected = (cfg.channels, cfg.height, cfg.width)
        if frames.ndim < 3 or tuple(frames.shape[-3:]) != expected:
            raise ValueError(f"frames of shape {tuple(frames.shape)} do not end in (C, H, W) = {expected}")
        if not frames.is_floating_point():
            raise ValueError(f"frames must be floating point in [0, 1] ({NORMALISATION}), got {frames.dtype}")

    def forward(self, frames: Tensor, extrap_start_time: int | None = None,
                actions: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Run a sequence ``[B, T, C, H, W]`` (an action-conditional network: under the condition
        ``actions [B, action_channels]``, held for the whole sequence).

        Returns ``(predictions [B, T, C, H, W], errors [B, T, L])``: the prediction of frame t from
        frames 0..t-1, and each layer's mean error-unit value at each step. With
        ``extrap_start_time = k``, steps t >= k are fed the previous step's prediction instead of
        frame t (zeros at t = 0), so frames from k on are never read.
        """
        if frames.ndim != 5:
            raise ValueError(f"frames must be [B, T, C, H, W], got shape {tuple(frames.shape)}")
        self.check_frames(frames)
        if extrap_start_time is not None and extrap_start_time < 0:
            raise ValueError(f"extrap_start_time must be >= 0, got {extrap_start_time}")
        batch, steps = frames.shape[:2]
        self.check_actions(actions, batch)
        state = self.initial_state(batch, frames.device)
        previous_prediction = torch.zeros_like(frames[:, 0])
        predictions, errors = [], []
        for t in range(steps):
            extrapolating = extrap_start_time is not None and t >= extrap_start_time
            frame = previous_prediction if extrapolating else frames[:, t]
            prediction, state = self.step(frame, state, actions)
            predictions.append(prediction)
            errors.append(torch.stack([e.mean(dim=(1, 2, 3)) for e in state.e], dim=1))
            previous_prediction = prediction
        return torch.stack(predictions, dim=1), torch.stack(errors, dim=1)


def default_time_loss_weights(steps: int) -> Tensor:
    """Keras recipe: 0 at t = 0 (not a prediction), 1/(nt-1) for t >= 1."""
    if steps < 2:
        raise ValueError(f"the default time weights need at least 2 time steps, got {steps}")
    weights = torch.full((steps,), 1.0 / (steps - 1))
    weights[0] = 0.0
    return weights


def prednet_loss(errors: Tensor, layer_loss_weights: Sequence[float] | Tensor,
                 time_loss_weights: Sequence[float] | Tensor | None = None) -> Tensor:
    """Training loss from ``errors [B, T, L]``: sum over layers and times, weighted, mean over batch."""
    if errors.ndim != 3:
        raise ValueError(f"errors must be [B, T, L], got shape {tuple(errors.shape)}")
    _, steps, layers = errors.shape
    layer_w = torch.as_tensor(layer_loss_weights, dtype=errors.dtype, device=errors.device)
    if time_loss_weights is None:
        time_w = default_time_loss_weights(steps).to(errors.device, errors.dtype)
    else:
        time_w = torch.as_tensor(time_loss_weights, dtype=errors.dtype, device=errors.device)
    if layer_w.shape != (layers,) or time_w.shape != (steps,):
        raise ValueError(
            f"need {layers} layer weights and {steps} time weights, got {tuple(layer_w.shape)} and {tuple(time_w.shape)}")
    per_time = errors @ layer_w  # [B, T]
    return (per_time @ time_w).mean()


CHANGE_THRESHOLD = 0.05  # a pixel "changed" when a channel moved by more than this (of 1) since the last frame


def changed_pixels(frames: Tensor, threshold: float = CHANGE_THRESHOLD) -> Tensor:
    """``frames [B, T, C, H, W]`` -> ``[B, T - 1, 1, H, W]``: 1 where frame t differs from frame t - 1
    by more than ``threshold`` in any channel, grown by one pixel (3 x 3), else 0."""
    change = ((frames[:, 1:] - frames[:, :-1]).abs().amax(dim=2, keepdim=True) > threshold).to(frames.dtype)
    return F.max_pool2d(change.flatten(0, 1), 3, stride=1, padding=1).unflatten(0, change.shape[:2])


def change_weighted_loss(frames: Tensor, predictions: Tensor, time_loss_weights: Sequence[float] | Tensor,
                         change_weight: float) -> Tensor:
    """The L_0 loss with more weight where the scene changes.

    Per step t >= 1 it is the mean of layer 0's error units, ``0.5 * mean |A_t - Ahat_t|``, taken as
    a weighted mean over pixels: weight ``1 + change_weight`` where frame t differs from frame
    t - 1 (:func:`changed_pixels`), 1 elsewhere. With ``change_weight = 0`` it equals
    :func:`prednet_loss` with layer weights (1, 0, ...). Why: the puck is about 1% of the image,
    so the uniform loss is mostly the static grid; where a move is uncertain, drawing no puck at
    all is its optimum (the median under an L1 loss), and the gradient that would decide which
    way the puck goes is faint. Weighting what changed makes that decision dominate early.
    """
    if frames.shape != predictions.shape or frames.ndim != 5:
        raise ValueError(f"frames {tuple(frames.shape)} and predictions {tuple(predictions.shape)} must both be "
                         "[B, T, C, H, W]")
    time_w = torch.as_tensor(time_loss_weights, dtype=frames.dtype, device=frames.device)
    if time_w.shape != (frames.shape[1],):
        raise ValueError(f"need {frames.shape[1]} time weights, got {tuple(time_w.shape)}")
    weights = 1.0 + change_weight * changed_pixels(frames)  # [B, T - 1, 1, H, W]
    error = (predictions[:, 1:] - frames[:, 1:]).abs().mean(dim=2, keepdim=True)
    per_step = 0.5 * (error * weights).sum(dim=(2, 3, 4)) / weights.sum(dim=(2, 3, 4))
    return (per_step @ time_w[1:]).mean()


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


def _weights_version(model: nn.Module) -> tuple:
    """A value that changes whenever a parameter is updated in place (optimiser step,
    ``load_state_dict``), replaced, moved or cast, so caches derived from the weights can tell.
    Writes through ``parameter.data`` bypass the version counter and go unseen."""
    return tuple((p.data_ptr(), p._version, p.device, p.dtype) for p in model.parameters())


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


class StatefulPredictor:
    """Inference wrapper that keeps the recurrent state between calls (eval mode, no grad).

    The prediction of frame t+1 is the output of step t+1, which depends only on the state after
    step t, i.e. on the top-down half of step t+1. So :meth:`observe` finishes step t with the
    given frame (its bottom-up half), then runs the top-down half of step t+1 and keeps it
    pending; the next :meth:`observe` completes that pending step with the real frame. Each frame
    costs exactly one step, and the outputs equal ``PredNet.forward`` over the whole sequence.

    The model's zero-state top-down pass and single-image read-out are cached
    (:class:`SingleImageReadout`) and rebuilt when its weights change.
    """

    def __init__(self, model: PredNet, device: torch.device | str | None = None):
        self.model = model.eval()
        if device is not None:
            self.model.to(device)
        self.device = self.model.ahat[0].weight.device
        self._readout: SingleImageReadout | None = None
        self._readout_version: tuple | None = None
        self.reset()

    def _single_image_readout(self) -> SingleImageReadout:
        """The model's single-image read-out, rebuilt if its weights changed since the last call."""
        version = _weights_version(self.model)
        if version != self._readout_version:
            self._readout, self._readout_version = SingleImageReadout([self.model]), version
        return self._readout

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        cfg = self.model.config
        return (cfg.channels, cfg.height, cfg.width)

    @torch.no_grad()
    def reset(self, batch: int = 1) -> None:
        """Start new trajectories (``batch`` of them); the next frame observed is step 0."""
        self.batch = batch
        self.steps_observed = 0
        zero = self._single_image_readout().zero_top_down  # the top-down half of step 0, whatever the frames
        repeat = lambda x: x.repeat(batch, 1, 1, 1)  # own copies: callers may keep next_prediction
        self._pending = _TopDown([repeat(r) for r in zero.r], [repeat(c) for c in zero.c], repeat(zero.prediction))

    @property
    def next_prediction(self) -> Tensor:
        """Prediction of the next frame to be observed (the blank zero-state one before any frame)."""
        return self._pending.prediction

    def _as_batch(self, frames: Tensor) -> Tensor:
        frames = torch.as_tensor(frames)
        self.model.check_frames(frames)
        if frames.ndim == 3:
            frames = frames.unsqueeze(0)
        if frames.ndim != 4:
            raise ValueError(f"expected [C, H, W] or [N, C, H, W], got shape {tuple(frames.shape)}")
        return frames.to(self.device, self.model.ahat[0].weight.dtype)

    @torch.no_grad()
    def observe(self, frame: Tensor) -> Tensor:
        """Feed the next frame (``[C, H, W]`` or ``[batch, C, H, W]``); return the prediction of the one after.

        The result has the same rank as ``frame``.
        """
        batch = self._as_batch(frame)
        if batch.shape[0] != self.batch:
            raise ValueError(f"predictor was reset for batch {self.batch}, got a frame batch of {batch.shape[0]}")
        errors = self.model._bottom_up(batch, self._pending)
        state = PredNetState(self._pending.r, self._pending.c, errors)
        self._pending = self.model._top_down(state)
        self.steps_observed += 1
        prediction = self._pending.prediction
        return prediction[0] if frame.ndim == 3 else prediction

    @torch.no_grad()
    def predict_single(self, frames: Tensor) -> Tensor:
        """Next-frame prediction from each image alone, ``[N, C, H, W] -> [N, C, H, W]``.

        Feeds each image at step 0 and reads the prediction made at step 1 (the output of step 1
        does not depend on what step 1 is fed). Leaves the recurrent state untouched.
        """
        prediction = self._single_image_readout()(self._as_batch(frames).unsqueeze(1))[:, 0]
        return prediction[0] if frames.ndim == 3 else prediction


def images_to_frames(images: np.ndarray) -> Tensor:
    """RGB uint8 images ``[..., H, W, 3]`` to float frames ``[..., 3, H, W]`` in [0, 1] (rgb/255)."""
    if images.dtype != np.uint8:
        raise ValueError(f"expected uint8 images, got {images.dtype}")
    return torch.from_numpy(np.ascontiguousarray(np.moveaxis(images, -1, -3))).float() / 255.0


# --- checkpoints -------------------------------------------------------------------------------


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, of another format version, or not the expected model."""


def sidecar_path(path: str | os.PathLike) -> Path:
    return Path(path).with_suffix(".json")


def save_checkpoint(path: str | os.PathLike, model: PredNet, metadata: dict | None = None) -> Path:
    """Write ``path`` (safetensors state_dict) and its ``.json`` sidecar, each atomically, sidecar last.

    ``metadata`` (JSON-serialisable: data fingerprint, metrics, ...) is stored under "metadata".
    Returns the sidecar path.
    """
    path = Path(path)
    cfg = model.config
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    weights = safetensors.torch.save(state)
    sidecar = {
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "architecture": cfg.to_dict(),
        "image_size": {"channels": cfg.channels, "height": cfg.height, "width": cfg.width},
        "normalisation": NORMALISATION,
        "weights_file": path.name,
        "weights_bytes": len(weights),
        "weights_sha256": hashlib.sha256(weights).hexdigest(),
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "metadata": dict(metadata or {}),
    }
    # Serialise first so unserialisable metadata fails before anything is written.
    sidecar_text = json.dumps(sidecar, indent=2, sort_keys=True) + "\n"
    write_bytes_atomic(path, weights)  # each file whole or not at all
    # The sidecar goes last and records the weights' checksum: a crash in between leaves a pair
    # that load_checkpoint rejects rather than a silently mismatched one.
    write_bytes_atomic(sidecar_path(path), sidecar_text.encode())
    return sidecar_path(path)


def _architecture_differences(found: PredNetConfig, expected: PredNetConfig) -> list[str]:
    """Fields that decide the network's shape and outputs (not the image size or loss weights)."""
    skip = {"height", "width", "layer_loss_weights"}
    a, b = found.to_dict(), expected.to_dict()
    return [f"{k} {a[k]} != expected {b[k]}" for k in a if k not in skip and a[k] != b[k]]


def read_sidecar(path: str | os.PathLike) -> dict:
    """The checked sidecar of checkpoint ``path`` (format version and fields), without loading weights."""
    path = Path(path)
    side = sidecar_path(path)
    if not side.is_file():
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is missing")
    try:
        sidecar = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is corrupt: {exc}") from exc
    if not isinstance(sidecar, dict):
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is corrupt: not a JSON object")
    version = sidecar.get("format_version")
    if version != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path}: format version {version!r} in {side}, this code reads {CHECKPOINT_FORMAT_VERSION}")
    missing = [k for k in ("architecture", "image_size", "normalisation", "weights_bytes", "weights_sha256")
               if k not in sidecar]
    if missing:
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is corrupt: missing {missing}")
    if sidecar["normalisation"] != NORMALISATION:
        raise CheckpointError(
            f"checkpoint {path}: normalisation {sidecar['normalisation']!r}, this code uses {NORMALISATION!r}")
    return sidecar


def load_checkpoint(path: str | os.PathLike, expect: PredNetConfig | None = None,
                    map_location: torch.device | str = "cpu") -> tuple[PredNet, dict]:
    """Load a checkpoint written by :func:`save_checkpoint`; returns ``(model, sidecar)``.

    Raises :class:`CheckpointError` naming the file and the problem when the sidecar is missing or
    corrupt, its format version differs, the architecture or image size differs from ``expect``,
    or the weights are truncated, corrupt or do not fit the architecture.
    """
    path = Path(path)
    sidecar = read_sidecar(path)
    try:
        config = PredNetConfig.from_dict(sidecar["architecture"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path}: architecture in sidecar is invalid: {exc}") from exc
    image = sidecar["image_size"]
    if image != {"channels": config.channels, "height": config.height, "width": config.width}:
        raise CheckpointError(f"checkpoint {path}: sidecar image size {image} contradicts its architecture")
    if expect is not None:
        if (config.height, config.width) != (expect.height, expect.width):
            raise CheckpointError(
                f"checkpoint {path}: image size {config.height}x{config.width} differs from the expected "
                f"{expect.height}x{expect.width}")
        differences = _architecture_differences(config, expect)
        if differences:
            raise CheckpointError(f"checkpoint {path}: architecture differs: {'; '.join(differences)}")

    try:
        weights = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path}: cannot read the weights file: {exc}") from exc
    if len(weights) != sidecar["weights_bytes"]:
        raise CheckpointError(
            f"checkpoint {path}: weights file is truncated or corrupt: {len(weights)} bytes, "
            f"the sidecar records {sidecar['weights_bytes']}")
    if hashlib.sha256(weights).hexdigest() != sidecar["weights_sha256"]:
        raise CheckpointError(f"checkpoint {path}: weights file is corrupt: its sha256 differs from the sidecar's")
    try:
        state = safetensors.torch.load(weights)
    except (safetensors.SafetensorError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path}: weights file is corrupt (not safetensors): {exc}") from exc
    model = PredNet(config)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"checkpoint {path}: weights do not match the architecture: {exc}") from exc
    return model.to(map_location), sidecar
