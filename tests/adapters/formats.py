"""FORMAT FIXTURES: small files in each dataset's exact layout, filled with synthetic values.

None of this is dataset data: GRAB and InterCap are licensed and absent here. The
writers reproduce the documented layouts (GRAB: 0-d object arrays in an ``.npz``;
InterCap: pickled per-frame dicts; the generic ``.npz`` / HDF5 format) so the
adapters, their error paths and the fuzz tests run on files shaped like the real ones.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from grip.body.smplx_backend import read_model_arrays

BOX_VERTICES = np.array(
    [[x, y, z] for x in (-0.03, 0.03) for y in (-0.04, 0.04) for z in (-0.05, 0.05)], dtype=np.float64
)
BOX_FACES = np.array(
    [
        *([0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]),
        *([2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]),
    ]
)
# SMPL-X hand order (index, middle, pinky, ring, thumb) -> canonical (thumb, index, middle, ring, pinky), per hand.
SMPLX_TO_CANONICAL = [12, 13, 14, 0, 1, 2, 3, 4, 5, 9, 10, 11, 6, 7, 8]


def write_box_ply(path: Path) -> Path:
    """A small closed box mesh as ASCII PLY (the object meshes of the fixtures)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ["ply", "format ascii 1.0", f"element vertex {len(BOX_VERTICES)}", "property float x"]
    lines += ["property float y", "property float z", f"element face {len(BOX_FACES)}"]
    lines += ["property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(f"{c:.6f}" for c in v) for v in BOX_VERTICES]
    lines += ["3 " + " ".join(str(i) for i in f) for f in BOX_FACES]
    path.write_text("\n".join(lines) + "\n")
    return path


def rotvecs(rng: np.random.Generator, *shape: int, scale: float = 0.8) -> np.ndarray:
    """Random axis-angles (*shape, 3) with angles below ``scale * sqrt(3)``."""
    return rng.uniform(-scale, scale, (*shape, 3))


# -- SMPL-X model copy -------------------------------------------------------------------------------------------------
def smplx_with_random_hand_pca(src_dir: Path, out_dir: Path, gender: str = "male", seed: int = 7) -> Path:
    """A copy of the SMPL-X FORMAT FIXTURE with a random orthonormal hand PCA basis (rows = components)."""
    arrays = read_model_arrays(src_dir / "SMPLX_NEUTRAL.npz")
    rng = np.random.default_rng(seed)
    for side in ("l", "r"):
        q, _ = np.linalg.qr(rng.standard_normal((45, 45)))
        arrays[f"hands_components{side}"] = q.T
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"SMPLX_{gender.upper()}.npz"
    np.savez_compressed(path, **arrays)
    return path


# -- GRAB --------------------------------------------------------------------------------------------------------------
def grab_record(
    n_frames: int = 17,
    n_comps: int = 24,
    seed: int = 0,
    obj: str = "mug",
    sbj: str = "s1",
    gender: str = "male",
    n_body_verts: int = 30,
    n_obj_verts: int = 20,
) -> dict[str, Any]:
    """The content of one GRAB sequence file (python objects, GRAB's key layout), synthetic values."""
    rng = np.random.default_rng(seed)
    t = n_frames
    params = {
        "transl": rng.normal(0, 0.5, (t, 3)),
        "global_orient": rotvecs(rng, t).reshape(t, 3),
        "body_pose": rotvecs(rng, t, 21, scale=0.4).reshape(t, 63),
        "jaw_pose": rotvecs(rng, t, scale=0.1),
        "leye_pose": rotvecs(rng, t, scale=0.1),
        "reye_pose": rotvecs(rng, t, scale=0.1),
        "left_hand_pose": rng.normal(0, 0.5, (t, n_comps)),
        "right_hand_pose": rng.normal(0, 0.5, (t, n_comps)),
        "expression": rng.normal(0, 0.1, (t, 10)),
    }
    contact_object = np.zeros((t, n_obj_verts), dtype=np.int64)
    contact_object[t // 3 :, 0] = 41  # right index finger from a third in
    contact_object[t // 2 :, 1] = 21  # left palm from half way
    contact_object[0, 2] = 7  # a body part that is not a hand
    return {
        "gender": gender,
        "sbj_id": sbj,
        "obj_name": obj,
        "motion_intent": "drink",
        "framerate": 120.0,
        "n_frames": t,
        "n_comps": n_comps,
        "body": {"params": params, "vtemp": f"tools/subject_meshes/{gender}/{sbj}.ply"},
        "lhand": {"params": {"global_orient": rotvecs(rng, t)}, "vtemp": f"tools/subject_meshes/{gender}/{sbj}_lhand"},
        "rhand": {"params": {"global_orient": rotvecs(rng, t)}, "vtemp": f"tools/subject_meshes/{gender}/{sbj}_rhand"},
        "object": {
            "params": {"transl": rng.normal(0, 0.5, (t, 3)), "global_orient": rotvecs(rng, t, scale=1.5)},
            "object_mesh": f"tools/object_meshes/contact_meshes/{obj}.ply",
        },
        "table": {"params": {"transl": np.zeros((t, 3)), "global_orient": np.zeros((t, 3))}},
        "contact": {"body": np.zeros((t, n_body_verts), dtype=np.int64), "object": contact_object},
    }


def add_fullpose(record: dict[str, Any], components: dict[str, np.ndarray], means: dict[str, np.ndarray]) -> None:
    """``body.params.fullpose`` (T, 165) as GRAB stores it: hands absolute (PCA + mean)."""
    p = record["body"]["params"]
    k = p["left_hand_pose"].shape[1]
    hands = [p[f"{s}_hand_pose"] @ components[s][:k] + means[s] for s in ("left", "right")]
    parts = [p["global_orient"], p["body_pose"], p["jaw_pose"], p["leye_pose"], p["reye_pose"], *hands]
    p["fullpose"] = np.concatenate(parts, axis=1)


def write_grab_npz(path: Path, record: dict[str, Any], object_scalars: bool = True) -> Path:
    """``np.savez`` of the record: dicts become 0-d object arrays (pickled), as in GRAB's files.

    ``object_scalars``: strings and numbers as 0-d object arrays too (else as plain 0-d arrays).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for key, value in record.items():
        if isinstance(value, dict) or object_scalars:
            holder = np.empty((), dtype=object)
            holder[()] = value
            arrays[key] = holder
        else:
            arrays[key] = np.asarray(value)
    np.savez(path, **arrays)
    return path


def write_grab_tree(
    root: Path, record: dict[str, Any], name: str = "mug_drink_1", betas: np.ndarray | None = None
) -> Path:
    """``root/grab/<sbj>/<name>.npz`` plus the object mesh and (optionally) the subject's betas."""
    npz = write_grab_npz(root / "grab" / record["sbj_id"] / f"{name}.npz", record)
    write_box_ply(root / "tools" / "object_meshes" / "contact_meshes" / f"{record['obj_name']}.ply")
    if betas is not None:
        folder = root / "tools" / "subject_meshes" / record["gender"]
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / f"{record['sbj_id']}_betas.npy", betas)
    return npz


# -- InterCap ----------------------------------------------------------------------------------------------------------
def intercap_frames(
    n_frames: int = 9, n_comps: int = 12, seed: int = 0
) -> tuple[list[dict[str, np.ndarray]], dict[str, np.ndarray]]:
    """(res_1 content: per-frame dicts of (1, n) arrays, res_2 content: ob_pose / ob_trans (T, 3))."""
    rng = np.random.default_rng(seed)
    betas = rng.normal(0, 1, (1, 10))
    frames = []
    for _ in range(n_frames):
        frames.append(
            {
                "transl": rng.normal(0, 0.5, (1, 3)),
                "global_orient": rotvecs(rng, 1),
                "body_pose": rotvecs(rng, 1, 21, scale=0.4).reshape(1, 63),
                "left_hand_pose": rng.normal(0, 0.5, (1, n_comps)),
                "right_hand_pose": rng.normal(0, 0.5, (1, n_comps)),
                "betas": betas.copy(),
                "jaw_pose": rotvecs(rng, 1, scale=0.1),
                "leye_pose": rotvecs(rng, 1, scale=0.1),
                "reye_pose": rotvecs(rng, 1, scale=0.1),
                "expression": rng.normal(0, 0.1, (1, 10)),
            }
        )
    objects = {"ob_pose": rotvecs(rng, n_frames, scale=1.5), "ob_trans": rng.normal(0, 0.5, (n_frames, 3))}
    return frames, objects


def write_intercap_segment(
    root: Path, frames: Any, objects: Any, subject: str = "01", number: str = "01", segment: int = 0
) -> Path:
    """``root/Res/<subject>/<number>/Seg_<k>/res_1.pkl, res_2.pkl`` and ``root/objs/<number>.ply``."""
    folder = root / "Res" / subject / number / f"Seg_{segment}"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "res_1.pkl", "wb") as fh:
        pickle.dump(frames, fh, protocol=2)
    if objects is not None:
        with open(folder / "res_2.pkl", "wb") as fh:
            pickle.dump(objects, fh, protocol=2)
    else:
        (folder / "res_2.pkl").unlink(missing_ok=True)
    write_box_ply(root / "objs" / f"{number}.ply")
    return folder


# -- generic -----------------------------------------------------------------------------------------------------------
def generic_fields(
    n_frames: int = 12, body_model: str = "smplx", seed: int = 0, rotvec: bool = False, optional: bool = True
) -> dict[str, Any]:
    """The fields of one generic-format sequence (docs/generic_format.md), synthetic values."""
    import roma
    import torch

    rng = np.random.default_rng(seed)
    n_joints = {"anny": 104, "smplx": 55}[body_model]
    object_rotvec = rotvecs(rng, n_frames, scale=1.5)
    fields: dict[str, Any] = {
        "body_model": body_model,
        "gender": "neutral",
        "shape": rng.normal(0, 1, 10 if body_model == "smplx" else 6),
        "fps": 30.0,
        "root_orient": rotvecs(rng, n_frames),
        "root_transl": rng.normal(0, 0.5, (n_frames, 3)),
        "pose": rotvecs(rng, n_frames, n_joints - 1, scale=0.4),
        "object_id": "box",
        "object_mesh": "box.ply",
        "object_transl": rng.normal(0, 0.5, (n_frames, 3)),
    }
    if rotvec:
        fields["object_rotvec"] = object_rotvec
    else:
        fields["object_rotation"] = roma.rotvec_to_rotmat(torch.as_tensor(object_rotvec)).numpy()
    if optional:
        fields["hands_gt"] = rotvecs(rng, n_frames, 2, 15, scale=0.5)
        fields["contact"] = rng.uniform(size=(n_frames, 2)) > 0.5
        fields["phase"] = rng.integers(0, 6, n_frames).astype(np.int8)
    return fields


def write_generic(path: Path, fields: dict[str, Any], lenient: bool = False) -> Path:
    """The fields as ``.npz`` (``np.savez``) or HDF5 (root datasets; strings and fps as attributes).

    ``lenient``: skip values HDF5 cannot store (the fuzz tests' mutated objects) instead of raising.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        np.savez(path, **fields)
        return path
    with h5py.File(path, "w") as f:
        for key, value in fields.items():
            if value is None:
                continue
            try:
                if isinstance(value, str | float | int) and not isinstance(value, bool):
                    f.attrs[key] = value
                elif isinstance(value, np.ndarray) and value.dtype.kind == "U":
                    f.create_dataset(key, data=np.char.encode(value, "utf-8"))
                else:
                    f.create_dataset(key, data=value)
            except (TypeError, ValueError):
                if not lenient:
                    raise
    return path


# -- mutations for the fuzz tests ---------------------------------------------------------------------------------
MUTATIONS = (
    "none",
    "text",
    "number",
    "bool",
    "empty",
    "nan",
    "inf",
    "drop_frames",
    "extra_axis",
    "flatten",
    "as_text",
    "as_object",
    "as_bool",
    "as_complex",
    "as_int",
    "transpose",
    "huge",
    "list",
    "dict",
)


def mutate_value(data: Any, value: Any) -> Any:
    """One drawn corruption of ``value`` (``data``: hypothesis' ``st.data()`` object)."""
    from hypothesis import strategies as st

    op = data.draw(st.sampled_from(MUTATIONS), label="mutation")
    array = value if isinstance(value, np.ndarray) else None
    if op == "none":
        return None
    if op == "text":
        return data.draw(st.sampled_from(["", "x", "../../etc/passwd", "/abs/mesh.ply", "mug", "male", "Seg_0"]))
    if op == "number":
        return data.draw(st.sampled_from([0, -1, 1, 3, 60.0, 25.0, 1e308, float("nan"), float("inf"), True]))
    if op == "bool":
        return True
    if op == "list":
        return array.tolist() if array is not None else [value, value]
    if op == "dict":
        return {"a": value}
    if array is None or array.dtype.kind not in "biufc":
        return np.zeros((data.draw(st.integers(0, 3), label="size"), 3))
    if op == "empty":
        return np.zeros((0, *array.shape[1:]), dtype=array.dtype)
    if op in ("nan", "inf"):
        out = np.real(array).astype(np.float64)
        if out.size:
            out.reshape(-1)[data.draw(st.integers(0, out.size - 1), label="index")] = np.nan if op == "nan" else -np.inf
        return out
    if op == "drop_frames":
        return array[: data.draw(st.integers(0, max(0, len(array) - 1)), label="frames")] if array.ndim else array
    if op == "extra_axis":
        return array[..., None]
    if op == "flatten":
        return array.reshape(-1)
    if op == "transpose":
        return array.T
    if op == "huge":
        return array * 1e200 if array.dtype.kind == "f" else array
    dtype = {"as_text": str, "as_object": object, "as_bool": bool, "as_complex": complex, "as_int": np.int64}[op]
    return array.astype(dtype)


def corrupt_file(data: Any, path: Path, flips: bool = True) -> None:
    """Maybe truncate ``path`` or flip some of its bytes (drawn)."""
    from hypothesis import strategies as st

    op = data.draw(st.sampled_from(["keep", "keep", "truncate", "flip"] if flips else ["keep", "keep", "truncate"]))
    if op == "keep":
        return
    raw = bytearray(path.read_bytes())
    if op == "truncate":
        path.write_bytes(bytes(raw[: data.draw(st.integers(0, max(0, len(raw) - 1)), label="cut")]))
        return
    for _ in range(data.draw(st.integers(1, 4), label="flips")):
        raw[data.draw(st.integers(0, len(raw) - 1), label="at")] ^= data.draw(st.integers(1, 255), label="xor")
    path.write_bytes(bytes(raw))


# -- the SMPL-X model folder the adapter tests use ------------------------------------------------------------------
_MODEL_COPIES: dict[str, Path] = {}


def random_pca_model_dir(smplx_dir: Path, tmp_path_factory: Any) -> Path:
    """A folder with ``SMPLX_MALE.npz``: the SMPL-X FORMAT FIXTURE with a random orthonormal hand PCA basis.

    Built once per session (several test modules ask for it).
    """
    key = str(smplx_dir)
    if key not in _MODEL_COPIES:
        _MODEL_COPIES[key] = tmp_path_factory.mktemp("smplx_random_hand_pca")
        smplx_with_random_hand_pca(Path(smplx_dir), _MODEL_COPIES[key], "male")
    return _MODEL_COPIES[key]


def hand_basis(model_dir: Path, gender: str = "male") -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(components, means) per side, read straight from the model file (independently of grip's code)."""
    with np.load(model_dir / f"SMPLX_{gender.upper()}.npz", allow_pickle=False) as f:
        components = {"left": f["hands_componentsl"], "right": f["hands_componentsr"]}
        means = {"left": f["hands_meanl"], "right": f["hands_meanr"]}
    return components, means


def leaf_paths(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Key paths of every node of nested dicts / lists (the dicts themselves included)."""
    out = [prefix] if prefix else []
    if isinstance(tree, dict):
        for key, value in tree.items():
            out += leaf_paths(value, (*prefix, key))
    elif isinstance(tree, list):
        for index, value in enumerate(tree):
            out += leaf_paths(value, (*prefix, index))
    return out


def set_path(tree: Any, path: tuple, value: Any) -> None:
    """``tree[p0][p1]... = value``; ``value is DELETE`` removes the entry."""
    node = tree
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        if isinstance(node, dict):
            node.pop(path[-1])
        else:
            node[path[-1]] = None
    else:
        node[path[-1]] = value


def get_path(tree: Any, path: tuple) -> Any:
    """``tree[p0][p1]...`` through dicts and lists only (``KeyError`` otherwise)."""
    node = tree
    for key in path:
        if not isinstance(node, dict | list):
            raise KeyError(key)
        node = node[key]
    return node


DELETE = object()
