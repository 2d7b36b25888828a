"""Where grip keeps caches, and the environment the body models read at import."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def cache_dir() -> Path:
    """``GRIP_CACHE_DIR``, else ``$XDG_CACHE_HOME/grip`` (default ``~/.cache/grip``): one per machine and user.

    Every entry is keyed by what it was built from (Anny's data by its version and inputs' hashes, warp
    kernels by their source hash, V-HACD and distance grids by the mesh's bytes and settings), so checkouts
    and clones on one machine share it and a new clone pays no first-run builds.
    """
    if os.environ.get("GRIP_CACHE_DIR"):
        return Path(os.environ["GRIP_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "grip"


def configure_model_caches() -> None:
    """Point Anny's data cache and warp's kernel cache under ``cache_dir()`` unless set.

    Must run before ``anny``/``warp`` are imported: both read the variables at import.
    """
    os.environ.setdefault("ANNY_CACHE_DIR", str(cache_dir() / "anny"))
    os.environ.setdefault("WARP_CACHE_PATH", str(cache_dir() / "warp"))


WEIGHTS_DIR = PACKAGE_DIR / "models" / "weights"  # the shipped model files
DEFAULT_WEIGHTS = {kind: WEIGHTS_DIR / f"{kind}.safetensors" for kind in ("cnet", "rnet", "anet")}
