"""GRIP: upgrade motion-capture datasets with realistic hand-object interaction."""

import os

# OpenMP threads that spin while waiting turn a busy machine (parallel Snakemake jobs, a
# shared node) into a 30-60x slowdown of torch's small batched ops (measured here: hand
# fast path 1,220 vs 35,100 frames/s with another process on the cores). Must be set
# before torch starts its thread pool; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _installed_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("grip")
    except PackageNotFoundError:  # running from a source tree without installation
        return "0.0.0+unknown"


def __getattr__(name: str) -> str:
    """``__version__``, looked up on first access: importlib.metadata costs 0.1-0.2 s of every start-up."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()["__version__"] = _installed_version()
    return value


__all__ = ["__version__"]
