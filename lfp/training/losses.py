"""The losses a predictor trains on: the reference's (:func:`prednet_loss`, from the per-layer
errors ``PredNet.forward`` returns) and one that weighs the pixels that change
(:func:`change_weighted_loss`)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["CHANGE_THRESHOLD", "change_weighted_loss", "changed_pixels", "default_time_loss_weights", "prednet_loss"]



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


