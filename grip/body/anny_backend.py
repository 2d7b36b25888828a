"""The Anny body model (PyPI ``anny``, Apache-2.0 code, CC0 assets): the default backend.

Pose convention: Anny's ``local-bone`` parameterization. Joint ``c``'s rotation
``D_c`` is about the bone's own reference axes (+y along the bone, x across it:
rotation about +x flexes fingers 2-5 towards the palm on both hands, z is
ab/adduction). The root's parameter is the global transform: ``V = R V0 + t``.
Identity rotations give Anny's reference A-pose, whose fingers are slightly
flexed (7-12 degrees, thumb 22): that is this backend's flat hand.

Shape: the 6 phenotype values ``(gender, age, muscle, weight, height,
proportions)``, each in [0, 1]; 0.5 is the default body.
"""

from __future__ import annotations

import time
from functools import cached_property
from pathlib import Path

import numpy as np
import torch

from grip.body import hands as hand_assets
from grip.body.base import HANDS, ArmJoints, BodyModel, BodyOutput, HandSpec
from grip.body.kinematics import Rig, SkinnedPoints
from grip.geometry.rotations import rigid
from grip.paths import PACKAGE_DIR, configure_model_caches

ASSET_PATH = PACKAGE_DIR / "body" / "assets" / "anny_hands_v1.json"
SIDE_SUFFIX = {"left": ".L", "right": ".R"}
FINGER_BONES = [f"finger{f}-{k}" for f in range(1, 6) for k in (1, 2, 3)]  # thumb = finger1

# Relaxed mean hand, anatomical (flexion, twist, abduction) per joint level, rad.
MEAN_THUMB = [[0.15, 0.0, 0.10], [0.20, 0.0, 0.0], [0.20, 0.0, 0.0]]
MEAN_LONG = [[0.30, 0.0, 0.0], [0.40, 0.0, 0.0], [0.25, 0.0, 0.0]]


def _import_anny():
    configure_model_caches()
    import warp

    warp.config.log_level = warp.LOG_WARNING  # no banner on stdout: CLI output stays machine-readable
    import anny

    return anny


