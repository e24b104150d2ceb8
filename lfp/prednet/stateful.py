"""The stateful predictor the policy steps (:class:`StatefulPredictor`): one PredNet step per
observed frame, the recurrent state kept between calls.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lfp.prednet.model import PredNet, PredNetState, _TopDown
from lfp.prednet.readout import SingleImageReadout


def _weights_version(model: nn.Module) -> tuple:
    """A value that changes whenever a parameter is updated in place (optimiser step,
    ``load_state_dict``), replaced, moved or cast, so caches derived from the weights can tell.
    Writes through ``parameter.data`` bypass the version counter and go unseen."""
    return tuple((p.data_ptr(), p._version, p.device, p.dtype) for p in model.parameters())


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

