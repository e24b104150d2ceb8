"""How Algorithm 1 compares each action's prediction Q(a) with the expert's P: score(a) from
P ``[C, H, W]``, Q ``[4, C, H, W]`` and the current state s_t ``[C, H, W]``; the lowest wins.

* ``"mse"`` - the paper's MSE(P, Q(a)).
* ``"mse-minus-change"`` - less how little Q(a) changes the current state (plain MSE between two
  imperfect predictions favours the most copy-like one): ``lfp``'s default.
* ``"mse-minus-local-change"`` - the same with the change measured on high-passed images, so a
  predictor that merely shifts the whole image's brightness gains nothing. Every decision and the
  reproduction's prediction check report its scores; choosing by it is an experiment's
  (:mod:`lfp_baxter.lfp.experimental.options`).

Importing this module loads no torch (the command line reads :data:`METRICS`' names to build its
parsers); the functions take torch tensors.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch
    from torch import Tensor

__all__ = ["DEFAULT_METRIC", "HIGH_PASS_PX", "METRICS", "PAPER_METRIC", "Metric", "high_pass", "mse_minus_change_score",
           "mse_minus_local_change_score", "mse_score", "score_every_metric"]

Metric = Callable[["Tensor", "Tensor", "Tensor"], "Tensor"]


def _mse_to(reference: Tensor, predictions: Tensor) -> Tensor:
    return ((predictions - reference.unsqueeze(0)) ** 2).mean(dim=(1, 2, 3))


def mse_score(expert: Tensor, actions: Tensor, state: Tensor) -> Tensor:
    """The paper: MSE(P, Q(a))."""
    return _mse_to(expert, actions)


def mse_minus_change_score(expert: Tensor, actions: Tensor, state: Tensor) -> Tensor:
    """MSE(P, Q(a)) - MSE(Q(a), s_t): a prediction that barely changes the state gains nothing."""
    return _mse_to(expert, actions) - _mse_to(state, actions)


#: The high-pass's box: 9 px is about two cells of the 36 x 60 view, wide enough to keep a puck's
#: move whole and narrow enough that a change of the whole image's light is taken away.
HIGH_PASS_PX = 9


@functools.lru_cache(maxsize=16)
def _box_means(height: int, width: int, size: int, dtype: torch.dtype, device: torch.device) -> tuple[Tensor, Tensor]:
    """The ``size``-pixel box mean along each axis as a matrix (rows: the mean's taps, clipped at
    the border and divided by what remains): ``rows @ x @ columns`` is the ``size`` x ``size``
    box mean of x without the padding, as ``avg_pool2d(..., count_include_pad=False)`` takes it."""
    import torch

    def mean(n: int) -> Tensor:
        index = torch.arange(n)
        band = ((index[:, None] - index[None, :]).abs() <= size // 2).to(dtype)
        return (band / band.sum(1, keepdim=True)).to(device)

    return mean(height), mean(width).T.contiguous()


def high_pass(images: Tensor, size: int = HIGH_PASS_PX) -> Tensor:
    """``images`` less their local mean over ``size`` x ``size`` pixels (``[..., C, H, W]``)."""
    rows, columns = _box_means(images.shape[-2], images.shape[-1], size, images.dtype, images.device)
    return images - rows @ images @ columns


def mse_minus_local_change_score(expert: Tensor, actions: Tensor, state: Tensor) -> Tensor:
    """MSE(P, Q(a)) - MSE(hp Q(a), hp s_t): the change term on high-passed images, so a prediction
    that only shifts the whole image's brightness (a predictor falling back to its training light
    or table) gains nothing from it; a puck that moves changes the image locally and still does."""
    return _mse_to(expert, actions) - _mse_to(high_pass(state), high_pass(actions))


METRICS: dict[str, Metric] = {"mse": mse_score, "mse-minus-change": mse_minus_change_score,
                              "mse-minus-local-change": mse_minus_local_change_score}
PAPER_METRIC = "mse"
DEFAULT_METRIC = "mse-minus-change"


def score_every_metric(expert: Tensor, actions: Tensor, state: Tensor) -> dict[str, Tensor]:
    """Every :data:`METRICS` entry's scores, as each metric gives them, computed together: the
    shared MSE(P, Q(a)) once, and the high pass (linear) of Q(a) - s_t rather than of each."""
    to_state = actions - state.unsqueeze(0)
    mse = ((actions - expert.unsqueeze(0)) ** 2).mean(dim=(1, 2, 3))
    fused = {"mse": mse, "mse-minus-change": mse - (to_state**2).mean(dim=(1, 2, 3)),
             "mse-minus-local-change": mse - (high_pass(to_state) ** 2).mean(dim=(1, 2, 3))}
    return {name: fused[name] if name in fused else metric(expert, actions, state) for name, metric in METRICS.items()}