class AnnyBody(BodyModel):
    """Anny through its own forward (warp skinning) plus the shared fast path."""

    name = "anny"

    def __init__(self, dtype: torch.dtype = torch.float32, assets: Path | None = ASSET_PATH) -> None:
        anny = _import_anny()
        start = time.perf_counter()
        self.model = anny.Anny(pose_parameterization="local-bone").to(dtype)
        self.construction_seconds = time.perf_counter() - start
        self.dtype = dtype
        self.model_id = f"anny-{anny.__version__}-rig-anny-topology-anny"
        self.joint_names = list(self.model.bone_labels)
        self.parents = [int(p) for p in self.model.bone_parents]
        self.faces = self.model.faces.cpu().numpy().astype(np.int64)
        self.n_vertices = int(self.model.template_vertices.shape[0])
        self.phenotype_labels = list(self.model.phenotype_labels)
        self.finger_limits = hand_assets.finger_limits().to(dtype)
        # Anatomical axes are the bone's own: identity on the right hand; on the left the
        # mirror maps (a, b, c) -> (a, -b, -c), a rotation by pi about x.
        mirror = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=dtype))
        self.finger_frames = torch.stack([mirror.expand(15, 3, 3), torch.eye(3, dtype=dtype).expand(15, 3, 3)])
        if assets is not None and Path(assets).is_file():
            per_side = hand_assets.load_assets(Path(assets), self.model_id, self.n_vertices)
        else:
            per_side = self.build_hand_assets()
        self.hands = tuple(self._hand_spec(side, per_side[side]) for side in HANDS)

    # -- indices ---------------------------------------------------------------------
    def bone(self, label: str) -> int:
        return self.joint_names.index(label)

    def arm_joints(self, side: str) -> ArmJoints:
        s = SIDE_SUFFIX[side]
        chain = tuple(self.bone(b + s) for b in ("upperarm01", "upperarm02", "lowerarm01", "lowerarm02", "wrist"))
        return ArmJoints(side, chain[0], chain[2], chain[4], chain, (chain[0], chain[2]))

    def body_joints(self) -> np.ndarray:
        hand = {j for h in self.hands for j in self._descendants(h.wrist)[1:]}
        skip = {0} | hand | {j for j, n in enumerate(self.joint_names) if n.startswith(("toe", "eye"))}
        return np.array([j for j in range(self.n_joints) if j not in skip], dtype=np.int64)

    def _side_joints(self, side: str) -> tuple[int, int, np.ndarray]:
        s = SIDE_SUFFIX[side]
        fingers = np.array([self.bone(b + s) for b in FINGER_BONES], dtype=np.int64)
        return self.bone("wrist" + s), self.bone("finger3-1" + s), fingers

    def _hand_spec(self, side: str, assets: dict[str, np.ndarray]) -> HandSpec:
        wrist, middle, fingers = self._side_joints(side)
        return HandSpec(side=side, wrist=wrist, middle_base=middle, finger_joints=fingers, **assets)

    # -- shape ---------------------------------------------------------------------------
    @property
    def shape_dim(self) -> int:
        return len(self.phenotype_labels)

    def default_shape(self) -> torch.Tensor:
        return torch.full((self.shape_dim,), 0.5, dtype=self.dtype)

    def _phenotype(self, shape: torch.Tensor, batch: int) -> dict[str, torch.Tensor]:
        shape = torch.as_tensor(shape, dtype=self.dtype).reshape(-1)
        if shape.numel() != self.shape_dim:
            raise ValueError(f"Anny shape must have {self.shape_dim} phenotype values {self.phenotype_labels}")
        return {k: shape[i].expand(batch) for i, k in enumerate(self.phenotype_labels)}

    @cached_property
    def _dense_weights(self) -> torch.Tensor:
        weights = torch.zeros(self.n_vertices, self.n_joints, dtype=torch.float64)
        weights.scatter_add_(
            1, self.model.vertex_bone_indices.long().cpu(), self.model.vertex_bone_weights.double().cpu()
        )
        return weights

    def _rest(self, shape: torch.Tensor) -> dict[str, torch.Tensor]:
        with torch.no_grad():
            return self.model(phenotype_kwargs=self._phenotype(shape, 1))

    # -- hands ---------------------------------------------------------------------------
    def mean_hand(self) -> torch.Tensor:
        angles = torch.tensor(MEAN_THUMB + MEAN_LONG * 4, dtype=self.dtype)
        return self.fingers_from_angles(torch.stack([angles, angles]))

    def build_hand_assets(self) -> dict[str, dict[str, np.ndarray]]:
        """Derive the hand assets from the default shape at the flat hand."""
        out = self._rest(self.default_shape())
        vertices = out["vertices"][0].double().numpy()
        joints = out["bone_poses"][0, :, :3, 3].double().numpy()
        weights = self._dense_weights.numpy()
        per_side = {}
        for side in HANDS:
            wrist, middle, fingers = self._side_joints(side)
            per_side[side] = hand_assets.build_hand_assets(
                vertices, self.faces, weights, self._descendants(wrist), fingers, wrist, middle, joints, side
            )
        return per_side

    # -- full body -----------------------------------------------------------------------
    def forward(self, shape: torch.Tensor, rotations: torch.Tensor, translation: torch.Tensor) -> BodyOutput:
        batch = rotations.shape[0]
        params = rigid(rotations.to(self.dtype), torch.zeros(batch, self.n_joints, 3, dtype=self.dtype))
        params[:, 0, :3, 3] = translation.to(self.dtype)
        out = self.model(pose_parameters=params, phenotype_kwargs=self._phenotype(shape, batch))
        return BodyOutput(vertices=out["vertices"], joints=out["bone_poses"][..., :3, 3])

    # -- fast-path ingredients ----------------------------------------------------------
    def rig(self, shape: torch.Tensor) -> Rig:
        """``L_c = [U_p^T U_c | U_p^T A_p (h_c - h_p)]`` with ``A_p = U_p R_p^T`` (Anny's local-bone FK)."""
        rest = self._rest(shape)["rest_bone_poses"][0].double()
        R, h = rest[:, :3, :3], rest[:, :3, 3]
        U = self.model.reference_bone_orientations.double()
        parent = torch.tensor([max(p, 0) for p in self.parents])
        A = U @ R.transpose(-1, -2)
        A[0] = torch.eye(3, dtype=torch.float64)
        offsets = (A[parent] @ (h - h[parent])[..., None])[..., 0]
        U_pt = U[parent].transpose(-1, -2)
        local = rigid(U_pt @ U, (U_pt @ offsets[..., None])[..., 0])
        local[0] = torch.eye(4, dtype=torch.float64)
        return Rig(self.parents, local, torch.linalg.inv(rest))

    def skinned_points(self, shape: torch.Tensor, vertex_ids: np.ndarray) -> SkinnedPoints:
        ids = torch.as_tensor(np.asarray(vertex_ids), dtype=torch.long)
        rest = self._rest(shape)["rest_vertices"][0, ids].double()
        return SkinnedPoints.from_dense(rest, self._dense_weights[ids])
