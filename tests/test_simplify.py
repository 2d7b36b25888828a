"""Subset decimation: a coarse mesh whose vertices are original ones (``grip.mesh.simplify``)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grip.mesh.simplify import subset_decimation


def test_coarse_sphere_keeps_original_vertices_and_its_shape():
    sphere = trimesh.creation.icosphere(4, radius=0.1)  # 5120 faces
    index, faces = subset_decimation(sphere.vertices, sphere.faces, 500)
    assert len(faces) <= 500 and faces.min() == 0 and faces.max() == len(index) - 1
    assert len(np.unique(index)) == len(index)
    coarse = trimesh.Trimesh(sphere.vertices[index], faces, process=False)
    assert coarse.is_watertight  # topology kept
    # every kept vertex lies on the sphere (it is an original one), and the faces stay close to it
    np.testing.assert_allclose(np.linalg.norm(coarse.vertices, axis=1), 0.1, atol=1e-12)
    centres = coarse.triangles_center
    assert np.linalg.norm(centres, axis=1).min() > 0.1 * 0.97


def test_an_open_surface_keeps_its_boundary():
    """The body without its hands is open at the wrists: the boundary vertices all survive."""
    sphere = trimesh.creation.icosphere(4, radius=0.1)
    faces = sphere.faces[sphere.triangles_center[:, 2] < 0.05]  # a cap cut off: one boundary loop
    open_mesh = trimesh.Trimesh(sphere.vertices, faces, process=False)
    edges = trimesh.grouping.group_rows(open_mesh.edges_sorted, require_count=1)
    boundary = np.unique(open_mesh.edges_sorted[edges])
    index, coarse = subset_decimation(sphere.vertices, faces, 800)
    assert len(coarse) <= 800
    assert set(boundary.tolist()) <= set(index.tolist())


def test_within_budget_returns_the_mesh_reindexed():
    box = trimesh.creation.box()
    vertices = np.vstack([box.vertices, [[9.0, 9.0, 9.0]]])  # an unreferenced vertex is left out
    index, faces = subset_decimation(vertices, box.faces, 100)
    assert len(index) == 8
    np.testing.assert_array_equal(vertices[index][faces], box.vertices[box.faces])


def test_budget_too_small_is_refused():
    with pytest.raises(ValueError, match="at least 4"):
        subset_decimation(np.zeros((3, 3)), np.array([[0, 1, 2]]), 2)
