"""A PredNet's architecture and input resolution (:class:`PredNetConfig`).

Stack sizes and image size are configuration. The KITTI recipe used (3, 48, 96, 192) at
128 x 160; the project's CPU default (``lfp train``, ``lfp reproduce``) is (3, 16, 32) at
36 x 60, chosen by measurement on a 2-core CPU:

* 36 x 60 is 4 pixels per grid cell, the puck about 4 x 4 pixels: enough to place it, and the
  size must divide by 2**(layers - 1) = 4.
* A training step's cost grows quickly with the stacks, and six networks must train within the
  reproduction's time budget: (3, 16, 32) leaves room for the recipes' epochs of the paper's
  64 samples, where the larger stacks would leave room for far fewer.
* Three layers (not four) because 36 does not divide by 8; the top layer at 9 x 15 still gives
  the two-step read-out a receptive field of about +-15 pixels (nearly 4 cells).

Filter sizes must be odd, so that 'same' padding is symmetric as in Keras (TensorFlow and
PyTorch pad even kernels differently).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

NORMALISATION = "rgb/255"  # A_0 = RGB uint8 / 255, in [0, 1]
KITTI_STACK_SIZES = (3, 48, 96, 192)  # the reference recipe, for comparison only
COORDINATE_CHANNELS = 2  # x and y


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
    # at 36 x 60, which only the upper layers' receptive fields span (lfp_baxter.lfp.experimental.action_conditional).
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

        ``action_channels`` appears only when set, so an unconditional network's sidecar names
        only the reference fields (and checkpoints without the field read the same)."""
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
