"""The lfp_baxter.lfp.prednet package: what it exports and what it imports. Each module has its own tests
(tests/lfp/prednet/test_prednet_config.py, _model, _kernels, _readout, _stateful, _parallel, _checkpoints); the losses are
training's (tests/lfp/training/test_train.py)."""

import ast
import sys
from pathlib import Path

import lfp_baxter.lfp.prednet

PACKAGE = Path(__file__).resolve().parents[3] / "lfp" / "prednet"
MODULES = ("config", "model", "kernels", "readout", "stateful", "parallel", "checkpoints")


def _imports(source: str) -> tuple[set[str], set[str]]:
    """Top-level names of the absolute imports, and the full names of the first-party ones."""
    imported, first_party = set(), set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            imported.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split(".")[0])
            if node.module.split(".")[0] == "lfp_baxter":
                first_party.add(node.module)
    return imported, first_party


def test_modules_import_only_torch_numpy_safetensors_and_stdlib():
    files = sorted(PACKAGE.glob("*.py"))
    assert {f.stem for f in files} == {"__init__", *MODULES}
    for path in files:
        source = path.read_text()
        imported, first_party = _imports(source)
        third_party = {name for name in imported if name not in sys.stdlib_module_names and name != "__future__"}
        assert third_party <= {"torch", "numpy", "safetensors", "lfp_baxter"}, path.name
        # ... and of this project only the package itself and the atomic writes, which import
        # the standard library alone
        assert first_party <= {"lfp_baxter.core.atomic_files", "lfp_baxter.core.json_files",
                               *(f"lfp_baxter.lfp.prednet.{m}" for m in MODULES)}, path.name
        assert ".cuda(" not in source, path.name


def test_no_module_is_long():
    for path in PACKAGE.glob("*.py"):
        assert len(path.read_text().splitlines()) <= 400, path.name


def test_the_package_exports_its_public_names():
    for name in lfp_baxter.lfp.prednet.__all__:
        value = getattr(lfp_baxter.lfp.prednet, name)
        assert name.isupper() or value.__module__.startswith("lfp_baxter.lfp.prednet."), name  # constants aside
    public = {"PredNet", "PredNetConfig", "StatefulPredictor", "SingleImageReadout", "load_checkpoint",
              "save_checkpoint", "read_sidecar", "sidecar_path", "CheckpointError", "images_to_frames",
              "share_one_readout", "coordinate_maps", "hard_sigmoid", "run_concurrently"}
    assert public <= set(lfp_baxter.lfp.prednet.__all__)
    # The losses are training's, not the network's.
    assert not {"prednet_loss", "change_weighted_loss"} & set(dir(lfp_baxter.lfp.prednet))
