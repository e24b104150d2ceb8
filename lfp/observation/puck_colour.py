"""A puck of another shade shown to the networks in the training puck's colour.

The networks learnt one puck: near-black on the table. Room normalisation (:mod:`lfp_baxter.lfp.observation.room_light`)
maps the light and the table into the training room's, but a puck that is itself another
colour keeps its own contrast: a mid-grey puck differs from the table by much less than the
training puck does, the predictions of P and of every Q(a) barely move it, the scores come
close to each other, and the choice falls to whichever prediction blurs least
(docs/results/robustness.md, "scenes no suite names").

The robot measures its own puck, as it measures its room: in the first view of a trajectory,
in the cell the camera saw it in, the pixel that is most puck is the puck's colour
(:func:`puck_colour_at`: in the 60 x 36 view a cell is 4 x 4 pixels and the puck 3.6 across,
so some pixel lies wholly inside it). Every view is then a mix, pixel by pixel, of the empty
grid and the puck: ``view = (1 - a) * reference + a * puck + rest``. With ``a`` the share of the
puck in the pixel (the projection of ``reference - view`` on ``reference - puck``, 0..1), the
view becomes ``view + a * (training puck - today's puck)``: the puck's colour is exchanged,
edges keep their share, and what is not the puck (``rest``: noise, a distractor) stays.
Only the puck's neighbourhood (the seen cell and one cell around it) is touched.

A puck within ``COLOUR_TOLERANCE`` of the training colour in every channel is left as it is:
those are pucks the networks hold unchanged (docs/results/robustness.md), and exchanging the colour
of a puck that is nearly right would only add the measurement's noise.
"""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.grid import GRID, Cell
from lfp_baxter.lfp.observation.grid_view import cell_box

COLOUR_TOLERANCE = 0.15  # of 1, per channel, in the training room's light
_LEAST_CONTRAST = 1e-3  # |reference - puck|^2 below this: the puck is the table's colour there


def puck_shares(view: np.ndarray, reference: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """Per pixel, the share of a puck of ``colour`` (3,) that explains how ``view`` differs from
    the empty grid ``reference`` (both (3, h, w)): the projection of ``reference - view`` on
    ``reference - colour``, unclipped (0 where the puck is the table's colour)."""
    towards_puck = reference - colour[:, None, None]
    norm = (towards_puck ** 2).sum(axis=0)
    share = ((reference - view) * towards_puck).sum(axis=0) / np.maximum(norm, _LEAST_CONTRAST)
    return np.where(norm < _LEAST_CONTRAST, 0.0, share)


def puck_colour_at(view: np.ndarray, reference: np.ndarray, cell: Cell) -> np.ndarray:
    """The puck's colour (3,) in ``view`` (3, H, W), inside ``cell`` (a puck placed in a cell lies
    wholly inside it: 3.6 of its 4 pixels across; what stands in the next cell is not looked at).

    A pixel the puck covers wholly has the puck's colour, whatever lies under it; one it covers
    in part lies between the puck's colour and the empty grid's there. The pixel that differs
    most from the empty grid is the first guess (over a white line a part-covered pixel can
    differ more than a covered one over the table); while some pixel is more puck than the
    guess (a share above 1 against it), that pixel is the next guess."""
    rows, columns = cell_box(cell, view.shape[1], view.shape[2], margin=0)
    patch, empty = view[:, rows, columns], reference[:, rows, columns]
    distance = ((patch - empty) ** 2).sum(axis=0)
    index = np.unravel_index(int(np.argmax(distance)), distance.shape)
    for _ in range(8):  # each guess is further along than the last; a few suffice
        shares = puck_shares(patch, empty, patch[:, index[0], index[1]])
        better = np.unravel_index(int(np.argmax(shares)), shares.shape)
        if shares[better] <= 1.0 + 1e-3 or better == index:
            break
        index = better
    return patch[:, index[0], index[1]].astype(np.float32)


class PuckRecolour:
    """Exchanges today's puck colour for the training one in views (3, H, W) already in the
    training room's light (``reference``: that room's empty grid)."""

    def __init__(self, reference: np.ndarray, training_colour: np.ndarray,
                 tolerance: float = COLOUR_TOLERANCE) -> None:
        self.reference = np.asarray(reference, dtype=np.float32)
        self.training_colour = np.asarray(training_colour, dtype=np.float32).reshape(3)
        if self.reference.ndim != 3 or self.reference.shape[0] != 3:
            raise ValueError(f"the reference must be a (3, H, W) view, got shape {self.reference.shape}")
        if not np.all(np.isfinite(self.training_colour)):
            raise ValueError(f"the training puck colour must be finite, got {self.training_colour}")
        self.tolerance = float(tolerance)
        self.colour: np.ndarray | None = None  # today's puck, once measured

    def reset(self) -> None:
        """Forget today's puck: the next view measures it again."""
        self.colour = None

    @property
    def active(self) -> bool:
        """Whether views are changed: today's puck measured and beyond the tolerance."""
        return self.colour is not None and bool(np.abs(self.colour - self.training_colour).max() > self.tolerance)

    def __call__(self, view: np.ndarray, cell: Cell) -> np.ndarray:
        """``view`` with the puck near ``cell`` in the training colour (the first call after
        :meth:`reset` measures the puck there); the same array where nothing is to be done."""
        if self.colour is None:
            self.colour = puck_colour_at(view, self.reference, cell)
        if not self.active:
            return view
        rows, columns = cell_box(cell, view.shape[1], view.shape[2],
                                 margin=int(np.ceil(view.shape[1] / GRID.rows)))
        share = np.clip(puck_shares(view[:, rows, columns], self.reference[:, rows, columns], self.colour), 0.0, 1.0)
        out = view.copy()
        out[:, rows, columns] = np.clip(view[:, rows, columns]
                                        + share * (self.training_colour - self.colour)[:, None, None], 0.0, 1.0)
        return out.astype(np.float32)

    def describe(self) -> dict:
        return {"training_colour": [round(float(v), 4) for v in self.training_colour],
                "colour": None if self.colour is None else [round(float(v), 4) for v in self.colour],
                "tolerance": self.tolerance, "active": self.active}
