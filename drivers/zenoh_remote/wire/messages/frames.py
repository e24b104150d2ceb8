"""Images and the simulation's scene: ``frame_request`` / ``frame`` (the camera's latest),
``empty_scene_request`` / ``empty_scene`` and ``reset_puck`` (simulation bridges only) (§5).

An image body is row-major H x W x 3 rgb8 bytes, top row first; an empty scene's body holds its
two images one after the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lfp_baxter.core.grid import Cell
from lfp_baxter.core.types import EmptyScene
from lfp_baxter.drivers.zenoh_remote.wire import fields as f
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError, json_type, show
from lfp_baxter.drivers.zenoh_remote.wire.messages.codec import build, decode_one_of, decoder, encode, require
from lfp_baxter.drivers.zenoh_remote.wire.messages.commands import Reply

MAX_IMAGE_SIDE = 4096
MAX_CELL_COORDINATE = 10_000
MAX_ARM_JOINTS = 16  # as a trajectory's
ENCODINGS = ("rgb8",)


@dataclass(frozen=True)
class FrameRequest:
    """Query for the latest camera frame (no fields)."""


@dataclass(frozen=True)
class EmptySceneRequest:
    """Query for an empty-scene capture (no fields; simulation bridges)."""


class Frame(NamedTuple):
    """A camera frame: H x W x 3 uint8 RGB image and its capture stamp (bridge clock, s)."""

    image: np.ndarray
    stamp: float


def _parse_frame_request(h: dict, body: bytes) -> FrameRequest:
    f.check_fields("frame_request", h, ())
    return FrameRequest()


def _parse_empty_scene_request(h: dict, body: bytes) -> EmptySceneRequest:
    f.check_fields("empty_scene_request", h, ())
    return EmptySceneRequest()


def _image_header(kind: str, h: dict, body: bytes, images: int) -> tuple[float, list[np.ndarray]]:
    f.check_fields(kind, h, ("stamp", "height", "width", "encoding"))
    stamp = f.stamp(f"{kind}.stamp", h["stamp"])
    height = f.integer(f"{kind}.height", h["height"], 1, MAX_IMAGE_SIDE)
    width = f.integer(f"{kind}.width", h["width"], 1, MAX_IMAGE_SIDE)
    f.choice(f"{kind}.encoding", h["encoding"], ENCODINGS)
    size = height * width * 3
    if len(body) != images * size:
        what = "a" if images == 1 else f"{images}"
        raise ProtocolError(
            f"{kind} body is {len(body)} bytes; {what} {height} x {width} rgb8 image"
            f"{'s' if images > 1 else ''} take{'s' if images == 1 else ''} {images * size}"
        )
    pixels = np.frombuffer(body, dtype=np.uint8)
    return stamp, [pixels[i * size:(i + 1) * size].reshape(height, width, 3).copy() for i in range(images)]


def _parse_frame(h: dict, body: bytes) -> Frame:
    stamp, (image,) = _image_header("frame", h, body, 1)
    return Frame(image=image, stamp=stamp)


def _parse_empty_scene(h: dict, body: bytes) -> EmptyScene:
    stamp, (grid_image, background) = _image_header("empty_scene", h, body, 2)
    return build(EmptyScene, grid_image=grid_image, background=background, stamp=stamp)


class ResetPuck(NamedTuple):
    """sim/reset_puck: the puck into ``cell``, the arm set at ``arm_position`` (None: left as it is)."""

    cell: Cell
    arm_position: np.ndarray | None


def _parse_reset_puck(h: dict, body: bytes) -> ResetPuck:
    f.check_fields("reset_puck", h, ("cell", "arm_position"))
    cell = h["cell"]
    if not isinstance(cell, list) or len(cell) != 2:
        raise ProtocolError(f"reset_puck.cell must be an array [x, y], got {json_type(cell)} {show(cell)}")
    x, y = (f.integer(f"reset_puck.cell[{i}]", v, -MAX_CELL_COORDINATE, MAX_CELL_COORDINATE)
            for i, v in enumerate(cell))
    arm = h["arm_position"]
    if arm is not None:
        if not isinstance(arm, list) or not 1 <= len(arm) <= MAX_ARM_JOINTS:
            raise ProtocolError(f"reset_puck.arm_position must be null or an array of 1 to {MAX_ARM_JOINTS} "
                                f"numbers, got {json_type(arm)} {show(arm)}")
        arm = np.array([f.number(f"reset_puck.arm_position[{i}]", v) for i, v in enumerate(arm)], dtype=float)
    return ResetPuck(Cell(x, y), arm)


decode_frame_request = decoder("frame_request", _parse_frame_request)
decode_frame = decoder("frame", _parse_frame)
decode_empty_scene_request = decoder("empty_scene_request", _parse_empty_scene_request)
decode_empty_scene = decoder("empty_scene", _parse_empty_scene)
decode_reset_puck = decoder("reset_puck", _parse_reset_puck)


def decode_frame_answer(data, max_bytes: int | None = None) -> Frame | Reply:
    """A camera query's answer: a Frame, or a Reply with ok false (no frame to give)."""
    return decode_one_of(data, max_bytes, "frame")


def decode_empty_scene_answer(data, max_bytes: int | None = None) -> EmptyScene | Reply:
    """An empty-scene query's answer: an EmptyScene, or a Reply with ok false."""
    return decode_one_of(data, max_bytes, "empty_scene")


def encode_frame_request() -> bytes:
    return encode("frame_request", {})


def _image_message(kind: str, images: list[np.ndarray], stamp: float) -> bytes:
    for image in images:
        if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
                and image.dtype == np.uint8):
            raise ProtocolError(f"{kind} image must be H x W x 3 uint8, got {getattr(image, 'shape', None)} "
                                f"{getattr(image, 'dtype', type(image).__name__)}")
    height, width = images[0].shape[:2]
    return encode(kind, {"stamp": float(stamp), "height": int(height), "width": int(width), "encoding": "rgb8"},
                  b"".join(np.ascontiguousarray(image).tobytes() for image in images))


def encode_frame(image: np.ndarray, stamp: float) -> bytes:
    """An rgb8 frame: row-major H x W x 3 bytes, top row first."""
    return _image_message("frame", [image], stamp)


def encode_reset_puck(cell: Cell, arm_position=None) -> bytes:
    """The puck into ``cell``; the arm set at ``arm_position`` (the arm's joints, in trajectory
    order), or left where it is (None)."""
    require(cell, Cell, "a Cell")
    arm = None if arm_position is None else f.finite_list("reset_puck.arm_position", arm_position)
    return encode("reset_puck", {"cell": [cell.x, cell.y], "arm_position": arm})


def encode_empty_scene_request() -> bytes:
    return encode("empty_scene_request", {})


def encode_empty_scene(scene: EmptyScene) -> bytes:
    """Both images in one body: grid_image, then background (same size, rgb8)."""
    require(scene, EmptyScene, "an EmptyScene")
    return _image_message("empty_scene", [scene.grid_image, scene.background], scene.stamp)
