"""lfp/prednet/checkpoints.py: round trips, and every inconsistency refused with a CheckpointError."""

import json
from pathlib import Path

import pytest
import torch
from tests.support.prednet_helpers import SMALL, one_thread, random_frames, random_model  # noqa: F401

from lfp_baxter.lfp.prednet import CheckpointError, PredNet, PredNetConfig, load_checkpoint, save_checkpoint, sidecar_path


@pytest.fixture()
def checkpoint(tmp_path: Path) -> tuple[Path, PredNet]:
    model = random_model()
    path = tmp_path / "expert.safetensors"
    save_checkpoint(path, model, {"data_fingerprint": "abc123", "val_mse": 0.01, "copy_last_mse": 0.03})
    return path, model


def test_checkpoint_round_trip(checkpoint):
    path, model = checkpoint
    loaded, sidecar = load_checkpoint(path, expect=SMALL)
    frames = random_frames(2, 4)
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(model(frames), loaded(frames)))
    assert loaded.config == SMALL
    assert sidecar["metadata"] == {"data_fingerprint": "abc123", "val_mse": 0.01, "copy_last_mse": 0.03}
    assert sidecar["architecture"] == SMALL.to_dict()
    assert sidecar["image_size"] == {"channels": 3, "height": 8, "width": 12}
    assert sidecar["normalisation"] == "rgb/255"
    assert sorted(p.name for p in path.parent.iterdir()) == ["expert.json", "expert.safetensors"]  # no temp files
    # Loss weights are a training choice, not architecture: a different expectation still loads.
    load_checkpoint(path, expect=PredNetConfig(**SMALL.to_dict() | {"layer_loss_weights": (1.0, 0.1, 0.1)}))


def test_checkpoint_rejects_another_image_size(checkpoint):
    path, _ = checkpoint
    with pytest.raises(CheckpointError, match=r"expert.safetensors.*image size 8x12 differs from the expected 16x24"):
        load_checkpoint(path, expect=PredNetConfig(**SMALL.to_dict() | {"height": 16, "width": 24}))


def test_checkpoint_rejects_another_architecture(checkpoint):
    path, _ = checkpoint
    other = PredNetConfig(**SMALL.to_dict() | {"stack_sizes": (3, 4, 8), "layer_loss_weights": None})
    with pytest.raises(CheckpointError, match=r"expert.safetensors.*architecture differs: stack_sizes"):
        load_checkpoint(path, expect=other)


def test_checkpoint_rejects_a_missing_sidecar(checkpoint):
    path, _ = checkpoint
    sidecar_path(path).unlink()
    with pytest.raises(CheckpointError, match=r"expert.json is missing"):
        load_checkpoint(path)


def test_checkpoint_rejects_a_corrupt_sidecar(checkpoint):
    path, _ = checkpoint
    sidecar_path(path).write_text('{"format_version": 1, "archi')
    with pytest.raises(CheckpointError, match=r"expert.json is corrupt"):
        load_checkpoint(path)


def test_checkpoint_rejects_another_format_version(checkpoint):
    path, _ = checkpoint
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar_path(path).write_text(json.dumps(sidecar | {"format_version": 99}))
    with pytest.raises(CheckpointError, match=r"expert.safetensors: format version 99"):
        load_checkpoint(path)


def test_checkpoint_rejects_truncated_or_altered_weights(checkpoint):
    path, _ = checkpoint
    original = path.read_bytes()
    path.write_bytes(original[: len(original) // 2])
    with pytest.raises(CheckpointError, match=r"expert.safetensors: weights file is truncated"):
        load_checkpoint(path)
    altered = bytearray(original)
    altered[-3] ^= 0xFF
    path.write_bytes(bytes(altered))
    with pytest.raises(CheckpointError, match=r"weights file is corrupt: its sha256"):
        load_checkpoint(path)


def test_checkpoint_rejects_weights_that_do_not_fit_the_architecture(checkpoint):
    path, _ = checkpoint
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["architecture"]["r_stack_sizes"] = [3, 7, 6]  # the sidecar now claims another network
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"expert.safetensors: weights do not match the architecture"):
        load_checkpoint(path)


def test_checkpoint_metadata_must_be_json_and_nothing_is_written_otherwise(tmp_path):
    with pytest.raises(TypeError):
        save_checkpoint(tmp_path / "bad.safetensors", random_model(), {"when": object()})
    assert list(tmp_path.iterdir()) == []
