"""Images that do not depend on the room's light: each view mapped into the training room's.

A robot's networks learnt what the grid looks like in one room (or in several, mapped to one).
Another room's light, table or camera exposure changes every pixel the networks see, and they
answer with predictions in the light they learnt (``docs/results/robustness.md``). Every robot
already measures its own room: the background of the empty grid that calibration takes at
start-up (and ``lfp calibrate`` stores) for arm removal. :class:`RoomNormaliser` maps today's
views onto the training room's with it, before any network sees them, and the demonstrations
are mapped the same way (each by the background of the room it was recorded in):

``"flat-field"``
    Per pixel and channel, ``view * reference / background``: what the camera sees is light
    times the surface's reflectance, so dividing by the empty scene removes the light wherever
    it comes from (its level, colour, direction, a second lamp) and the table's own colour and
    texture, and multiplying by the training room's empty scene puts both back as the networks
    learnt them. What lies on the table (the puck, a hand) keeps its contrast to the table.
``"gain-offset"``
    Per channel, the affine map (least squares over the view) that takes today's background to
    the training one: exposure and colour temperature, not a light's direction or a texture.
``"none"``
    The view as the camera gives it (the paper).

A puck that is itself another colour than the training puck is a different matter: the room's
background cannot show it. The training puck's colour is kept beside the room
(``RoomReference.puck_colour``) and :mod:`lfp_baxter.lfp.observation.puck_colour` exchanges today's for it.

The robot keeps its background current as the room's light changes during a run (its
``background()`` is the room as it is now): :class:`FollowedRoom` keeps that source and remakes
its :class:`RoomNormaliser` whenever the background changed, so each view is mapped by the room
as it is then.

Everything happens in the networks' view (``lfp_baxter.lfp.observation.grid_view.GridView``, 36 x 60): there each pixel is
the mean of dozens of camera pixels, so one noisy background frame is a quiet reference.

:class:`RoomReference` is the training room's background view and the method, stored with the
trained models as ``room.npz`` (``lfp train`` writes it; the policy reads it): the per-pixel
median of the training episodes' background views, i.e. the one room of a collection made in
one room.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lfp_baxter.core.atomic_files import write_bytes_atomic
from lfp_baxter.lfp.observation.puck_colour import PuckRecolour

NORMALISATIONS: tuple[str, ...] = ("flat-field", "gain-offset", "none")
DEFAULT_NORMALISATION = "flat-field"
ROOM_FILE = "room.npz"
# A background darker than this (of 1) is too dark to divide by: its pixels are scaled as if it
# were this bright, and no gain exceeds MAX_GAIN, so a black spot cannot blow up the noise.
_DARKEST = 0.02
MAX_GAIN = 8.0


class RoomError(ValueError):
    """A room reference or background that cannot be used; says which and why."""


def check_normalisation(method: str) -> str:
    if method not in NORMALISATIONS:
        raise RoomError(f"unknown normalisation {method!r}; expected one of {', '.join(NORMALISATIONS)}")
    return method


def _check_view(name: str, view: np.ndarray, shape: tuple[int, ...] | None = None) -> np.ndarray:
    view = np.asarray(view, dtype=np.float32)
    if view.ndim != 3 or view.shape[0] != 3 or not np.all(np.isfinite(view)):
        raise RoomError(f"{name} must be a finite (3, H, W) view, got shape {view.shape}")
    if shape is not None and view.shape != tuple(shape):
        raise RoomError(f"{name} is {'x'.join(map(str, view.shape))}, expected {'x'.join(map(str, shape))}")
    return view


@dataclass(frozen=True)
class RoomReference:
    """The training room: its empty grid's view (3, H, W) in [0, 1], the normalisation the
    networks were trained with and, where measured, the training puck's colour (3,) in that
    room's light (:mod:`lfp_baxter.lfp.observation.puck_colour`; None for models trained before it)."""

    method: str
    background: np.ndarray
    puck_colour: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_normalisation(self.method)
        object.__setattr__(self, "background", _check_view("the reference background", self.background))
        if self.puck_colour is not None:
            colour = np.asarray(self.puck_colour, dtype=np.float32)
            if colour.shape != (3,) or not np.all(np.isfinite(colour)):
                raise RoomError(f"the training puck colour must be 3 finite values, got {self.puck_colour!r}")
            object.__setattr__(self, "puck_colour", colour)

    @classmethod
    def from_backgrounds(cls, method: str, backgrounds: Sequence[np.ndarray]) -> RoomReference:
        """The per-pixel median of the training episodes' background views."""
        if not len(backgrounds):
            raise RoomError("a room reference needs at least one background view")
        return cls(method, np.median(np.stack([_check_view("a background", b) for b in backgrounds]), axis=0))

    def normaliser(self, background: np.ndarray, method: str | None = None) -> RoomNormaliser:
        """The map of views from the room whose empty-grid view is ``background`` into this one."""
        return RoomNormaliser(check_normalisation(method or self.method), self.background, background,
                              self.puck_colour)

    def save(self, folder: str | os.PathLike) -> Path:
        """``folder/room.npz``, written atomically."""
        buffer = io.BytesIO()
        arrays = {} if self.puck_colour is None else {"puck_colour": self.puck_colour}
        np.savez(buffer, method=np.array(self.method), background=self.background, **arrays)
        Path(folder).mkdir(parents=True, exist_ok=True)
        return write_bytes_atomic(Path(folder) / ROOM_FILE, buffer.getvalue())

    @classmethod
    def load(cls, folder: str | os.PathLike) -> RoomReference | None:
        """The reference stored in ``folder`` (None if it has none: models trained before it)."""
        path = Path(folder) / ROOM_FILE
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(str(data["method"]), data["background"],
                           data["puck_colour"] if "puck_colour" in data.files else None)
        except (OSError, ValueError, KeyError) as error:
            raise RoomError(f"{path}: not a room reference ({error})") from None


