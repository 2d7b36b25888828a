"""Coarse versions of a mesh whose vertices are a subset of the original's.

Quadric edge collapse (pymeshlab) with the collapsed vertex placed on one of the edge's ends, so
every kept vertex is an original one: a coarse copy of a mesh that deforms (a skinned body) is
posed by indexing the posed original, ``posed[index]``, with no skinning of its own. Used for views
where a triangle covers less than a pixel (the preview's whole-body inset).
"""

from __future__ import annotations

import numpy as np
import pymeshlab
import scipy.spatial

from grip.mesh.cleaned import MeshError


def subset_decimation(vertices: np.ndarray, faces: np.ndarray, budget: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) faces -> (index (V',) into the vertices, faces (F' <= budget, 3) into
    ``vertices[index]``). Boundaries and topology are kept; a mesh already within the budget comes back
    with all its referenced vertices. MeshError if the result's vertices are not original ones."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if budget < 4:
        raise ValueError(f"budget must be at least 4 faces, got {budget}")
    used = np.unique(faces)
    if len(faces) <= budget:
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        return used, remap[faces]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices[used], face_matrix=np.searchsorted(used, faces).astype(np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(
        targetfacenum=int(budget),
        optimalplacement=False,  # a collapsed edge keeps one of its ends: the vertices stay original
        preservetopology=True,
        preserveboundary=True,
        preservenormal=True,
        autoclean=True,
    )
    ms.meshing_remove_unreferenced_vertices()
    coarse = ms.current_mesh()
    kept, coarse_faces = coarse.vertex_matrix(), coarse.face_matrix().astype(np.int64)
    distance, nearest = scipy.spatial.cKDTree(vertices[used]).query(kept)
    if len(kept) and float(distance.max()) > 1e-9 * max(1.0, float(np.abs(vertices).max())):
        raise MeshError(f"decimation moved a vertex by {float(distance.max()):.3g}: not a subset of the original")
    return used[nearest], coarse_faces
