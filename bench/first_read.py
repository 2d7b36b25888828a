"""Run a ``grip`` command until it first opens one of its inputs, then stop: the child of ``bench.startup``.

``python bench/first_read.py MARKER INPUTS -- GRIP_ARGS...``: INPUTS is an ``os.pathsep``-joined list
of absolute paths (a folder counts for every file under it). At the first open of one of them the
script writes three lines to MARKER (``time.monotonic()``, the path, the heavy libraries loaded by
then) and exits at once (``os._exit(0)``), before the command's work. Opens are seen three ways:
the ``open`` audit event (every Python-level ``open``/``os.open``: numpy, trimesh, json, ...), and
wrappers of ``h5py.File`` and ``safetensors.safe_open``, which open files in C and Rust, installed
when those modules are first imported (so nothing is imported earlier than the command imports it).
"""

from __future__ import annotations

import importlib.machinery
import os
import sys
import time
from collections.abc import Callable
from types import ModuleType

HEAVY = {
    "torch",
    "warp",
    "pybullet",
    "moderngl",
    "anny",
    "smplx",
    "trimesh",
    "pymeshlab",
    "manifold3d",
    "scipy",
    "matplotlib",
    "h5py",
    "snakemake",
    "numpy",
    "safetensors",
    "roma",
}
_state: dict = {"done": False}


def _seen(path: object) -> None:
    """Record the first open of a watched path (and exit)."""
    if _state["done"] or isinstance(path, int) or not isinstance(path, str | bytes | os.PathLike):
        return
    name = os.fsdecode(os.fspath(path))
    if not os.path.isabs(name):
        name = os.path.join(os.getcwd(), name)
    if name not in _state["files"] and not name.startswith(_state["folders"]):
        return
    when = time.monotonic()
    _state["done"] = True  # before the marker's own open
    partial = _state["marker"] + ".tmp"
    loaded = sorted(HEAVY & {m.partition(".")[0] for m in list(sys.modules)})
    with open(partial, "w") as fh:
        fh.write(f"{when!r}\n{name}\n{' '.join(loaded)}\n")
    os.replace(partial, _state["marker"])
    os._exit(0)


def _audit(event: str, args: tuple) -> None:
    if event == "open":
        _seen(args[0])


def _patch_h5py(module: ModuleType) -> None:
    init = module.File.__init__

    def __init__(self, name, *args, **kwargs):  # noqa: N807  (replaces File.__init__)
        _seen(name)
        init(self, name, *args, **kwargs)

    module.File.__init__ = __init__


def _patch_safetensors(module: ModuleType) -> None:
    real = module.safe_open

    def safe_open(filename, *args, **kwargs):
        _seen(filename)
        return real(filename, *args, **kwargs)

    module.safe_open = safe_open


class _PatchOnImport:
    """A meta-path finder that patches a module right after it is executed (at its first import)."""

    def __init__(self, patches: dict[str, Callable[[ModuleType], None]]) -> None:
        self.patches = patches

    def find_spec(self, name: str, path, target=None):
        patch = self.patches.pop(name, None)
        spec = None if patch is None else importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return None
        execute = spec.loader.exec_module

        def exec_module(module: ModuleType) -> None:
            execute(module)
            patch(module)

        spec.loader.exec_module = exec_module
        return spec


def main() -> int:
    marker, inputs, separator, *args = sys.argv[1:]
    assert separator == "--", "usage: first_read.py MARKER INPUTS -- GRIP_ARGS..."
    if sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
        del sys.path[0]  # bench/ is no package root of the command (as .venv/bin is not for `grip`)
    paths = inputs.split(os.pathsep)
    _state.update(marker=marker, files=set(paths), folders=tuple(p + os.sep for p in paths if os.path.isdir(p)))
    sys.meta_path.insert(0, _PatchOnImport({"h5py._hl.files": _patch_h5py, "safetensors": _patch_safetensors}))
    sys.addaudithook(_audit)
    sys.argv = ["grip", *args]
    from grip.cli import main as grip_main

    return grip_main(args)


if __name__ == "__main__":
    sys.exit(main())
