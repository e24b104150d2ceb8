"""PredNet (Lotter, Kreiman & Cox 2016) in PyTorch, following the authors' Keras code: the
network and its training-time forward pass.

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
  a single image therefore takes two steps (:meth:`lfp_baxter.lfp.prednet.StatefulPredictor.predict_single`).
* The "error" output is the per-layer mean of the error units at each step; the training loss
  (:func:`lfp_baxter.lfp.training.predictor.prednet_loss`) weights it by layer (default "L_0": (1, 0, ..., 0)) and by
  time (1/(nt-1) for t >= 1, 0 at t = 0), averaged over the batch, as ``kitti_train.py`` does.
* Extrapolation (``extrap_start_time = k``): from step k on, the prediction output at the
  previous step is fed in place of the real frame (zeros before any step), exactly as the Keras
  layer does; see coxlab/prednet issue #30 for the authors' reading of this.
* Convolution weights are Glorot-uniform, biases zero (Keras' defaults).

One deliberate difference, which does not change the computation: the A convolution takes
``2 * stack_sizes[l]`` input channels (the actual size of E_l); the Keras ``build`` sized it
from ``R_stack_sizes``, which only agrees when both stacks are equal.

This forward pass is what training runs; inference (:mod:`lfp_baxter.lfp.prednet.readout`,
:mod:`lfp_baxter.lfp.prednet.stateful`) runs faster restructurings of it built from its weights.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lfp_baxter.lfp.prednet.config import NORMALISATION, PredNetConfig

GATES = ("i", "f", "o", "c")


def coordinate_maps(height: int, width: int, dtype: torch.dtype = torch.float32) -> Tensor:
    """``[2, height, width]``: x from -1 (left) to 1 (right), y from -1 (top) to 1 (bottom),
    at pixel centres."""
    ys = torch.linspace(-1.0, 1.0, height, dtype=dtype) if height > 1 else torch.zeros(1, dtype=dtype)
    xs = torch.linspace(-1.0, 1.0, width, dtype=dtype) if width > 1 else torch.zeros(1, dtype=dtype)
    return torch.stack([xs.expand(height, width), ys[:, None].expand(height, width)])


def hard_sigmoid(x: Tensor) -> Tensor:
    """Keras' hard_sigmoid, clip(0.2 x + 0.5, 0, 1); PyTorch's hardsigmoid has slope 1/6."""
    return torch.clamp(0.2 * x + 0.5, 0.0, 1.0)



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


def images_to_frames(images: np.ndarray) -> Tensor:
    """RGB uint8 images ``[..., H, W, 3]`` to float frames ``[..., 3, H, W]`` in [0, 1] (rgb/255)."""
    if images.dtype != np.uint8:
        raise ValueError(f"expected uint8 images, got {images.dtype}")
    return torch.from_numpy(np.ascontiguousarray(np.moveaxis(images, -1, -3))).float() / 255.0
