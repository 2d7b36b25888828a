"""GRIP: upgrade motion-capture datasets with realistic hand-object interaction."""

import os
from importlib.metadata import PackageNotFoundError, version

# OpenMP threads that spin while waiting turn a busy machine (parallel Snakemake jobs, a
# shared node) into a 30-60x slowdown of torch's small batched ops (measured here: hand
# fast path 1,220 vs 35,100 frames/s with another process on the cores). Must be set
# before torch starts its thread pool; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    __version__ = version("grip")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
