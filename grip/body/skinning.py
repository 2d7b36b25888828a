"""Whole-body skinning on the CPU, batched, and the body's faces less its hand surfaces.

``BodySkinner`` poses every body vertex from the model's rig and skinning weights (``BodyModel.rig``,
``skinned_points``) with one sparse (V, J) product per batch; ``body_faces_without_hands`` are the
body's faces that the two closed hand surfaces (``HandSpec.surface_faces``) do not draw. Used by the
previews (``grip.render.posing``), which draw the hands from the fast path's surfaces.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import torch

from grip.runtime import torch_threads

POSE_THREADS = 1  # torch threads while posing: small batched ops; more threads mostly wait on a busy CPU


def body_faces_without_hands(body) -> np.ndarray:
    """(F', 3) the body's faces less the ones its two hand surfaces draw."""
    hand_faces = []
    for hand in body.hands:
        own = hand.surface_faces[(hand.surface_faces < len(hand.surface_vertices)).all(1)]
        hand_faces.append(np.sort(hand.surface_vertices[own], axis=1))
    hand_faces = np.concatenate(hand_faces)
    faces = np.asarray(body.faces, dtype=np.int64)
    n = int(faces.max()) + 1
    key = lambda f: (f[:, 0] * n + f[:, 1]) * n + f[:, 2]  # noqa: E731
    return faces[~np.isin(key(np.sort(faces, axis=1)), key(hand_faces))]


class BodySkinner:
    """Whole-body LBS on the CPU, batched: the model's rig and skinning weights (``BodyModel.rig``,
    ``skinned_points``, the same ingredients as the hand fast path) with one sparse (V, J) product
    per batch. Matches ``body.forward`` to float32 rounding and is several times faster on a CPU."""

    def __init__(self, body, shape: torch.Tensor, n_vertices: int) -> None:
        self.body = body
        self.rig = body.rig(shape)
        points = body.skinned_points(shape, np.arange(n_vertices))
        weights = points.dense_weights(self.rig.n_joints).double().numpy()
        self.weights = scipy.sparse.csr_matrix(weights.astype(np.float32))
        self.weights.eliminate_zeros()
        self.rest = points.rest.float().numpy()  # (V, 3)
        self.posedirs = None if points.posedirs is None else points.posedirs.float()  # (V, 3, P)
        self.n_vertices = n_vertices

    def __call__(self, rotations: torch.Tensor, translation: torch.Tensor) -> np.ndarray:
        """(B, J, 3, 3), (B, 3) -> (B, V, 3) float32 posed vertices."""
        with torch.no_grad(), torch_threads(POSE_THREADS):
            frames = self.rig.forward(rotations.double(), translation.double())
            transforms = self.rig.skinning_transforms(frames).float().numpy()  # (B, J, 3, 4)
            feature = self.body.pose_feature(rotations) if self.posedirs is not None else None
        batch, n_joints = transforms.shape[:2]
        flat = np.ascontiguousarray(transforms.transpose(1, 0, 2, 3).reshape(n_joints, batch * 12))
        blended = (self.weights @ flat).reshape(self.n_vertices, batch, 3, 4)
        rest = self.rest[:, None, :]  # (V, 1, 3)
        if feature is not None:
            offsets = (self.posedirs @ feature.float().T).permute(0, 2, 1).numpy()  # (V, B, 3)
            rest = rest + offsets
        out = blended[..., 3] + blended[..., 0] * rest[..., 0:1] + blended[..., 1] * rest[..., 1:2]
        out += blended[..., 2] * rest[..., 2:3]
        return np.ascontiguousarray(out.transpose(1, 0, 2))
