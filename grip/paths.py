"""Where grip keeps caches, and the environment the body models read at import."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def repo_root() -> Path | None:
    """The source checkout holding this package, or None for an installed wheel."""
    root = PACKAGE_DIR.parent
    return root if (root / "pyproject.toml").is_file() else None


def cache_dir() -> Path:
    """``GRIP_CACHE_DIR``, else ``<repo>/.cache`` in a checkout, else ``~/.cache/grip``."""
    if os.environ.get("GRIP_CACHE_DIR"):
        return Path(os.environ["GRIP_CACHE_DIR"])
    root = repo_root()
    return root / ".cache" if root is not None else Path.home() / ".cache" / "grip"


def configure_model_caches() -> None:
    """Point Anny's data cache and warp's kernel cache under ``cache_dir()`` unless set.

    Must run before ``anny``/``warp`` are imported: both read the variables at import.
    """
    os.environ.setdefault("ANNY_CACHE_DIR", str(cache_dir() / "anny"))
    os.environ.setdefault("WARP_CACHE_PATH", str(cache_dir() / "warp"))
