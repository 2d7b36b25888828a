"""SMPL-X through the ``smplx`` package, on the user's own licensed model files.

Get ``SMPLX_NEUTRAL.npz`` (and MALE/FEMALE) from https://smpl-x.is.tue.mpg.de
(free registration, non-commercial licence) and point ``model_dir`` (config key
``body_model.smplx_dir``, or ``GRIP_SMPLX_DIR``) at the folder that holds them.

Loading never unpickles: the npz is opened with ``allow_pickle=False``, only the
numeric arrays the model needs are read (the files' dictionary entries such as
``joint2num`` are skipped), and ``smplx`` is given a sanitised copy.

Pose convention: SMPL-X's own, axis-angle per joint in parent-aligned axes at the
rest pose, here as matrices (B, 55, 3, 3): 0 global orient, 1-21 body, 22 jaw,
23-24 eyes, 25-39 left hand, 40-54 right hand. Hands are absolute
(``flat_hand_mean=True``): identity is the flat hand; the file's ``hands_mean``
is the mean hand. Shape: ``betas`` (10 by default).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from grip.body import hands as hand_assets
from grip.body.base import HANDS, ArmJoints, BodyModel, BodyOutput, HandSpec
from grip.body.kinematics import Rig, SkinnedPoints
from grip.files import sha256_file
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rigid
from grip.paths import cache_dir

N_JOINTS = 55
DOWNLOAD_HINT = (
    "Download the SMPL-X model (npz version) from https://smpl-x.is.tue.mpg.de after registering, "
    "unpack it, and put SMPLX_NEUTRAL.npz (and SMPLX_MALE.npz / SMPLX_FEMALE.npz) in one folder; "
    "give that folder as body_model.smplx_dir in the config or set GRIP_SMPLX_DIR."
)
REQUIRED_KEYS = {
    "v_template": 2,
    "f": 2,
    "shapedirs": 3,
    "posedirs": 3,
    "J_regressor": 2,
    "weights": 2,
    "kintree_table": 2,
    "hands_meanl": 1,
    "hands_meanr": 1,
    "hands_componentsl": 2,
    "hands_componentsr": 2,
    "lmk_faces_idx": 1,
    "lmk_bary_coords": 2,
}
OPTIONAL_KEYS = ("dynamic_lmk_faces_idx", "dynamic_lmk_bary_coords")
# SMPL-X hand joint order is index, middle, pinky, ring, thumb (3 each) from 25 / 40.
SMPLX_FINGER_ORDER = ("index", "middle", "pinky", "ring", "thumb")
CANONICAL = ("thumb", "index", "middle", "ring", "pinky")
WRIST = {"left": 20, "right": 21}
SHOULDER = {"left": 16, "right": 17}
ELBOW = {"left": 18, "right": 19}
HAND_START = {"left": 25, "right": 40}


class SmplxModelError(FileNotFoundError):
    """The SMPL-X model files are missing or unusable."""


def canonical_finger_joints(side: str) -> np.ndarray:
    """(15,) SMPL-X joint indices of a hand in canonical (thumb..pinky) order."""
    start = HAND_START[side]
    return np.array([start + 3 * SMPLX_FINGER_ORDER.index(f) + k for f in CANONICAL for k in range(3)])


def resolve_model_file(model_dir: str | Path | None, gender: str = "neutral") -> Path:
    """The ``SMPLX_<GENDER>.npz`` to load, or a clear error saying what to download."""
    if model_dir is None:
        model_dir = os.environ.get("GRIP_SMPLX_DIR")
    if model_dir is None:
        raise SmplxModelError(f"No SMPL-X model folder configured. {DOWNLOAD_HINT}")
    folder = Path(model_dir)
    if not folder.is_dir():
        raise SmplxModelError(f"SMPL-X model folder {folder} does not exist. {DOWNLOAD_HINT}")
    name = f"SMPLX_{gender.upper()}"
    for candidate in (folder / f"{name}.npz", folder / "smplx" / f"{name}.npz"):
        if candidate.is_file():
            return candidate
    for pkl in (folder / f"{name}.pkl", folder / "smplx" / f"{name}.pkl"):
        if pkl.is_file():
            raise SmplxModelError(
                f"{pkl}: .pkl SMPL-X files need chumpy and unpickling, which grip refuses; "
                f"download the npz version instead. {DOWNLOAD_HINT}"
            )
    raise SmplxModelError(f"{folder / (name + '.npz')} not found. {DOWNLOAD_HINT}")


def read_model_arrays(path: Path) -> dict[str, np.ndarray]:
    """The numeric arrays of a SMPL-X npz, read without unpickling, validated."""
    try:
        archive = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise SmplxModelError(f"{path}: not a readable npz file ({exc})") from exc
    arrays: dict[str, np.ndarray] = {}
    with archive:
        for key in (*REQUIRED_KEYS, *OPTIONAL_KEYS):
            if key not in archive.files:
                if key in REQUIRED_KEYS:
                    raise SmplxModelError(f"{path}: field '{key}' is missing. {DOWNLOAD_HINT}")
                continue
            try:
                arrays[key] = archive[key]
            except ValueError as exc:  # object array: would need pickle
                raise SmplxModelError(f"{path}: field '{key}' is a pickled object array; refusing to load") from exc
    _validate(path, arrays)
    return arrays


def _validate(path: Path, a: dict[str, np.ndarray]) -> None:
    for key, ndim in REQUIRED_KEYS.items():
        if a[key].ndim != ndim:
            raise SmplxModelError(f"{path}: field '{key}' has {a[key].ndim} dimensions, expected {ndim}")
    n_vertices = a["v_template"].shape[0]
    checks = {
        "v_template": a["v_template"].shape[1] == 3,
        "weights": a["weights"].shape == (n_vertices, N_JOINTS),
        "J_regressor": a["J_regressor"].shape == (N_JOINTS, n_vertices),
        "kintree_table": a["kintree_table"].shape == (2, N_JOINTS),
        "shapedirs": a["shapedirs"].shape[:2] == (n_vertices, 3),
        "posedirs": a["posedirs"].shape == (n_vertices, 3, 9 * (N_JOINTS - 1)),
        "f": a["f"].shape[1] == 3 and int(a["f"].max()) < n_vertices and int(a["f"].min()) >= 0,
        "hands_meanl": a["hands_meanl"].shape == (45,),
        "hands_meanr": a["hands_meanr"].shape == (45,),
    }
    for key, ok in checks.items():
        if not ok:
            raise SmplxModelError(f"{path}: field '{key}' has shape {a[key].shape}, not the SMPL-X layout")
    if not np.allclose(a["weights"].sum(1), 1.0, atol=1e-4):
        raise SmplxModelError(f"{path}: field 'weights' rows do not sum to 1")
    parents = a["kintree_table"][0].astype(np.int64)
    if any(not 0 <= parents[i] < i for i in range(1, N_JOINTS)):
        raise SmplxModelError(f"{path}: field 'kintree_table' is not a tree ordered parent-before-child")
    for key, value in a.items():
        if not np.isfinite(value).all():
            raise SmplxModelError(f"{path}: field '{key}' has non-finite values")


class SmplxBody(BodyModel):
    """SMPL-X: full body via ``smplx.SMPLX``; fast path via the shared rig code."""

    name = "smplx"

    def __init__(
        self,
        model_dir: str | Path | None,
        gender: str = "neutral",
        num_betas: int = 10,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        import smplx

        self.gender = gender
        self.path = resolve_model_file(model_dir, gender)
        arrays = read_model_arrays(self.path)
        self.dtype = dtype
        self.num_betas = min(num_betas, arrays["shapedirs"].shape[-1])
        with tempfile.TemporaryDirectory() as tmp:  # smplx opens with allow_pickle=True: give it clean arrays
            clean = Path(tmp) / f"SMPLX_{gender.upper()}.npz"
            np.savez(clean, **arrays)
            self.model = smplx.SMPLX(
                str(clean),
                ext="npz",
                gender=gender,
                use_pca=False,
                flat_hand_mean=True,
                num_betas=self.num_betas,
                use_face_contour=False,
                dtype=dtype,
            )
        self.digest = sha256_file(self.path, chars=16)
        self.model_id = f"smplx-{gender}-{self.digest}"
        self.v_template = torch.as_tensor(arrays["v_template"], dtype=torch.float64)
        self.shapedirs = torch.as_tensor(arrays["shapedirs"][..., : self.num_betas], dtype=torch.float64)
        self.posedirs = torch.as_tensor(arrays["posedirs"], dtype=torch.float64)
        self.J_regressor = torch.as_tensor(arrays["J_regressor"], dtype=torch.float64)
        self.weights = torch.as_tensor(arrays["weights"], dtype=torch.float64)
        self.faces = arrays["f"].astype(np.int64)
        self.n_vertices = int(self.v_template.shape[0])
        self.parents = [-1] + [int(p) for p in arrays["kintree_table"][0, 1:]]
        self.joint_names = [f"joint{i}" for i in range(N_JOINTS)]
        self._hands_mean = {"left": arrays["hands_meanl"], "right": arrays["hands_meanr"]}
        self.finger_limits = hand_assets.finger_limits().to(dtype)
        per_side = self._cached_hand_assets()
        self.hands = tuple(self._hand_spec(side, per_side[side]) for side in HANDS)
        self.finger_frames = self._finger_frames().to(dtype)

    # -- joints ------------------------------------------------------------------------
    def arm_joints(self, side: str) -> ArmJoints:
        chain = (SHOULDER[side], ELBOW[side], WRIST[side])
        return ArmJoints(side, chain[0], chain[1], chain[2], chain, chain[:2])

    def body_joints(self) -> np.ndarray:
        """Joints 1-24: the 21 body joints, jaw and eyes (the paper's 24-joint body input)."""
        return np.arange(1, 25, dtype=np.int64)

    # -- shape ---------------------------------------------------------------------------
    @property
    def shape_dim(self) -> int:
        return self.num_betas

    def default_shape(self) -> torch.Tensor:
        return torch.zeros(self.num_betas, dtype=self.dtype)

    def _rest_vertices(self, shape: torch.Tensor) -> torch.Tensor:
        """(V, 3) shaped template (float64)."""
        betas = torch.as_tensor(shape, dtype=torch.float64).reshape(-1)
        if betas.numel() != self.num_betas:
            raise ValueError(f"SMPL-X shape must have {self.num_betas} betas, got {betas.numel()}")
        return self.v_template + (self.shapedirs @ betas)

    def _rest_joints(self, shape: torch.Tensor) -> torch.Tensor:
        return self.J_regressor @ self._rest_vertices(shape)

    # -- hands ---------------------------------------------------------------------------
    def _hand_spec(self, side: str, assets: dict[str, np.ndarray]) -> HandSpec:
        fingers = canonical_finger_joints(side)
        return HandSpec(side=side, wrist=WRIST[side], middle_base=int(fingers[6]), finger_joints=fingers, **assets)

    def _cached_hand_assets(self) -> dict[str, dict[str, np.ndarray]]:
        path = cache_dir() / "grip" / f"smplx_hands_v{hand_assets.ASSET_VERSION}_{self.model_id}.json"
        if path.is_file():
            return hand_assets.load_assets(path, self.model_id, self.n_vertices)
        per_side = self.build_hand_assets()
        hand_assets.save_assets(path, self.model_id, self.n_vertices, per_side)
        return per_side

    def build_hand_assets(self) -> dict[str, dict[str, np.ndarray]]:
        """Derive the hand assets from the template (flat hand, zero betas)."""
        vertices = self.v_template.numpy()
        joints = self._rest_joints(self.default_shape()).numpy()
        per_side = {}
        for side in HANDS:
            fingers = canonical_finger_joints(side)
            per_side[side] = hand_assets.build_hand_assets(
                vertices,
                self.faces,
                self.weights.numpy(),
                self._descendants(WRIST[side]),
                fingers,
                WRIST[side],
                int(fingers[6]),
                joints,
                side,
            )
        return per_side

    def _finger_frames(self) -> torch.Tensor:
        """(2, 15, 3, 3) columns (flexion, bone, volar) axes from the rest geometry.

        Left-hand frames are (x, -y, -z), so that equal angles on both hands give
        mirror-image hands (a mirror flips the sense of twist and abduction).
        """
        joints = self._rest_joints(self.default_shape()).numpy()
        vertices = self.v_template.numpy()
        frames = []
        for hand in self.hands:
            fingers = hand.finger_joints
            _, _, volar = hand_assets.palm_frame(
                joints, hand.side, hand.wrist, hand.middle_base, int(fingers[3]), int(fingers[12])
            )
            per_joint = []
            for f in range(5):
                chain = [joints[fingers[3 * f + k]] for k in range(3)] + [vertices[hand.fingertip_vertices[f]]]
                for k in range(3):
                    y = chain[k + 1] - chain[k]
                    y /= np.linalg.norm(y)
                    z = volar - y * (volar @ y)
                    z /= np.linalg.norm(z)
                    sign = 1.0 if hand.side == "right" else -1.0
                    per_joint.append(np.column_stack([np.cross(y, z), sign * y, sign * z]))
            frames.append(np.stack(per_joint))
        return torch.tensor(np.stack(frames))

    def mean_hand(self) -> torch.Tensor:
        out = []
        for side in HANDS:
            rotvec = torch.as_tensor(self._hands_mean[side], dtype=self.dtype).reshape(15, 3)
            order = canonical_finger_joints(side) - HAND_START[side]
            out.append(axis_angle_to_matrix(rotvec[torch.as_tensor(order)]))
        return torch.stack(out)

    # -- full body -----------------------------------------------------------------------
    def forward(self, shape: torch.Tensor, rotations: torch.Tensor, translation: torch.Tensor) -> BodyOutput:
        batch = rotations.shape[0]
        aa = matrix_to_axis_angle(rotations.to(self.dtype)).reshape(batch, N_JOINTS * 3)
        betas = torch.as_tensor(shape, dtype=self.dtype).reshape(1, -1).expand(batch, -1)
        zeros = torch.zeros(batch, self.model.num_expression_coeffs, dtype=self.dtype)
        out = self.model(
            betas=betas,
            global_orient=aa[:, :3],
            body_pose=aa[:, 3:66],
            jaw_pose=aa[:, 66:69],
            leye_pose=aa[:, 69:72],
            reye_pose=aa[:, 72:75],
            left_hand_pose=aa[:, 75:120],
            right_hand_pose=aa[:, 120:165],
            expression=zeros,
            transl=translation.to(self.dtype),
        )
        return BodyOutput(vertices=out.vertices, joints=out.joints[:, :N_JOINTS])

    # -- fast-path ingredients ----------------------------------------------------------
    def rig(self, shape: torch.Tensor) -> Rig:
        """``L_c = [I | j_c - j_p]``, root ``[I | j_0]``; bind poses ``[I | j_c]``."""
        joints = self._rest_joints(shape)
        parent = torch.tensor([max(p, 0) for p in self.parents])
        offsets = joints - joints[parent]
        offsets[0] = joints[0]
        eye = torch.eye(3, dtype=torch.float64).expand(N_JOINTS, 3, 3)
        return Rig(self.parents, rigid(eye, offsets), rigid(eye, -joints))

    def skinned_points(self, shape: torch.Tensor, vertex_ids: np.ndarray) -> SkinnedPoints:
        ids = torch.as_tensor(np.asarray(vertex_ids), dtype=torch.long)
        points = SkinnedPoints.from_dense(self._rest_vertices(shape)[ids], self.weights[ids])
        points.posedirs = self.posedirs[ids]
        return points

    def pose_feature(self, rotations: torch.Tensor) -> torch.Tensor:
        """(B, 55, 3, 3) -> (B, 486): SMPL-X's pose-corrective input ``R_j - I`` for j >= 1."""
        eye = torch.eye(3, dtype=rotations.dtype)
        return (rotations[:, 1:] - eye).reshape(rotations.shape[0], -1)
