"""Object meshes: cleaning raw object files into watertight, outward-oriented PLYs in metres (``clean``)."""

from grip.mesh.clean import CleanConfig, MeshError, clean_mesh, load_clean_mesh

__all__ = ["CleanConfig", "MeshError", "clean_mesh", "load_clean_mesh"]
