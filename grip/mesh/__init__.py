"""Object meshes: cleaning raw object files into watertight, outward-oriented PLYs in metres (``clean``)
and reading cleaned ones back with their distance structure (``cleaned``).

Names are imported on first use, so reading a cleaned mesh does not load pymeshlab.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY = dict.fromkeys(("CleanConfig", "clean_mesh"), "grip.mesh.clean")
_LAZY |= dict.fromkeys(("MeshError", "distance_for_mesh", "load_clean_mesh"), "grip.mesh.cleaned")

if TYPE_CHECKING:
    from grip.mesh.clean import CleanConfig, clean_mesh
    from grip.mesh.cleaned import MeshError, distance_for_mesh, load_clean_mesh

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = ["CleanConfig", "MeshError", "clean_mesh", "distance_for_mesh", "load_clean_mesh"]
