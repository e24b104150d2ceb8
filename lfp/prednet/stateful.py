"""The stateful predictor the policy steps (:class:`StatefulPredictor`): one PredNet step per
observed frame, the recurrent state kept between calls.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lfp_baxter.lfp.prednet.kernels import ConvBank, error_units, gate_layout, lstm_update, max_pool_2x2
from lfp_baxter.lfp.prednet.model import PredNet
from lfp_baxter.lfp.prednet.readout import SingleImageReadout, gate_constant, gate_input_weights


class _Parameters:
    """Where a module's parameters live, read back cheaply: :meth:`version` changes whenever a
    parameter is updated in place (optimiser step, ``load_state_dict``), replaced, moved or cast,
    so caches derived from the weights can tell. Writes through ``parameter.data`` bypass the
    version counter and go unseen."""

    def __init__(self, module: nn.Module):
        self._slots = [(owner, name) for owner in module.modules() for name in owner._parameters]

    def version(self) -> tuple:
        found = (owner._parameters[name] for owner, name in self._slots)
        return tuple((p.data_ptr(), p._version, p.device, p.dtype) for p in found if p is not None)


class _Pending(NamedTuple):
    """The top-down half of the next step, and what the step after it needs of its R units.

    ``r``, ``c``: per layer; ``prediction``: of the next frame; ``ahat``: per layer, Ahat_l (layer
    0: None, the prediction serves); ``gate_share``: per layer, the share of the next gates'
    pre-activations that comes from these R units."""

    r: list[Tensor]
    c: list[Tensor]
    prediction: Tensor
    ahat: list[Tensor | None]
    gate_share: list[Tensor]


class _SequenceStep:
    """One PredNet step built from a model's weights (copied): the same result as
    :meth:`PredNet.step`, in fewer and faster operators.

    The gates' convolution of ``concat(R_l, E_l, upsampled R_{l+1}, constant maps)`` is split by
    input, each share convolved as soon as its input exists: E_l's in one call with A_{l+1}'s
    (``a_l``), R_l's in one call with Ahat_l's, the upsampled R_{l+1}'s in sub-pixel form at
    R_{l+1}'s resolution; the constant maps' share (with the bias) is computed once. So a step
    convolves each input once, and R_l's shares wait in the pending state for the next frame.
    """

    def __init__(self, model: PredNet):
        config = model.config
        self.config = config
        layers = config.num_layers
        dtype = model.ahat[0].weight.dtype
        self._gate_constant = [gate_constant(model, l, None, None, dtype).contiguous(
            memory_format=gate_layout(config.r_stack_sizes[l])) for l in range(layers)]
        taps = [gate_input_weights(model, l) for l in range(layers)]
        self._error_convs, self._r_convs, self._up_convs = [], [], []
        for l in range(layers):
            r_rows = config.r_stack_sizes[l]
            size = (1, 2 * config.stack_sizes[l], config.height // 2**l, config.width // 2**l)
            parts = [(taps[l][1], None, config.dilation(l))]
            if l < layers - 1:
                parts.insert(0, (model.a[l].weight, model.a[l].bias, 1))
            self._error_convs.append(ConvBank(parts, 1, size))
            parts = [(model.ahat[l].weight, model.ahat[l].bias, 1), (taps[l][0], None, config.dilation(l))]
            self._r_convs.append(ConvBank(parts, 1, (1, r_rows, size[2], size[3])))
            # In a call of its own: a pixel shuffle of a channel slice is slow.
            self._up_convs.append(ConvBank([(taps[l - 1][2], None, 1)], 1, (1, r_rows, size[2], size[3])) if l else None)

    def derive(self, r: Tensor, l: int) -> list[Tensor]:
        """The convolutions of layer l's new R units that the next step needs: Ahat_l (raw) and the
        next gates' share."""
        return self._r_convs[l](r)

    def pending(self, r: list[Tensor], c: list[Tensor], prediction: Tensor) -> _Pending:
        """The pending state of R, C and a prediction, with what the next step needs of R."""
        ahat, shares = [None], []
        for l, layer_r in enumerate(r):
            derived = self.derive(layer_r, l)
            shares.append(derived[1])
            if l > 0:
                ahat.append(derived[0].relu().contiguous())
        return _Pending(r, c, prediction, ahat, shares)

    def __call__(self, frame: Tensor, pending: _Pending) -> _Pending:
        """Finish the pending step with ``frame [B, C, H, W]`` (its bottom-up half) and run the
        top-down half of the next."""
        layers = self.config.num_layers
        error_shares, target = [], frame
        for l in range(layers):
            outputs = self._error_convs[l](error_units(pending.prediction if l == 0 else pending.ahat[l], target))
            error_shares.append(outputs[-1])
            if l < layers - 1:
                target = max_pool_2x2(outputs[0]).relu_().contiguous()
        r, c, ahat, shares = [None] * layers, [None] * layers, [None] * layers, [None] * layers
        up = None
        for l in reversed(range(layers)):
            pre = (error_shares[l] + pending.gate_share[l]).add_(self._gate_constant[l])
            if up is not None:
                pre.add_(F.pixel_shuffle(up, 2))
            pre = pre.contiguous(memory_format=gate_layout(self.config.r_stack_sizes[l]))
            new_r, new_c = lstm_update(pre.unflatten(1, (1, 4, -1)), pending.c[l].unsqueeze(1))
            r[l], c[l] = new_r.flatten(1, 2), new_c.flatten(1, 2)
            derived = self.derive(r[l], l)
            shares[l] = derived[1]
            if l > 0:
                ahat[l], up = derived[0].relu().contiguous(), self._up_convs[l](r[l])[0]
        prediction = derived[0].clamp(0.0, self.config.pixel_max).contiguous()  # relu, then at most pixel_max
        return _Pending(r, c, prediction, ahat, shares)


