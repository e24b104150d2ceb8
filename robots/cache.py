"""Where derived artefacts (converted meshes, per-workspace tables) are cached.

``$LFP_CACHE_DIR`` if set, else ``~/.cache/lfp-baxter``. Everything there can be regenerated.
"""

import os
from pathlib import Path


def cache_dir() -> Path:
    return Path(os.environ.get("LFP_CACHE_DIR") or Path.home() / ".cache" / "lfp-baxter")