def room_method(models: str | os.PathLike) -> str:
    """The normalisation that models' policy uses by default: their room's, else "none"."""
    reference = RoomReference.load(models)
    return reference.method if reference is not None else "none"


class RoomNormaliser:
    """Maps a view (3, H, W) from today's room into the reference room: ``view * gain + offset``,
    clipped to [0, 1], with ``gain`` and ``offset`` (3, H, W) fixed by the two backgrounds.
    ``puck_colour``: the training puck's (3,), for :meth:`puck_recolour`."""

    def __init__(self, method: str, reference: np.ndarray, background: np.ndarray,
                 puck_colour: np.ndarray | None = None) -> None:
        self.method = check_normalisation(method)
        reference = _check_view("the reference background", reference)
        self.reference, self.puck_colour = reference, puck_colour
        background = _check_view("today's background", background, reference.shape)
        if method == "none":
            gain, offset = np.ones_like(reference), np.zeros_like(reference)
        elif method == "flat-field":
            gain = np.minimum(reference / np.maximum(background, _DARKEST), MAX_GAIN)
            offset = np.zeros_like(reference)
        else:  # gain-offset: per channel, least squares of reference ~ g * background + o
            gain, offset = np.empty_like(reference), np.empty_like(reference)
            for c in range(3):
                x, y = background[c].ravel(), reference[c].ravel()
                spread = x.var()
                g = float(np.clip(((x - x.mean()) * (y - y.mean())).mean() / spread, 0.0, MAX_GAIN)) \
                    if spread > 1e-8 else 1.0
                gain[c], offset[c] = g, float(y.mean() - g * x.mean())
        self.gain, self.offset = gain.astype(np.float32), offset.astype(np.float32)
        self.identity = bool(np.all(self.gain == 1.0) and np.all(self.offset == 0.0))

    def __call__(self, view: np.ndarray) -> np.ndarray:
        """One view (3, H, W) or many (N, 3, H, W), float32 in [0, 1]."""
        view = np.asarray(view, dtype=np.float32)
        if view.shape[-3:] != self.gain.shape:
            raise RoomError(f"a {'x'.join(map(str, view.shape[-3:]))} view for a normaliser of "
                            f"{'x'.join(map(str, self.gain.shape))} views")
        if self.identity:
            return view
        return np.clip(view * self.gain + self.offset, 0.0, 1.0).astype(np.float32)

    def puck_recolour(self) -> PuckRecolour | None:
        """A fresh :class:`lfp_baxter.lfp.observation.puck_colour.PuckRecolour` into the training puck's colour; None
        without one (models trained before it was measured, or no normalisation at all)."""
        if self.puck_colour is None or self.method == "none":
            return None
        return PuckRecolour(self.reference, self.puck_colour)

    def describe(self) -> dict:
        """What it does, for a run's records: the method and the spread of its gains."""
        return {"method": self.method, "gain_mean": float(self.gain.mean()),
                "gain_min": float(self.gain.min()), "gain_max": float(self.gain.max()),
                "offset_mean": float(self.offset.mean())}


class FollowedRoom:
    """A :class:`RoomNormaliser` into ``reference`` that follows today's room: before each view it
    asks ``background`` (a callable, e.g. a robot's ``background``: the empty scene as it is now,
    the camera's full image) and, where that changed, remakes the map from ``to_view`` of it (the
    networks' view of a camera image). While the background stays the same array, nothing is
    remade nor compared."""

    def __init__(self, reference: RoomReference, background: Callable[[], np.ndarray],
                 to_view: Callable[[np.ndarray], np.ndarray], method: str | None = None) -> None:
        self.reference = reference
        self.method = check_normalisation(method or reference.method)
        self._source, self._to_view = background, to_view
        self._seen: np.ndarray | None = None  # the background the map was made from
        self._current: RoomNormaliser | None = None
        self.remade = -1  # times the map was remade for a changed background
        self.follow()

    def follow(self) -> RoomNormaliser:
        """The map for the room as it is now."""
        background = self._source()
        if self._seen is not None and (background is self._seen or np.array_equal(background, self._seen)):
            self._seen = background
            return self._current
        self._current = self.reference.normaliser(self._to_view(background), self.method)
        self._seen, self.remade = background, self.remade + 1
        return self._current

    @property
    def gain(self) -> np.ndarray:
        return self._current.gain

    @property
    def offset(self) -> np.ndarray:
        return self._current.offset

    @property
    def identity(self) -> bool:
        return self._current.identity

    @property
    def puck_colour(self) -> np.ndarray | None:
        return self.reference.puck_colour

    def __call__(self, view: np.ndarray) -> np.ndarray:
        """One view (3, H, W) or many (N, 3, H, W), mapped by the room as it is now."""
        return self.follow()(view)

    def puck_recolour(self) -> PuckRecolour | None:
        return self._current.puck_recolour()

    def describe(self) -> dict:
        return {**self._current.describe(), "followed": True, "remade": self.remade}