class StatefulPredictor:
    """Inference wrapper that keeps the recurrent state between calls (eval mode, no grad).

    The prediction of frame t+1 is the output of step t+1, which depends only on the state after
    step t, i.e. on the top-down half of step t+1. So :meth:`observe` finishes step t with the
    given frame (its bottom-up half), then runs the top-down half of step t+1 and keeps it
    pending; the next :meth:`observe` completes that pending step with the real frame. Each frame
    costs exactly one step, and the outputs equal ``PredNet.forward`` over the whole sequence.

    The steps run a :class:`_SequenceStep` and the single-image predictions a
    :class:`SingleImageReadout`, both built from the model's weights and rebuilt when they change
    (a change in mid-trajectory takes effect from the next frame, as in ``PredNet.forward``).
    """

    def __init__(self, model: PredNet, device: torch.device | str | None = None):
        self.model = model.eval()
        if device is not None:
            self.model.to(device)
        self.device = self.model.ahat[0].weight.device
        self._parameters = _Parameters(self.model)
        self._version: tuple | None = None
        self.reset()

    def _built(self) -> tuple[_SequenceStep, SingleImageReadout]:
        """The step and the read-out of the model's current weights."""
        version = self._parameters.version()
        if version != self._version:
            with torch.no_grad():
                self._step, self._readout = _SequenceStep(self.model), SingleImageReadout([self.model])
            self._version = version
            pending = getattr(self, "_pending", None)
            if pending is not None:  # what the next step needs of R, from the new weights
                like = self.model.ahat[0].weight
                self._pending = self._step.pending(*([x.to(like) for x in xs] for xs in (pending.r, pending.c)),
                                                   pending.prediction.to(like))
        return self._step, self._readout

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        cfg = self.model.config
        return (cfg.channels, cfg.height, cfg.width)

    @torch.no_grad()
    def reset(self, batch: int = 1) -> None:
        """Start new trajectories (``batch`` of them); the next frame observed is step 0."""
        self.batch = batch
        self.steps_observed = 0
        self._pending = None
        step, readout = self._built()
        zero = readout.zero_top_down  # the top-down half of step 0, whatever the frames
        repeat = lambda x: x.repeat(batch, 1, 1, 1)  # own copies: callers may keep next_prediction
        self._pending = step.pending([repeat(r) for r in zero.r], [repeat(c) for c in zero.c], repeat(zero.prediction))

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
        step, _ = self._built()
        self._pending = step(batch.contiguous(), self._pending)
        self.steps_observed += 1
        prediction = self._pending.prediction
        return prediction[0] if frame.ndim == 3 else prediction

    @torch.no_grad()
    def predict_single(self, frames: Tensor) -> Tensor:
        """Next-frame prediction from each image alone, ``[N, C, H, W] -> [N, C, H, W]``.

        Feeds each image at step 0 and reads the prediction made at step 1 (the output of step 1
        does not depend on what step 1 is fed). Leaves the recurrent state untouched.
        """
        prediction = self._built()[1](self._as_batch(frames).unsqueeze(1))[:, 0]
        return prediction[0] if frames.ndim == 3 else prediction
