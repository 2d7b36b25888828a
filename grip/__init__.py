"""GRIP: upgrade motion-capture datasets with realistic hand-object interaction."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("grip")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
