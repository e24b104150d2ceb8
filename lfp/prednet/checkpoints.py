"""PredNet checkpoints: a safetensors file of the state_dict plus a JSON sidecar (same name,
``.json``) recording the format version, architecture, image size, normalisation, a checksum of
the weights and the caller's metadata; :func:`load_checkpoint` refuses anything inconsistent
with a :class:`CheckpointError`.
"""

from __future__ import annotations

import hashlib
import json
import os
from datetime import datetime, timezone
from pathlib import Path

import safetensors
import safetensors.torch
import torch

from lfp_baxter.core.atomic_files import write_bytes_atomic
from lfp_baxter.core.json_files import read_json_object
from lfp_baxter.lfp.prednet.config import NORMALISATION, PredNetConfig
from lfp_baxter.lfp.prednet.model import PredNet

CHECKPOINT_FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, of another format version, or not the expected model."""


def sidecar_path(path: str | os.PathLike) -> Path:
    return Path(path).with_suffix(".json")


def save_checkpoint(path: str | os.PathLike, model: PredNet, metadata: dict | None = None) -> Path:
    """Write ``path`` (safetensors state_dict) and its ``.json`` sidecar, each atomically, sidecar last.

    ``metadata`` (JSON-serialisable: data fingerprint, metrics, ...) is stored under "metadata".
    Returns the sidecar path.
    """
    path = Path(path)
    cfg = model.config
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    weights = safetensors.torch.save(state)
    sidecar = {
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "architecture": cfg.to_dict(),
        "image_size": {"channels": cfg.channels, "height": cfg.height, "width": cfg.width},
        "normalisation": NORMALISATION,
        "weights_file": path.name,
        "weights_bytes": len(weights),
        "weights_sha256": hashlib.sha256(weights).hexdigest(),
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "metadata": dict(metadata or {}),
    }
    # Serialise first so unserialisable metadata fails before anything is written.
    sidecar_text = json.dumps(sidecar, indent=2, sort_keys=True) + "\n"
    write_bytes_atomic(path, weights)  # each file whole or not at all
    # The sidecar goes last and records the weights' checksum: a crash in between leaves a pair
    # that load_checkpoint rejects rather than a silently mismatched one.
    write_bytes_atomic(sidecar_path(path), sidecar_text.encode())
    return sidecar_path(path)


def _architecture_differences(found: PredNetConfig, expected: PredNetConfig) -> list[str]:
    """Fields that decide the network's shape and outputs (not the image size or loss weights)."""
    skip = {"height", "width", "layer_loss_weights"}
    a, b = found.to_dict(), expected.to_dict()
    return [f"{k} {a[k]} != expected {b[k]}" for k in a if k not in skip and a[k] != b[k]]


def read_sidecar(path: str | os.PathLike) -> dict:
    """The checked sidecar of checkpoint ``path`` (format version and fields), without loading weights."""
    path = Path(path)
    side = sidecar_path(path)
    if not side.is_file():
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is missing")
    sidecar = read_json_object(side, CheckpointError, f"checkpoint {path}: sidecar {side} is corrupt")
    version = sidecar.get("format_version")
    if version != CHECKPOINT_FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path}: format version {version!r} in {side}, this code reads {CHECKPOINT_FORMAT_VERSION}")
    missing = [k for k in ("architecture", "image_size", "normalisation", "weights_bytes", "weights_sha256")
               if k not in sidecar]
    if missing:
        raise CheckpointError(f"checkpoint {path}: sidecar {side} is corrupt: missing {missing}")
    if sidecar["normalisation"] != NORMALISATION:
        raise CheckpointError(
            f"checkpoint {path}: normalisation {sidecar['normalisation']!r}, this code uses {NORMALISATION!r}")
    return sidecar


def load_checkpoint(path: str | os.PathLike, expect: PredNetConfig | None = None,
                    map_location: torch.device | str = "cpu") -> tuple[PredNet, dict]:
    """Load a checkpoint written by :func:`save_checkpoint`; returns ``(model, sidecar)``.

    Raises :class:`CheckpointError` naming the file and the problem when the sidecar is missing or
    corrupt, its format version differs, the architecture or image size differs from ``expect``,
    or the weights are truncated, corrupt or do not fit the architecture.
    """
    path = Path(path)
    sidecar = read_sidecar(path)
    try:
        config = PredNetConfig.from_dict(sidecar["architecture"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path}: architecture in sidecar is invalid: {exc}") from exc
    image = sidecar["image_size"]
    if image != {"channels": config.channels, "height": config.height, "width": config.width}:
        raise CheckpointError(f"checkpoint {path}: sidecar image size {image} contradicts its architecture")
    if expect is not None:
        if (config.height, config.width) != (expect.height, expect.width):
            raise CheckpointError(
                f"checkpoint {path}: image size {config.height}x{config.width} differs from the expected "
                f"{expect.height}x{expect.width}")
        differences = _architecture_differences(config, expect)
        if differences:
            raise CheckpointError(f"checkpoint {path}: architecture differs: {'; '.join(differences)}")

    try:
        weights = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path}: cannot read the weights file: {exc}") from exc
    if len(weights) != sidecar["weights_bytes"]:
        raise CheckpointError(
            f"checkpoint {path}: weights file is truncated or corrupt: {len(weights)} bytes, "
            f"the sidecar records {sidecar['weights_bytes']}")
    if hashlib.sha256(weights).hexdigest() != sidecar["weights_sha256"]:
        raise CheckpointError(f"checkpoint {path}: weights file is corrupt: its sha256 differs from the sidecar's")
    try:
        state = safetensors.torch.load(weights)
    except (safetensors.SafetensorError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint {path}: weights file is corrupt (not safetensors): {exc}") from exc
    model = PredNet(config)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"checkpoint {path}: weights do not match the architecture: {exc}") from exc
    return model.to(map_location), sidecar
