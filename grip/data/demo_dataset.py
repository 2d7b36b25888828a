"""A synth output folder as a generic-format dataset (docs/generic_format.md): the shipped demo data.

``write_generic_dataset(synth_dir, out, made_with)`` reads every canonical sequence
under ``synth_dir/sequences/<split>/<id>.h5`` and writes

* ``out/<id>.npz``: the generic fields (the INPUT hands in ``pose``, the ground truth
  in ``hands_gt``, ``split`` from the provenance), arrays with the dtypes the
  canonical file holds, so reading the folder with ``GenericAdapter`` gives the
  same arrays bit for bit;
* ``out/meshes/<object>.ply``: the object meshes, byte copies of the synth folder's;
* ``out/README.md``: the sequences (id, object, split, frames, grasping hands), how
  the data was made (``made_with``) and the total size.

The output is deterministic: the same input gives the same bytes (``grip.files.write_npz``
writes the zip itself with the members in a fixed order, a fixed date and a fixed "made on" system). The folder is built
beside ``out`` and renamed into place.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from grip.data.adapters.base import is_safe_id, sequence_path
from grip.data.adapters.generic import FIELDS, SPLITS
from grip.data.sequence import Sequence, read_sequence
from grip.files import sha256_file, write_npz

FIELD_ORDER = tuple(f for f in FIELDS if f != "object_rotvec")  # rotations as matrices


def write_generic_dataset(synth_dir: Path, out: Path, made_with: str) -> list[Path]:
    """Write the generic dataset of a synth folder to ``out`` (absent or empty); the files written, sorted.

    ``made_with``: one line for the README (e.g. the synth config path and seed).
    ``ValueError`` for an empty synth folder, a sequence id found twice, an object id
    that is not a plain name, a split the generic format does not accept, a missing
    mesh, a mesh whose digest differs from the sequence's, or one object with two meshes.
    """
    synth_dir, out = Path(synth_dir), Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out}: exists and is not an empty folder; remove it first")
    sequences = _read_synth(synth_dir)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        meshes = _copy_meshes(sequences, tmp / "meshes")
        for seq, _ in sequences:
            target = sequence_path(tmp, seq.sequence_id, ".npz")
            mesh = Path(os.path.relpath(meshes[seq.object_id], target.parent)).as_posix()  # meshes/<object>.ply
            write_npz(target, generic_arrays(seq, mesh))
        (tmp / "README.md").write_text(readme(sequences, made_with, _total_bytes(tmp)), encoding="utf-8")
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return sorted(p for p in out.rglob("*") if p.is_file())


def _read_synth(synth_dir: Path) -> list[tuple[Sequence, Path]]:
    """(sequence, its file) for every ``sequences/<split>/*.h5``, sorted by id; ids, objects and splits checked."""
    files = sorted((synth_dir / "sequences").glob("*/*.h5"))
    if not files:
        raise ValueError(f"{synth_dir}: no canonical sequences under sequences/<split>/")
    by_id: dict[str, tuple[Sequence, Path]] = {}
    for path in files:
        seq = read_sequence(path)
        if not is_safe_id(seq.object_id) or "/" in seq.object_id:
            raise ValueError(f"{path}: field 'object/id': {seq.object_id!r} is not a plain name")
        if seq.provenance.get("split", SPLITS[0]) not in SPLITS:
            raise ValueError(f"{path}: field 'provenance_split': {seq.provenance['split']!r} is not one of {SPLITS}")
        if seq.sequence_id in by_id:
            raise ValueError(f"{path}: sequence id {seq.sequence_id!r} is also {by_id[seq.sequence_id][1]}")
        by_id[seq.sequence_id] = (seq, path)
    return [by_id[key] for key in sorted(by_id)]


def _copy_meshes(sequences: list[tuple[Sequence, Path]], folder: Path) -> dict[str, Path]:
    """object id -> its mesh copied to ``folder/<object><suffix>``; each checked against the sequences' digest."""
    copied: dict[str, Path] = {}
    for seq, path in sequences:
        source = (path.parent / seq.object_mesh).resolve()
        if not source.is_file():
            raise ValueError(f"{path}: field 'object/mesh': {str(source)!r} does not exist")
        if sha256_file(source, chars=16) != seq.object_mesh_sha256:
            raise ValueError(f"{path}: field 'object/mesh_sha256': does not match {source}")
        if seq.object_id in copied:
            if sha256_file(copied[seq.object_id], chars=16) != seq.object_mesh_sha256:
                raise ValueError(f"{path}: field 'object/id': {seq.object_id!r} has another mesh in another sequence")
            continue
        target = folder / f"{seq.object_id}{source.suffix}"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(source.read_bytes())
        copied[seq.object_id] = target
    return copied


def generic_arrays(seq: Sequence, mesh: str) -> dict[str, np.ndarray]:
    """The generic fields of ``seq`` as arrays (strings 0-d unicode), in ``FIELD_ORDER``; ``mesh`` is relative."""
    fields: dict[str, object] = {
        "body_model": seq.body_model,
        "gender": seq.gender,
        "shape": seq.shape,  # (S,)
        "fps": np.float64(seq.fps),
        "root_orient": seq.root_orient,  # (T, 3)
        "root_transl": seq.root_transl,  # (T, 3)
        "pose": seq.pose,  # (T, J-1, 3), the INPUT hands
        "object_id": seq.object_id,
        "object_mesh": mesh,
        "object_rotation": seq.object_rotation,  # (T, 3, 3)
        "object_transl": seq.object_transl,  # (T, 3)
        "hands_gt": seq.hands_gt,  # (T, 2, 15, 3)
        "contact": seq.contact,  # (T, 2)
        "phase": seq.phase,  # (T,)
        "split": seq.provenance.get("split"),
    }
    return {key: np.asarray(fields[key]) for key in FIELD_ORDER if fields[key] is not None}


def readme(sequences: list[tuple[Sequence, Path]], made_with: str, total_bytes: int) -> str:
    """The dataset's README.md: what it is, how it was made, one table row per sequence."""
    rows = [
        f"| `{seq.sequence_id}` | `{seq.object_id}` | {seq.provenance.get('split', '-')} | {seq.n_frames} | "
        f"{seq.provenance.get('grasping', '-').replace(',', ' + ')} |"
        for seq, _ in sequences
    ]
    inputs = sorted({seq.provenance.get("input_hands", "?") for seq, _ in sequences})
    return "\n".join(
        [
            "# grip demo dataset (generic format)",
            "",
            f"{len(sequences)} synthetic sequence{'s' * (len(sequences) != 1)} made by grip's synth engine, "
            "in the generic input format",
            "(docs/generic_format.md): one `.npz` per sequence, object meshes under `meshes/`. Use it with",
            "the `generic` adapter. `pose` holds the INPUT hands "
            f"({', '.join(inputs)}), `hands_gt` the generated ground truth.",
            "",
            f"Made with: {made_with}",
            "",
            f"Total size (sequences and meshes): {total_bytes} bytes.",
            "",
            "| sequence | object | split | frames | grasping hands |",
            "|---|---|---|---|---|",
            *rows,
            "",
        ]
    )


def _total_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
