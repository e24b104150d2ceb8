"""A pinhole camera with distortion, read and written as ROS ``camera_info`` YAML.

The file format is the one ``camera_calibration_parsers`` writes (and ``camera_info_manager``
reads): ``image_width``, ``image_height``, ``camera_name``, ``camera_matrix`` (K),
``distortion_model``, ``distortion_coefficients`` (D), ``rectification_matrix`` (R) and
``projection_matrix`` (P), each matrix as ``{rows, cols, data}`` in row-major order. Pixel
coordinates follow OpenCV: pixel centres at integer coordinates.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lfp_baxter.core.atomic_files import write_text_atomic

DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}  # coefficients each


class CameraInfoError(ValueError):
    """A camera_info file or value that cannot describe a camera; the message names the problem."""


@dataclass(frozen=True)
class CameraInfo:
    """Intrinsics of one camera: image size, K, distortion, and ROS's R and P."""

    width: int
    height: int
    K: np.ndarray  # 3 x 3
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = "plumb_bob"
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    P: np.ndarray | None = None  # 3 x 4; default [K | 0]
    camera_name: str = "camera"

    def __post_init__(self) -> None:
        def set_(name: str, value) -> None:  # the dataclass is frozen: normalise through object
            object.__setattr__(self, name, value)

        if int(self.width) != self.width or int(self.height) != self.height or self.width <= 0 or self.height <= 0:
            raise CameraInfoError(f"image size must be positive integers, got {self.width} x {self.height}")
        set_("width", int(self.width))
        set_("height", int(self.height))
        set_("K", _matrix("K", self.K, (3, 3)))
        set_("R", _matrix("R", self.R, (3, 3)))
        set_("P", np.hstack([self.K, np.zeros((3, 1))]) if self.P is None else _matrix("P", self.P, (3, 4)))
        if self.distortion_model not in DISTORTION_MODELS:
            raise CameraInfoError(f"unknown distortion model {self.distortion_model!r}; "
                                  f"expected one of {sorted(DISTORTION_MODELS)}")
        d = np.asarray(self.D, dtype=float).ravel()
        if len(d) != DISTORTION_MODELS[self.distortion_model] or not np.all(np.isfinite(d)):
            raise CameraInfoError(f"{self.distortion_model} needs {DISTORTION_MODELS[self.distortion_model]} "
                                  f"finite distortion coefficients, got {d.tolist()}")
        set_("D", d)
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0 or self.K[2].tolist() != [0.0, 0.0, 1.0]:
            raise CameraInfoError(f"K must have positive focal lengths and a last row [0, 0, 1], got {self.K.tolist()}")

    @property
    def focal_px(self) -> tuple[float, float]:
        return float(self.K[0, 0]), float(self.K[1, 1])

    @property
    def is_distorted(self) -> bool:
        return bool(np.any(self.D != 0))

    def to_yaml(self) -> str:
        def block(m: np.ndarray) -> dict:
            m = np.atleast_2d(m)
            return {"rows": int(m.shape[0]), "cols": int(m.shape[1]), "data": [float(v) for v in m.ravel()]}

        return yaml.safe_dump({
            "image_width": self.width,
            "image_height": self.height,
            "camera_name": self.camera_name,
            "camera_matrix": block(self.K),
            "distortion_model": self.distortion_model,
            "distortion_coefficients": block(self.D[None, :]),
            "rectification_matrix": block(self.R),
            "projection_matrix": block(self.P),
        }, sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str, source: str = "camera_info") -> CameraInfo:
        data = load_yaml_mapping(text, source, CameraInfoError,
                                 ("image_width", "image_height", "camera_matrix", "distortion_coefficients"))
        try:
            return cls(
                width=data["image_width"], height=data["image_height"],
                K=_block(data["camera_matrix"], "camera_matrix"),
                D=_block(data["distortion_coefficients"], "distortion_coefficients"),
                distortion_model=data.get("distortion_model", "plumb_bob"),
                R=_block(data["rectification_matrix"], "rectification_matrix") if "rectification_matrix" in data else np.eye(3),
                P=_block(data["projection_matrix"], "projection_matrix") if "projection_matrix" in data else None,
                camera_name=str(data.get("camera_name", "camera")),
            )
        except CameraInfoError as exc:
            raise CameraInfoError(f"{source}: {exc}") from None


def load_yaml_mapping(text: str, source: str, error: type[ValueError], required: tuple[str, ...]) -> dict:
    """Parse ``text`` as a YAML mapping holding ``required`` keys, else ``error`` saying what is wrong."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{source}: not YAML ({exc})") from None
    if not isinstance(data, dict):
        raise error(f"{source}: expected a mapping, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise error(f"{source}: missing {', '.join(missing)}")
    return data


def _matrix(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    m = np.asarray(value, dtype=float)
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise CameraInfoError(f"{name} must be a finite {shape[0]} x {shape[1]} matrix, got shape {m.shape}")
    return m


def _block(block, name: str) -> np.ndarray:
    try:
        rows, cols, data = int(block["rows"]), int(block["cols"]), list(block["data"])
    except (KeyError, TypeError, ValueError):
        raise CameraInfoError(f"{name} must be a mapping with rows, cols and data") from None
    if len(data) != rows * cols:
        raise CameraInfoError(f"{name}: {rows} x {cols} needs {rows * cols} values, got {len(data)}")
    try:
        return np.asarray(data, dtype=float).reshape(rows, cols)
    except ValueError:
        raise CameraInfoError(f"{name}: data must be numbers") from None


def read_text(path: str | os.PathLike, error: type[ValueError]) -> str:
    """The file's text, or ``error`` naming the file and why it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror})") from None


def read_camera_info(path: str | os.PathLike) -> CameraInfo:
    return CameraInfo.from_yaml(read_text(path, CameraInfoError), source=str(path))


def write_camera_info(path: str | os.PathLike, info: CameraInfo) -> Path:
    return write_text_atomic(path, info.to_yaml())
