"""Reliability: fuzzed inputs for every reader and the mesh cleaner, killed-and-resumed workflow runs, full disks.

``python -m bench reliability [--quick]``; the last line is JSON:

* ``fuzz_inputs`` / ``fuzz_unhandled``: mutated copies of valid files in each input format (generic ``.npz`` and
  HDF5, the canonical sequence file, GRAB, InterCap, BEHAVE, MoGaze) and mutated OBJ / PLY text for the mesh
  cleaner. Mutations are seeded-random (input ``i`` of format ``f`` comes from ``default_rng([SEED, f, i])``, so
  every input can be rebuilt from its number: ``python -m bench.reliability --reproduce FORMAT I``): fields
  removed, wrong dtype, wrong shape, NaN / Inf, huge values, empty arrays, zero frames, wrong string types, ids
  and paths with ``/`` or ``..``, repeated / reversed frames (BEHAVE's ``frame_times``), HDF5 external links,
  virtual datasets, external storage, soft links, groups for datasets, oversized declared datasets, and byte
  flips / truncation of the written file. Each input is read with its reader (``get_adapter(...).read`` and the
  generic listing, ``read_sequence`` / ``read_sequence_id`` and the workflow's canonical table, MoGaze's
  ``load_recording`` (its parsing and checks; the body fit runs on 3 % of the inputs), ``clean_mesh``) and
  classified: *accepted* (then ``validate_sequence`` and ``write_sequence`` must take it), *clear* (one of the
  project's errors, naming the file) or *unhandled* (any other exception, a project error whose message does
  not name the file, an accepted result that fails validation, a crash or a hang of over ``HANG_S``).
  ``fuzz_by_format`` breaks the counts down, ``fuzz_unhandled_cases`` lists every distinct (format, kind,
  exception type, innermost frame in grip/) with its count and one example input.
  The inputs run in a worker process (``python -m bench.reliability --worker``, restarted after a crash, with a
  6 GiB address-space limit: an input that makes a reader allocate more fails with ``MemoryError`` instead of
  exhausting the machine); those that may crash a C library (byte-flipped HDF5 files, every mesh) run in a
  forked child of it, so a segfault or an endless loop costs that input only.
* ``faults_tried`` / ``faults_identical_share``: a tiny workflow (tests/workflow/test_workflow.py's tiny config
  and weights, one 24-frame Anny demo sequence) run once to completion (the reference), then once per chosen
  stage from scratch in the same folder, SIGKILLed (the whole Snakemake process group) at a seeded-random point
  while that stage's job runs (20-90 % of its reference duration; sooner, up to 3 tries, when the job ended
  first), ``--unlock``-ed and finished with ``--rerun-incomplete``; the share of those runs whose every results
  file is byte-identical to the reference. ``fault_runs`` lists each run's differing files with the JSON keys /
  HDF5 objects and attributes / npz members that differ, and whether only wall-clock values do
  (``scripts/compare_results.py``'s ``equal_but_for_wall_clock``). The full run adds an uninterrupted repeat
  (stage ``null``): what differs there differs in any rerun.
* ``leftover_tmp_files``: files under ``results/`` whose name starts with ``.`` and contains ``tmp``, after every
  run above, plus those left by the disk-full runs: stage commands (``grip sensors``, ``grip predict-stage rnet``;
  the full run also prepare, clean-mesh, cnet, metrics, render, export) writing into a 64 KiB tmpfs with 8 KiB
  free (none when the outputs fit), mounted in a private mount namespace (``unshare -m``, ``-rm`` unprivileged;
  ``disk_full`` says "skipped: ..." when that fails), and each again into a read-only tmpfs (``read_only``).
  Each must exit with a one-line error (no traceback, no signal) and leave no temporary file;
  ``partial_outputs`` names the non-temporary files a failed command left.

``--quick``: 2,200 fuzz inputs instead of 10,600, and two stages (sensors, predict_hands) of a shorter target
(``results/wt/cnet/a.h5``) instead of eight stages of the whole DAG.

This benchmark imports the test suite's FORMAT FIXTURES and helpers (``tests.adapters.formats``,
``tests.adapters.test_behave.behave_content`` / ``write_behave``, ``tests.adapters.test_mogaze.recording_content``
/ ``write_recording``, ``tests.fixtures.smplx_format_fixture``, ``tests.workflow.run`` and
``tests.workflow.test_workflow``): run it from a checkout with ``tests/``. The SMPL-X format fixture models it
builds (half a minute) are kept in grip's cache (``reliability_smplx``).
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GRIP_DIR = ROOT / "grip"
SEED = 20261218
FORMATS = ("generic_npz", "generic_h5", "sequence", "grab", "intercap", "behave", "mogaze", "mesh")
FUZZ_COUNTS = {  # inputs per format: (quick, full)
    "generic_npz": (350, 1700),
    "generic_h5": (300, 1500),
    "sequence": (300, 1500),
    "grab": (300, 1400),
    "intercap": (300, 1400),
    "behave": (300, 1400),
    "mogaze": (300, 1400),
    "mesh": (50, 300),
}
HANG_S = 20.0  # an input still running after this long is a hang
MEMORY_LIMIT = 6 << 30  # the fuzz worker's address-space limit
BAD_IDS = ("../x", "a/../b", "/etc/passwd", "a//b", "", "..", "a b", "é", "x" * 201, "s1/ok_id")
TEXTS = ("", " ", "x", "../../etc/passwd", "/abs/mesh.ply", "a/b", "..", ".", "é", "a\x00b", "mug", "male")
TEXTS += ("female", "Seg_0", "x" * 5000, "C:\\x", "box.ply", "t0001.000")
NUMBERS = (0, -1, 1, 3, 60.0, 25.0, 0.001, 1e308, -1e308, float("nan"), float("inf"), float("-inf"), True)
NUMBERS += (2**63, -(2**62))
VALUE_OPS = (
    *("delete", "delete", "none", "text", "bytes", "number", "bool", "list", "dict", "set", "zero_d", "empty"),
    *("nan", "inf", "drop_frames", "repeat_frame", "reverse", "extra_axis", "flatten", "transpose", "scalar"),
    *("wider", "as_text", "as_bytes", "as_object", "as_bool", "as_complex", "as_int", "as_uint8", "as_float16"),
    *("huge", "negative", "big_int"),
)
H5_OPS = (
    *("external_link", "virtual", "external_storage", "soft_link", "dangling_link", "group", "compound"),
    *("vlen_text", "attr_array", "reference", "h5_empty", "declared_huge", "delete"),
)
CLEAR_NAMES = (
    "SequenceFormatError",
    "AdapterError",
    "UnsafePickleError",
    "PickleDataError",
    "SmplxModelError",
    "SmplhModelError",
    "MeshError",
)


# -- value mutations ---------------------------------------------------------------------------------------------------
def _pick(rng: np.random.Generator, items: tuple | list) -> Any:
    return items[int(rng.integers(len(items)))]


def mutate_value(rng: np.random.Generator, value: Any) -> tuple[Any, str]:
    """(mutated value or ``DELETE``, op name) for one drawn corruption of ``value``."""
    from tests.adapters.formats import DELETE

    op = _pick(rng, VALUE_OPS)
    array = value if isinstance(value, np.ndarray) else None
    if op == "delete":
        return DELETE, op
    if op == "none":
        return None, op
    if op == "text":
        return _pick(rng, TEXTS), op
    if op == "bytes":
        return _pick(rng, (b"", b"\xff\xfe\x00", b"box", b"mug")), op
    if op == "number":
        return _pick(rng, NUMBERS), op
    if op == "bool":
        return bool(rng.integers(2)), op
    if op == "list":
        return (array.tolist() if array is not None else [value, value]), op
    if op == "dict":
        return {"a": value}, op
    if op == "set":
        return {1, 2}, op
    if op == "zero_d":
        return np.asarray(_pick(rng, (0.0, "x", 7))), op
    if array is None or array.dtype.kind not in "biufcUS":
        return np.zeros((int(rng.integers(0, 4)), 3)), f"{op}->zeros"
    if op == "empty":
        return np.zeros((0, *array.shape[1:]), dtype=array.dtype), op
    if op in ("as_text", "as_bytes"):
        return array.astype(str if op == "as_text" else bytes), op
    if array.dtype.kind in "US":
        return np.asarray([_pick(rng, TEXTS)] * max(1, len(array) if array.ndim else 1)), f"{op}->texts"
    if op in ("nan", "inf"):
        out = np.real(array).astype(np.float64)
        if out.size:
            out.reshape(-1)[int(rng.integers(out.size))] = np.nan if op == "nan" else _pick(rng, (np.inf, -np.inf))
        return out, op
    if op == "drop_frames":
        return (array[: int(rng.integers(0, max(1, len(array))))] if array.ndim else array), op
    if op == "repeat_frame":
        out = array.copy()
        if out.ndim and len(out) > 1:
            k = int(rng.integers(1, len(out)))
            out[k] = out[k - 1]
        return out, op
    if op == "reverse":
        return (array[::-1].copy() if array.ndim else array), op
    if op == "extra_axis":
        return array[..., None], op
    if op == "flatten":
        return array.reshape(-1), op
    if op == "transpose":
        return array.T.copy(), op
    if op == "scalar":
        return (array.reshape(-1)[:1].reshape(()) if array.size else np.asarray(0.0)), op
    if op == "wider":
        return (np.concatenate([array, array[..., :1]], axis=-1) if array.ndim else array[None]), op
    if op == "huge":
        return (array * 1e200 if array.dtype.kind == "f" else array.astype(np.float64) * 1e300), op
    if op == "negative":
        return -np.abs(array.astype(np.float64)) - 1, op
    if op == "big_int":
        return np.full(array.shape, 2**62, dtype=np.int64), op
    dtype = {"as_object": object, "as_bool": bool, "as_complex": complex, "as_int": np.int64}.get(op)
    dtype = dtype or {"as_uint8": np.uint8, "as_float16": np.float16}[op]
    with np.errstate(all="ignore"):
        return array.astype(dtype), op


def storable(fields: Any) -> Any:
    """A dict's values that ``np.savez`` cannot make an array of (ragged lists...) wrapped in 0-d object arrays."""
    if not isinstance(fields, dict):
        return fields
    out = {}
    for key, value in fields.items():
        try:
            np.asanyarray(value)
            out[key] = value
        except ValueError:
            holder = np.empty((), dtype=object)
            holder[()] = value
            out[key] = holder
    return out


def _label(path: tuple) -> str:
    return ".".join(str(p) for p in path) or "<root>"


def mutate_tree(rng: np.random.Generator, tree: Any, n_max: int = 3) -> tuple[Any, list[str]]:
    """A deep copy of nested dicts / lists with 0..``n_max`` leaves (or subtrees) mutated; (tree, descriptions)."""
    from tests.adapters.formats import DELETE, get_path, leaf_paths, set_path

    tree, notes = copy.deepcopy(tree), []
    for _ in range(int(rng.integers(0, n_max + 1))):
        paths = leaf_paths(tree)
        if not paths:
            break
        path = _pick(rng, paths)
        try:
            value = get_path(tree, path)
        except (KeyError, IndexError, TypeError):
            continue
        new, op = mutate_value(rng, value)
        set_path(tree, path, new)
        notes.append(f"{_label(path)}={op}" if new is not DELETE else f"{_label(path)}=delete")
    return tree, notes


def corrupt_file(rng: np.random.Generator, path: Path, flip_share: float = 0.2) -> str:
    """Maybe truncate ``path`` or flip some of its bytes; the description ("" when kept)."""
    draw = rng.random()
    if draw >= 0.2 + flip_share or not path.is_file():
        return ""
    raw = bytearray(path.read_bytes())
    if draw < 0.2:
        cut = int(rng.integers(0, max(1, len(raw))))
        path.write_bytes(bytes(raw[:cut]))
        return f"{path.name}:truncate({cut}/{len(raw)})"
    n = int(rng.integers(1, 9))
    for _ in range(n):
        if raw:
            raw[int(rng.integers(len(raw)))] ^= int(rng.integers(1, 256))
    path.write_bytes(bytes(raw))
    return f"{path.name}:flip({n})"


# -- HDF5 structure mutations ------------------------------------------------------------------------------------------
def h5_structure(rng: np.random.Generator, path: Path, outside: Path) -> str:
    """One structural change to an HDF5 file: an object replaced by a link / view / storage outside the file, a
    group, an odd dtype... ``outside``: a folder holding ``other.h5`` (dataset ``data``) and ``raw.bin``."""
    import h5py

    op = _pick(rng, H5_OPS)
    with h5py.File(path, "r+") as f:
        names: list[str] = []
        f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        names += [f"{n}" for n in ("fps", "body_model", "object_id", "object_mesh") if n in f.attrs]
        name = _pick(rng, names) if names else "data"
        node = f.get(name) if name in f else None
        shape = node.shape if isinstance(node, h5py.Dataset) and node.shape else (4, 3)
        if name in f:
            del f[name]
        elif name in f.attrs:
            del f.attrs[name]
        if op == "external_link":
            f[name] = h5py.ExternalLink(str(outside / "other.h5"), "/data")
        elif op == "virtual":
            layout = h5py.VirtualLayout(shape=(4, 3), dtype="f8")
            layout[:] = h5py.VirtualSource(str(outside / "other.h5"), "data", shape=(4, 3))
            f.create_virtual_dataset(name, layout)
        elif op == "external_storage":
            f.create_dataset(
                name, shape=shape, dtype="f8", external=[(str(outside / "raw.bin"), 0, h5py.h5f.UNLIMITED)]
            )
        elif op == "soft_link":
            f[name] = h5py.SoftLink("/" + _pick(rng, names or ["x"]))
        elif op == "dangling_link":
            f[name] = h5py.SoftLink("/nowhere/at/all")
        elif op == "group":
            f.create_group(name)
        elif op == "compound":
            f.create_dataset(name, data=np.zeros(shape[:1], dtype=[("a", "f8"), ("b", "i4")]))
        elif op == "vlen_text":
            f.create_dataset(name, data=np.array(["a", "bb", "\u00e9"] * 2, dtype=object), dtype=h5py.string_dtype())
        elif op == "attr_array":
            f.attrs[name] = np.array(["a", "b"], dtype=h5py.string_dtype())
        elif op == "reference":
            f.create_dataset(name, data=[f.ref] * 3, dtype=h5py.ref_dtype)
        elif op == "h5_empty":
            f.create_dataset(name, data=h5py.Empty("f8"))
        elif op == "declared_huge":  # 8 GiB declared, nothing stored (chunked, never written)
            f.create_dataset(name, shape=(1 << 28, 4), dtype="f8", chunks=(1024, 4))
    return f"h5:{op}({name})"


def _outside_files(folder: Path) -> Path:
    import h5py

    folder.mkdir(parents=True, exist_ok=True)
    with h5py.File(folder / "other.h5", "w") as f:
        f.create_dataset("data", data=np.arange(12.0).reshape(4, 3))
    (folder / "raw.bin").write_bytes(np.arange(64.0).tobytes())
    return folder


# -- the inputs of each format -----------------------------------------------------------------------------------------
class FuzzInput:
    """One fuzzed input: what it is, the paths a clear error may name, and the steps that read it.

    ``steps``: (name, call, must_not_raise, check): ``call()`` reads the input; ``check(result)`` raises when an
    accepted result is invalid; ``must_not_raise`` marks readers that must never fail (listings).
    """

    def __init__(self, description: str, names: tuple[str, ...], steps: list[tuple]) -> None:
        self.description, self.names, self.steps = description, names, steps


class Env:
    """What every input of a worker shares: base contents, adapters, the SMPL-X format fixture models."""

    def __init__(self, work: Path, model_dir: Path) -> None:
        from grip.data.adapters import BehaveAdapter, GenericAdapter, GrabAdapter, InterCapAdapter, MogazeAdapter
        from grip.data.fit import FitConfig
        from tests.adapters.formats import add_fullpose, generic_fields, grab_record, hand_basis, intercap_frames
        from tests.adapters.test_behave import behave_content
        from tests.adapters.test_mogaze import recording_content

        self.work, self.model_dir = work, model_dir
        self.outside = _outside_files(work / "outside")
        self.generic_bases = [
            ("smplx", {**generic_fields(n_frames=5), "split": "test"}),
            ("smplx_rotvec", generic_fields(n_frames=5, rotvec=True, optional=False)),
            ("anny", generic_fields(n_frames=4, body_model="anny", optional=False)),
        ]
        self.generic = GenericAdapter()
        record = grab_record(n_frames=6, n_body_verts=3, n_obj_verts=4)
        add_fullpose(record, *hand_basis(model_dir))
        self.grab_base, self.grab = record, GrabAdapter(smplx_dir=model_dir)
        frames, objects = intercap_frames(n_frames=4)
        columns = {k: np.concatenate([f[k] for f in frames]) for k in frames[0]}
        self.intercap_bases = [("frames", {"frames": frames, "objects": objects})]
        self.intercap_bases.append(("columns", {"frames": columns, "objects": objects}))
        self.intercap = InterCapAdapter(smplx_dir=model_dir)
        self.behave_base = behave_content(n_frames=3)
        self.behave = BehaveAdapter(smplh_as_smplx=True, smplx_dir=model_dir, input_hands="keep")
        self.mogaze_base = recording_content(n_frames=5)
        self.mogaze = MogazeAdapter(fit=FitConfig(iterations=2, shape_iterations=2, shape_frames=2))
        self.sequence_base = self._sequence_base(work / "sequence_base")
        self.mesh_bases = _mesh_bases(work / "mesh_base")

    def _sequence_base(self, folder: Path) -> bytes:
        from grip.data.sequence import write_sequence
        from tests.adapters.formats import write_box_ply, write_generic

        write_box_ply(folder / "box.ply")
        seq = self.generic.read(write_generic(folder / "base.npz", self.generic_bases[0][1]))
        return write_sequence(seq, folder / "base.h5").read_bytes()


def _sequence_checks(folder: Path) -> Callable[[Any], None]:
    """The check of an accepted sequence: it validates and ``write_sequence`` stores it."""

    def check(seq: Any) -> None:
        from grip.data.sequence import validate_sequence, write_sequence

        validate_sequence(seq, "<accepted>")
        write_sequence(seq, folder / "accepted_out.h5")

    return check


def _generic_input(env: Env, rng: np.random.Generator, folder: Path, suffix: str) -> FuzzInput:
    from grip.data.adapters.generic import listed_fields
    from tests.adapters.formats import write_box_ply, write_generic

    base_name, base = _pick(rng, env.generic_bases)
    fields, notes = mutate_tree(rng, base)
    notes.insert(0, f"base={base_name}")
    if rng.random() < 0.05:
        fields["object_rotvec"] = np.zeros((5, 3))
        notes.append("object_rotvec added")
    write_box_ply(folder / "box.ply")
    path = write_generic(folder / f"fuzz{suffix}", storable(fields), lenient=True)
    if suffix == ".h5" and rng.random() < 0.35:
        notes.append(h5_structure(rng, path, env.outside))
    notes.append(corrupt_file(rng, path))
    sequence_id = None
    if rng.random() < 0.05:
        sequence_id = _pick(rng, BAD_IDS)
        notes.append(f"sequence_id={sequence_id!r}")

    def listed() -> dict:
        out = listed_fields(path)
        if set(out) - {"object_id", "object_mesh", "split"} or not all(isinstance(v, str) for v in out.values()):
            raise AssertionError(f"listed_fields returned {out!r}")
        return out

    steps = [("listed_fields", listed, True, None)]
    steps.append(("read", lambda: env.generic.read(path, sequence_id), False, _sequence_checks(folder)))
    return FuzzInput(_notes(notes), (str(path),), steps)


SEQUENCE_DATASETS = (
    "body/shape",
    "body/root_orient",
    "body/root_transl",
    "body/pose",
    "object/rotation",
    "object/transl",
    "hands_gt/finger_rotvec",
    "contact/in_contact",
    "contact/phase",
)
SEQUENCE_ATTRS = (
    *(("/", "schema"), ("/", "schema_version"), ("/", "sequence_id"), ("/", "fps"), ("/", "n_frames")),
    *(("/", "grip_version"), ("/", "provenance_source_file"), ("body", "model"), ("body", "gender")),
    *(("body", "n_joints"), ("object", "id"), ("object", "mesh"), ("object", "mesh_sha256")),
)


def _sequence_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    import h5py

    from grip.data.sequence import read_sequence, read_sequence_id
    from grip.workflow.dataset import _canonical_entries
    from tests.adapters.formats import DELETE

    path = folder / "data" / "fuzz.h5"
    path.parent.mkdir(parents=True)
    path.write_bytes(env.sequence_base)
    notes = []
    with h5py.File(path, "r+") as f:
        for _ in range(int(rng.integers(0, 4))):
            kind = rng.random()
            if kind < 0.45:
                name = _pick(rng, SEQUENCE_DATASETS)
                if name not in f:
                    continue
                new, op = mutate_value(rng, f[name][()])
                del f[name]
                notes.append(f"{name}={op}")
                if new is not DELETE and new is not None:
                    try:
                        f.create_dataset(name, data=new)
                    except (TypeError, ValueError):
                        notes[-1] += "(unstorable: removed)"
            elif kind < 0.9:
                group, key = _pick(rng, SEQUENCE_ATTRS)
                node = f.get(group)
                if node is None:
                    continue
                new, op = mutate_value(rng, node.attrs.get(key, ""))
                notes.append(f"{group}.attrs.{key}={op}")
                if key in node.attrs:
                    del node.attrs[key]
                if new is not DELETE and new is not None:
                    try:
                        node.attrs[key] = new
                    except (TypeError, ValueError):
                        notes[-1] += "(unstorable: removed)"
            else:
                group = _pick(rng, ("body", "object", "contact", "hands_gt"))
                if group in f:
                    del f[group]
                    if rng.random() < 0.5:
                        f.create_dataset(group, data=np.zeros(3))
                    notes.append(f"group {group} replaced")
    if rng.random() < 0.3:
        notes.append(h5_structure(rng, path, env.outside))
    notes.append(corrupt_file(rng, path))
    steps = [
        ("canonical_table", lambda: _canonical_entries(path.parent), True, None),
        ("read_sequence_id", lambda: read_sequence_id(path), False, None),
        ("read_sequence", lambda: read_sequence(path), False, _sequence_checks(folder)),
    ]
    return FuzzInput(_notes(notes), (str(path),), steps)


def _grab_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    from tests.adapters.formats import write_box_ply, write_grab_npz

    record, notes = mutate_tree(rng, env.grab_base)
    root = folder / "GRAB"
    write_box_ply(root / "tools" / "object_meshes" / "contact_meshes" / "mug.ply")
    scalars = bool(rng.integers(2))
    notes.append(f"object_scalars={scalars}")
    npz = write_grab_npz(root / "grab" / "s1" / "mug_drink_1.npz", record, object_scalars=scalars)
    names = [str(npz)]
    if rng.random() < 0.15:
        betas = root / "tools" / "subject_meshes" / "male" / "s1_betas.npy"
        betas.parent.mkdir(parents=True)
        value, op = mutate_value(rng, np.linspace(-1.0, 1.0, 10)[None])
        np.save(betas, np.asarray(value if isinstance(value, np.ndarray) else [1.0], dtype=None), allow_pickle=True)
        notes += [f"betas file={op}", corrupt_file(rng, betas)]
        names.append(str(betas))
    notes.append(corrupt_file(rng, npz))
    steps = [("read", lambda: env.grab.read(npz), False, _sequence_checks(folder))]
    return FuzzInput(_notes(notes), tuple(names), steps)


def _intercap_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    from tests.adapters.formats import write_intercap_segment

    base_name, base = _pick(rng, env.intercap_bases)
    content, notes = mutate_tree(rng, base)
    notes.insert(0, f"layout={base_name}")
    objects = content.get("objects") if isinstance(content, dict) else None
    if rng.random() < 0.1:
        objects = None
        notes.append("no res_2.pkl")
    frames = content.get("frames") if isinstance(content, dict) else content
    segment = write_intercap_segment(folder / "InterCap", frames, objects)
    target = _pick(rng, ("res_1.pkl", "res_2.pkl") if objects is not None else ("res_1.pkl",))
    notes.append(corrupt_file(rng, segment / target))
    steps = [("read", lambda: env.intercap.read(segment), False, _sequence_checks(folder))]
    return FuzzInput(_notes(notes), (str(segment),), steps)


INFO_JSON = ('{"gender": 3}', "[1, 2]", "not json", '{"gender": "robot"}', '{"gender": "female"}', "\xff")
BEHAVE_NAMES = ("Date01_Sub02_boxsmall_hand", "Date01_Sub02_.._hand", "x", "Date01_Sub02_stool_sit", "a b_c_boxsmall")


def _behave_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    from tests.adapters.test_behave import write_behave

    content, notes = mutate_tree(rng, env.behave_base)
    name = BEHAVE_NAMES[0] if rng.random() < 0.95 else _pick(rng, BEHAVE_NAMES[1:])
    if name != BEHAVE_NAMES[0]:
        notes.append(f"folder={name!r}")
    root = folder / "BEHAVE"
    if isinstance(content, dict):
        content = {key: storable(part) for key, part in content.items()}
    sequence = write_behave(root, content, name=name)
    template = root / "objects" / "boxsmall" / "boxsmall_f1000.ply"
    if rng.random() < 0.1:
        text, ops = mutate_mesh_text(rng, template.read_text())
        template.write_text(text, encoding="utf-8", errors="surrogateescape")
        notes.append("template:" + "+".join(ops))
    if rng.random() < 0.1:
        info = _pick(rng, INFO_JSON)
        (sequence / "info.json").write_text(info, encoding="utf-8")
        notes.append(f"info.json={info!r}")
    notes.append(corrupt_file(rng, sequence / _pick(rng, ("smpl_fit_all.npz", "object_fit_all.npz"))))
    steps = [("read", lambda: env.behave.read(sequence), False, _sequence_checks(folder))]
    return FuzzInput(_notes(notes), (str(sequence), str(template)), steps)


SCENES = ("<scene>", "", '<scene><body id="7" name="cup_red"/></scene>', "<scene><body/></scene>")


def _mogaze_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    from grip.data.adapters.mogaze import load_recording
    from tests.adapters.formats import write_box_ply
    from tests.adapters.test_mogaze import write_recording

    content, notes = mutate_tree(rng, env.mogaze_base)
    human, objects = write_recording(folder, content, lenient=True)
    write_box_ply(folder / "meshes" / "cup_red.ply")
    if rng.random() < 0.25:
        notes.append(h5_structure(rng, _pick(rng, (human, objects)), env.outside))
    scene = folder / "scene.xml"
    if rng.random() < 0.05:
        scene.write_text(_pick(rng, SCENES))
        notes.append("scene.xml")
    body = "cup_red" if rng.random() < 0.95 else _pick(rng, ("jug", "../cup_red", "body 7", ""))
    if body != "cup_red":
        notes.append(f"body={body!r}")
    notes.append(corrupt_file(rng, _pick(rng, (human, objects))))

    def check(rec: Any) -> None:
        if not (np.isfinite(rec.positions).all() and np.isfinite(rec.object_rotation).all()):
            raise AssertionError("accepted a recording with non-finite positions or rotations")
        if not np.allclose(np.linalg.det(rec.object_rotation), 1.0, atol=1e-6):
            raise AssertionError("accepted object rotations that are not rotations")

    steps = [("load_recording", lambda: load_recording(human, objects, body, scene), False, check)]
    if rng.random() < 0.03:  # the whole adapter (the body fit, a few iterations) on a few inputs
        notes.append("full read")

        def read() -> Any:
            env.mogaze._shapes.clear()
            return env.mogaze.read(human, body=body)

        steps.append(("read", read, False, _sequence_checks(folder)))
    return FuzzInput(_notes(notes), (str(human), str(objects), str(scene)), steps)


# -- meshes ------------------------------------------------------------------------------------------------------------
NUMBER_TOKENS = ("nan", "inf", "-inf", "1e308", "-0", "99999999999", "1e-320", "abc", "", "0x10", "1e39")
MESH_TEXT_OPS = (
    *("delete_line", "duplicate_line", "swap_lines", "number", "face_index", "short_face", "long_face"),
    *("degenerate", "header_count", "garbage_line", "empty", "header_only", "scale_up", "scale_down"),
)


def _mesh_bases(folder: Path) -> list[tuple[str, str, bytes]]:
    """(name, suffix, bytes): an OBJ box, an OBJ of two overlapping boxes, an ASCII and a binary PLY box."""
    import trimesh

    from tests.adapters.formats import BOX_FACES, BOX_VERTICES, write_box_ply

    def obj(parts: list[np.ndarray]) -> str:
        lines, offset = [], 0
        for k, verts in enumerate(parts):
            lines.append(f"o part{k}")
            lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
            lines += [f"f {a + 1 + offset} {b + 1 + offset} {c + 1 + offset}" for a, b, c in BOX_FACES]
            offset += len(verts)
        return "\n".join(lines) + "\n"

    ascii_ply = write_box_ply(folder / "box.ply").read_bytes()
    binary = trimesh.exchange.ply.export_ply(trimesh.Trimesh(BOX_VERTICES, BOX_FACES, process=False), "binary")
    return [
        ("obj_box", ".obj", obj([BOX_VERTICES]).encode()),
        ("obj_two_boxes", ".obj", obj([BOX_VERTICES, BOX_VERTICES + 0.02]).encode()),
        ("ply_ascii", ".ply", ascii_ply),
        ("ply_binary", ".ply", binary),
    ]


def mutate_mesh_text(rng: np.random.Generator, text: str) -> tuple[str, list[str]]:
    """1..3 line-level corruptions of an OBJ / ASCII PLY; (text, op names)."""
    lines, ops = text.splitlines(), []
    for _ in range(int(rng.integers(1, 4))):
        op = _pick(rng, MESH_TEXT_OPS)
        ops.append(op)
        if not lines:
            lines = [""]
        k = int(rng.integers(len(lines)))
        body = [i for i, line in enumerate(lines) if line[:2] in ("v ", "f ") or line[:1].isdigit() or line[:1] == "-"]
        if op == "delete_line":
            del lines[k]
        elif op == "duplicate_line":
            lines.insert(k, lines[k])
        elif op == "swap_lines":
            j = int(rng.integers(len(lines)))
            lines[k], lines[j] = lines[j], lines[k]
        elif op in ("number", "face_index", "short_face", "long_face") and body:
            i = _pick(rng, body)
            words = lines[i].split()
            if op == "number" and words:
                words[int(rng.integers(len(words)))] = _pick(rng, NUMBER_TOKENS)
            elif op == "face_index" and len(words) > 1:
                words[-1] = _pick(rng, ("999", "-999", "0", "-1", "4294967296", _past_end(lines)))
            elif op == "short_face":
                words = words[:3] if words[:1] == ["f"] else ["2", *words[1:3]]
            else:
                words = [*words, *words[1:]] if words[:1] == ["f"] else ["7", *words[1:], *words[1:]]
            lines[i] = " ".join(words)
        elif op == "degenerate":
            lines = [("v 0 0 0" if line.startswith("v ") else line) for line in lines]
            lines = [
                ("0 0 0" if i in body and len(line.split()) == 3 and "." in line else line)
                for i, line in enumerate(lines)
            ]
        elif op == "header_count":
            lines = [
                (
                    f"element vertex {int(rng.integers(0, 10 ** int(rng.integers(1, 10))))}"
                    if line.startswith("element vertex")
                    else line
                )
                for line in lines
            ]
        elif op == "garbage_line":
            lines.insert(k, "".join(chr(int(c)) for c in rng.integers(1, 0x2FF, int(rng.integers(1, 40)))))
        elif op == "empty":
            lines = []
        elif op == "header_only":
            lines = [line for line in lines if not (line[:2] in ("v ", "f ") or line[:1].isdigit() or line[:1] == "-")]
        elif op in ("scale_up", "scale_down"):
            factor = 1e7 if op == "scale_up" else 1e-9
            lines = [_scaled(line, factor) if i in body else line for i, line in enumerate(lines)]
    return "\n".join(lines) + "\n", ops


def _past_end(lines: list[str]) -> str:
    """The vertex index one past the last vertex (OBJ: 1-based, PLY: 0-based)."""
    declared = [line.split()[-1] for line in lines if line.startswith("element vertex")]
    if declared and declared[0].isdigit():
        return declared[0]
    return str(sum(line.startswith("v ") for line in lines) + 1)


def _scaled(line: str, factor: float) -> str:
    words = line.split()
    if words[:1] == ["v"]:
        return "v " + " ".join(f"{float(w) * factor:.9g}" for w in words[1:4])
    if len(words) == 3 and all(_is_float(w) for w in words):
        return " ".join(f"{float(w) * factor:.9g}" for w in words)
    return line


def _is_float(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _mesh_input(env: Env, rng: np.random.Generator, folder: Path) -> FuzzInput:
    from grip.mesh import clean_mesh, load_clean_mesh

    name, suffix, data = _pick(rng, env.mesh_bases)
    notes = [f"base={name}"]
    if name != "ply_binary" and rng.random() < 0.85:
        text, ops = mutate_mesh_text(rng, data.decode())
        data = text.encode("utf-8", "surrogateescape")
        notes.append("+".join(ops))
    if rng.random() < 0.05:
        suffix = _pick(rng, (".stl", ".off", ".OBJ", ".txt"))
        notes.append(f"suffix={suffix}")
    src = folder / f"mesh{suffix}"
    src.write_bytes(data)
    notes.append(corrupt_file(rng, src))
    out = folder / "out" / "clean.ply"

    def check(report: Any) -> None:
        mesh = load_clean_mesh(out)
        if len(mesh.faces) == 0:
            raise AssertionError("the cleaned mesh has no faces")
        if not np.isfinite(mesh.vertices).all():
            bad = mesh.vertices[~np.isfinite(mesh.vertices).all(1)]
            raise AssertionError(f"the cleaned mesh has non-finite vertices, e.g. {bad[:2].tolist()}")
        left = [p.name for p in out.parent.iterdir() if p.name != "clean.ply"]
        if left:
            raise AssertionError(f"files left next to the output: {left}")

    return FuzzInput(_notes(notes), (str(src),), [("clean_mesh", lambda: clean_mesh(src, out), False, check)])


def _notes(notes: list[str]) -> str:
    return "; ".join(n for n in notes if n) or "unchanged"


MAKERS: dict[str, Callable[[Env, np.random.Generator, Path], FuzzInput]] = {
    "generic_npz": lambda env, rng, folder: _generic_input(env, rng, folder, ".npz"),
    "generic_h5": lambda env, rng, folder: _generic_input(env, rng, folder, ".h5"),
    "sequence": _sequence_input,
    "grab": _grab_input,
    "intercap": _intercap_input,
    "behave": _behave_input,
    "mogaze": _mogaze_input,
    "mesh": _mesh_input,
}


# -- running inputs ----------------------------------------------------------------------------------------------------
class InputTimeout(BaseException):
    """An input ran past ``HANG_S`` (a BaseException: the readers' ``except Exception`` must not swallow it)."""


def _clear_types() -> tuple[type[BaseException], ...]:
    from grip.body.smplx_backend import SmplxModelError
    from grip.data.adapters.behave import SmplhModelError
    from grip.data.safe_pickle import PickleDataError, UnsafePickleError
    from grip.data.sequence import SequenceFormatError
    from grip.mesh.cleaned import MeshError

    return (SequenceFormatError, UnsafePickleError, PickleDataError, SmplxModelError, SmplhModelError, MeshError)


def _frame(frame: traceback.FrameSummary | None) -> str:
    if frame is None:
        return "?"
    path = Path(frame.filename)
    for base in (ROOT, Path(np.__file__).parents[1]):
        if path.is_relative_to(base):
            path = path.relative_to(base)
            break
    return f"{path}:{frame.lineno} {frame.name}"


def _where(exc: BaseException) -> tuple[str, str]:
    """(innermost frame in grip/, innermost frame) of an exception's traceback."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if Path(f.filename).resolve().is_relative_to(GRIP_DIR)]
    return _frame(ours[-1] if ours else None), _frame(frames[-1] if frames else None)


def _unhandled(step: str, kind: str, exc: BaseException) -> dict[str, Any]:
    ours, inner = _where(exc)
    return {
        "o": "unhandled",
        "step": step,
        "kind": kind,
        "t": type(exc).__name__,
        "where": ours,
        "inner": inner,
        "m": str(exc)[:400],
    }


def run_input(inp: FuzzInput, clear: tuple[type[BaseException], ...]) -> dict[str, Any]:
    """Run every step of one input; the worst outcome (unhandled > clear > accepted) with its details."""
    result: dict[str, Any] = {"o": "accepted"}
    for step, call, must_not_raise, check in inp.steps:
        try:
            value = call()
        except InputTimeout as exc:
            return _unhandled(step, f"hang (over {HANG_S:g} s)", exc)
        except Exception as exc:
            if must_not_raise:
                return _unhandled(step, "raised in a reader that must never raise", exc)
            if not isinstance(exc, clear):
                return _unhandled(step, "not a project error", exc)
            if not any(name in str(exc) for name in inp.names):
                return _unhandled(step, "project error whose message does not name the file", exc)
            result = {"o": "clear", "t": type(exc).__name__}
            continue
        if check is not None:
            try:
                check(value)
            except InputTimeout as exc:
                return _unhandled(step, f"hang (over {HANG_S:g} s)", exc)
            except Exception as exc:
                return _unhandled(step, "accepted, but the result is invalid", exc)
    return result


def _model_dir(folder: Path | None = None) -> Path:
    """SMPLX_NEUTRAL (the SMPL-X FORMAT FIXTURE), SMPLX_MALE / SMPLX_FEMALE (its copy with a random hand PCA).

    Built once per machine (half a minute) into grip's cache, keyed by the fixture builders' source.
    """
    import hashlib

    from grip.paths import cache_dir

    if folder is None:
        sources = [ROOT / "tests" / "fixtures" / "smplx_format_fixture.py", ROOT / "tests" / "adapters" / "formats.py"]
        key = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()[:16]
        folder = cache_dir() / "grip" / "reliability_smplx" / key
    if (folder / "SMPLX_FEMALE.npz").is_file():
        return folder
    import torch

    from grip.body.anny_backend import AnnyBody
    from tests.adapters.formats import smplx_with_random_hand_pca
    from tests.fixtures.smplx_format_fixture import build_smplx_format_fixture

    building = folder.with_name(f"{folder.name}.building-{os.getpid()}")
    building.mkdir(parents=True, exist_ok=True)
    build_smplx_format_fixture(building, AnnyBody(dtype=torch.float64))
    smplx_with_random_hand_pca(building, building, "male")
    shutil.copy(building / "SMPLX_MALE.npz", building / "SMPLX_FEMALE.npz")
    try:
        os.replace(building, folder)  # complete or absent, also with two builders at once
    except OSError:
        shutil.rmtree(building, ignore_errors=True)
    return folder


def worker(spec_file: Path) -> int:
    """Run the inputs ``spec_file`` lists; one JSON line before (``b``) and after (``r``) each input."""
    import logging
    import warnings

    spec = json.loads(spec_file.read_text())
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    warnings.simplefilter("ignore")
    logging.disable(logging.CRITICAL)
    np.seterr(all="ignore")
    work = Path(spec["work"])
    started = time.perf_counter()
    env = Env(work, _model_dir())
    print(f"worker ready in {time.perf_counter() - started:.1f} s", flush=True)
    import gc

    gc.freeze()  # forked children then leave the parent's objects untouched (no copy-on-write of the whole heap)
    clear = _clear_types()

    def timeout(signum: int, frame: Any) -> None:
        raise InputTimeout(f"over {HANG_S:g} s")

    signal.signal(signal.SIGALRM, timeout)
    import torch

    torch.set_num_threads(1)
    with open(spec["out"], "a", buffering=1) as out:
        for fmt, i in spec["tasks"]:
            folder = work / "inputs" / f"{fmt}_{i}"
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir(parents=True)
            rng = np.random.default_rng([SEED, FORMATS.index(fmt), i])
            start = time.perf_counter()
            try:
                inp = MAKERS[fmt](env, rng, folder)
            except Exception as exc:  # the fixture writers could not store this mutation: not a reader's problem
                out.write(
                    json.dumps({"f": fmt, "i": i, "r": 1, "o": "skipped", "m": f"{type(exc).__name__}: {exc}"[:200]})
                    + "\n"
                )
                shutil.rmtree(folder, ignore_errors=True)
                continue
            out.write(json.dumps({"f": fmt, "i": i, "b": 1, "d": inp.description[:600]}) + "\n")
            out.flush()
            risky = fmt == "mesh" or (fmt in HDF5_FORMATS and "flip(" in inp.description)
            result = _run_forked(inp, clear) if risky else _run_here(inp, clear)
            result |= {"f": fmt, "i": i, "r": 1, "s": round(time.perf_counter() - start, 4)}
            out.write(json.dumps(result) + "\n")
            out.flush()
            shutil.rmtree(folder, ignore_errors=True)
    return 0


HDF5_FORMATS = ("generic_h5", "sequence", "mogaze")


def _run_here(inp: FuzzInput, clear: tuple[type[BaseException], ...]) -> dict[str, Any]:
    signal.alarm(int(HANG_S))
    try:
        return run_input(inp, clear)
    finally:
        signal.alarm(0)


def _run_forked(inp: FuzzInput, clear: tuple[type[BaseException], ...]) -> dict[str, Any]:
    """``run_input`` in a forked child (a crash or a hang in C code costs the child only); its result by pipe."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run, send the result, leave without cleanup
        os.close(read_end)
        try:
            os.write(write_end, json.dumps(_run_here(inp, clear)).encode())
        finally:
            os._exit(0)
    os.close(write_end)
    deadline, status = time.monotonic() + HANG_S + 5, None
    while status is None:
        done, code = os.waitpid(pid, os.WNOHANG)
        if done:
            status = code
        elif time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            status = -1
        else:
            time.sleep(0.002)
    with os.fdopen(read_end, "rb") as fh:
        data = fh.read()
    if data and status == 0:
        return json.loads(data)
    if status == -1:
        kind = f"hang (over {HANG_S:g} s, in C code)"
    elif os.WIFSIGNALED(status):
        kind = f"crash (signal {os.WTERMSIG(status)}: {signal.Signals(os.WTERMSIG(status)).name})"
    else:
        kind = f"child exit {os.waitstatus_to_exitcode(status)}"
    return {"o": "unhandled", "step": inp.steps[-1][0], "kind": kind, "t": "crash", "where": "?", "inner": "?", "m": ""}


def _parse(out_file: Path) -> tuple[dict[tuple[str, int], dict], dict[tuple[str, int], str]]:
    """(results, descriptions) of the inputs in a worker output file (a partial last line is skipped)."""
    results, begun = {}, {}
    if not out_file.is_file():
        return results, begun
    for line in out_file.read_text().splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        key = (row["f"], row["i"])
        if "b" in row:
            begun[key] = row["d"]
        else:
            results[key] = row
    return results, begun


def fuzz(quick: bool, work: Path) -> dict[str, Any]:
    """Every format's inputs: the figures and the distinct unhandled cases."""
    tasks = [(fmt, i) for fmt in FORMATS for i in range(FUZZ_COUNTS[fmt][0 if quick else 1])]
    start = time.perf_counter()
    results, begun, restarts = run_tasks(tasks, work)
    return summarize(tasks, results, begun, time.perf_counter() - start, restarts)


def run_tasks(tasks: list[tuple[str, int]], work: Path) -> tuple[dict, dict, int]:
    """Run inputs (format, index) in worker processes, restarted after a crash; (results, descriptions, restarts)."""
    work.mkdir(parents=True, exist_ok=True)
    out_file, spec_file, log_file = work / "results.jsonl", work / "spec.json", work / "worker.log"
    restarts = 0
    results: dict[tuple[str, int], dict] = {}
    while True:
        remaining = [t for t in tasks if t not in results]
        if not remaining:
            break
        spec_file.write_text(json.dumps({"work": str(work), "out": str(out_file), "tasks": remaining}))
        cmd = [sys.executable, "-m", "bench.reliability", "--worker", str(spec_file)]
        with open(log_file, "a") as log:
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        size0 = out_file.stat().st_size if out_file.is_file() else 0
        last, last_size, reason, shown = time.time(), size0, None, 0.0
        while proc.poll() is None:
            time.sleep(0.5)
            size = out_file.stat().st_size if out_file.is_file() else 0
            if size != last_size:
                last, last_size = time.time(), size
                if time.time() - shown > 15:
                    shown = time.time()
                    sys.stderr.write(f"\rfuzz: {len(_parse(out_file)[0])}/{len(tasks)} inputs")
            elif time.time() - last > HANG_S + 30 + (600 if size == size0 else 0):  # startup: imports, models
                proc.kill()
                proc.wait()
                reason = f"hang (over {HANG_S + 30:g} s, in C code)"
        results, begun = _parse(out_file)
        unfinished = [k for k in begun if k not in results]
        if proc.returncode == 0 and not unfinished:
            continue
        if not unfinished:
            raise RuntimeError(
                f"the fuzz worker failed before any input (rc {proc.returncode}): see {log_file}\n"
                + log_file.read_text()[-3000:]
            )
        key = unfinished[-1]
        rc = proc.returncode
        kind = reason or (f"crash (signal {-rc}: {signal.Signals(-rc).name})" if rc < 0 else f"worker exit {rc}")
        row = {
            "f": key[0],
            "i": key[1],
            "r": 1,
            "o": "unhandled",
            "step": "?",
            "kind": kind,
            "t": "crash",
            "where": "?",
            "inner": "?",
            "m": log_file.read_text()[-300:],
        }
        with open(out_file, "a") as fh:
            fh.write(json.dumps(row) + "\n")
        results[key] = row
        restarts += 1
    sys.stderr.write("\n")
    _, begun = _parse(out_file)
    return results, begun, restarts


def summarize(tasks: list, results: dict, begun: dict, seconds: float, restarts: int) -> dict[str, Any]:
    by_format: dict[str, Counter] = {fmt: Counter() for fmt in FORMATS}
    seconds_by_format: Counter = Counter()
    distinct: dict[tuple, dict[str, Any]] = {}
    for key in tasks:
        row = results[key]
        by_format[key[0]][row["o"]] += 1
        seconds_by_format[key[0]] += row.get("s", 0.0)
        if row["o"] == "clear":
            by_format[key[0]]["clear:" + row["t"]] += 1
        if row["o"] != "unhandled":
            continue
        case = (key[0], row["kind"], row["t"], row["where"])
        if case not in distinct:
            distinct[case] = {
                "format": key[0],
                "kind": row["kind"],
                "exception": row["t"],
                "where": row["where"],
                "innermost": row["inner"],
                "step": row["step"],
                "message": row["m"][:300],
                "example_input": f"{key[0]} #{key[1]}: {begun.get(key, '?')}",
                "count": 0,
            }
        distinct[case]["count"] += 1
    inputs = sum(c["accepted"] + c["clear"] + c["unhandled"] for c in by_format.values())
    return {
        "fuzz_inputs": inputs,
        "fuzz_unhandled": sum(c["unhandled"] for c in by_format.values()),
        "fuzz_by_format": {
            fmt: {
                "inputs": c["accepted"] + c["clear"] + c["unhandled"],
                "accepted": c["accepted"],
                "clear": c["clear"],
                "unhandled": c["unhandled"],
                "skipped": c["skipped"],
                "seconds": round(seconds_by_format[fmt], 1),
            }
            for fmt, c in by_format.items()
        },
        "fuzz_unhandled_cases": sorted(distinct.values(), key=lambda d: (d["format"], -d["count"])),
        "fuzz_worker_restarts": restarts,
        "fuzz_s": round(seconds, 1),
    }


# -- workflow faults ---------------------------------------------------------------------------------------------------
QUICK_TARGETS = ("results/wt/cnet/a.h5",)
QUICK_STAGES = ("sensors", "predict_hands")
KILL_TRIES = 3  # a job that finished before its kill time is tried again, killed sooner
FULL_STAGES = (
    *("ingest", "sensors", "predict_hands", "refine_hands", "check_physics", "compute_metrics", "export", "report"),
)
RUN_LIMIT_S = 1800


def _compare_module() -> Any:
    spec = importlib.util.spec_from_file_location("compare_results", ROOT / "scripts" / "compare_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _workspace(work: Path) -> None:
    """tests/workflow/test_workflow.py's tiny project: one Anny demo sequence of a box, tiny random weights."""
    import torch

    from grip.body.anny_backend import AnnyBody
    from tests.workflow.test_workflow import write_sequence_file, write_tiny_config

    anny = AnnyBody(dtype=torch.float64)
    data = work / "data"
    data.mkdir(parents=True)
    write_sequence_file(data, anny, "a", "box_small", 1.0)
    write_tiny_config(work, data, anny)


def _fresh(work: Path) -> None:
    for name in ("results", "logs", "benchmarks", ".snakemake"):
        shutil.rmtree(work / name, ignore_errors=True)


def _snakemake(
    work: Path, targets: tuple[str, ...], kill: tuple[str, float] | None = None, *extra: str
) -> dict[str, Any]:
    """Run Snakemake on ``targets``; rule -> job seconds from its log. ``kill``: (rule, seconds): SIGKILL the process
    group that long after that rule's job starts."""
    import re
    import threading

    from tests.workflow.run import snakemake_command, snakemake_env

    proc = subprocess.Popen(
        snakemake_command(work, *extra, *targets),
        env=snakemake_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    starts: dict[str, float] = {}
    ends: dict[str, float] = {}
    lines: list[str] = []

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if found := re.match(r"^(?:local)?(?:rule|checkpoint) (\w+):$", line.strip()):
                starts.setdefault(found.group(1), time.monotonic())
            elif found := re.search(r"Finished jobid: \d+ \(Rule: (\w+)\)", line):
                ends.setdefault(found.group(1), time.monotonic())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    out: dict[str, Any] = {}
    deadline = time.monotonic() + RUN_LIMIT_S
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
        if kill is not None and kill[0] in starts and time.monotonic() >= starts[kill[0]] + kill[1]:
            out["killed_while_running"] = kill[0] not in ends
            out["killed_after_s"] = round(time.monotonic() - starts[kill[0]], 2)
            os.killpg(proc.pid, signal.SIGKILL)
            break
    if proc.poll() is None and "killed_after_s" not in out:
        os.killpg(proc.pid, signal.SIGKILL)
        out["timed_out"] = True
    proc.wait()
    time.sleep(0.5)
    if _group_alive(proc.pid):
        out["survivors"] = True  # a job of the killed group still runs: a kill must take the whole group
        os.killpg(proc.pid, signal.SIGKILL)
    reader.join(timeout=10)
    out |= {"rc": proc.returncode, "seconds": {r: round(ends[r] - starts[r], 2) for r in starts if r in ends}}
    if proc.returncode != 0 and kill is None:
        out["tail"] = "".join(lines[-40:])
    return out


def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies waiting to be reaped do not count)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


def _tmp_files(folder: Path) -> list[str]:
    """Files under ``folder`` whose name starts with ``.`` and contains ``tmp``."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(".*") if "tmp" in p.name and p.is_file())


def _h5_raw(path: Path) -> dict[str, Any]:
    """name -> attributes / (dtype, shape, bytes) of every object of an HDF5 file, nothing left out."""
    import h5py

    items: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        for key, value in f.attrs.items():
            items[f"/.attrs.{key}"] = np.asarray(value).tolist()

        def visit(name: str, obj: Any) -> None:
            for key, value in obj.attrs.items():
                items[f"{name}.attrs.{key}"] = np.asarray(value).tolist()
            if isinstance(obj, h5py.Dataset):
                data = obj[()]
                items[name] = (str(obj.dtype), obj.shape, data.tobytes() if isinstance(data, np.ndarray) else data)

        f.visititems(visit)
    return items


def _json_diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b), key=str):
            out += _json_diff(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else str(key))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for k, (x, y) in enumerate(zip(a, b, strict=True)) for d in _json_diff(x, y, f"{prefix}[{k}]")][:5]
    return [] if a == b else [prefix or "<value>"]


def _fields_differing(a: Path, b: Path) -> list[str]:
    """What differs between two versions of a results file: JSON keys, HDF5 objects / attributes, npz members."""
    try:
        if a.suffix == ".json":
            return _json_diff(json.loads(a.read_text()), json.loads(b.read_text()))
        if a.suffix == ".h5":
            x, y = _h5_raw(a), _h5_raw(b)
            return sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))
        if a.suffix == ".npz":
            with np.load(a) as x, np.load(b) as y:
                names = set(x.files) | set(y.files)
                return sorted(
                    n for n in names if n not in x.files or n not in y.files or not np.array_equal(x[n], y[n])
                )
    except Exception as exc:  # an unreadable file: its bytes differ, which is the figure
        return [f"<unreadable: {type(exc).__name__}>"]
    return ["<bytes>"]


def compare_folders(reference: Path, results: Path, compare: Any, root: Path) -> dict[str, Any]:
    """Files missing or extra, and for each differing file whether only wall-clock values differ, and what."""
    ref = {p.relative_to(reference) for p in reference.rglob("*") if p.is_file()}
    got = {p.relative_to(results) for p in results.rglob("*") if p.is_file()}
    differing = {}
    for rel in sorted(ref & got):
        a, b = reference / rel, results / rel
        if a.read_bytes() == b.read_bytes():
            continue
        wall_clock = compare.equal_but_for_wall_clock(a, b, str(root), str(root))  # both ran in one folder
        differing[str(rel)] = {"wall_clock_only": bool(wall_clock), "fields": _fields_differing(a, b)[:12]}
    return {
        "files": len(ref),
        "identical": len(ref & got) - len(differing),
        "missing": sorted(map(str, ref - got)),
        "extra": sorted(map(str, got - ref)),
        "differing": differing,
    }


def faults(quick: bool, work: Path) -> dict[str, Any]:
    """The reference run, one kill-and-resume run per stage (and in the full run an uninterrupted repeat)."""
    compare = _compare_module()
    rng = random.Random(SEED)
    project = work / "project"
    _workspace(project)
    targets = QUICK_TARGETS if quick else ()
    stages = QUICK_STAGES if quick else FULL_STAGES
    start = time.perf_counter()
    reference = _snakemake(project, targets)
    if reference["rc"] != 0:
        raise RuntimeError(f"the reference workflow run failed:\n{reference.get('tail', '')}")
    leftovers = {"reference": _tmp_files(project / "results")}
    reference_results = work / "reference" / "results"
    reference_results.parent.mkdir(parents=True)
    shutil.move(project / "results", reference_results)
    runs = []
    if not quick:
        _fresh(project)
        repeat = _snakemake(project, targets)
        leftovers["repeat"] = _tmp_files(project / "results")
        runs.append(
            {
                "stage": None,
                "rc": repeat["rc"],
                **compare_folders(reference_results, project / "results", compare, project),
            }
        )
    for stage in stages:
        duration = reference["seconds"].get(stage, 10.0)
        delay = rng.uniform(0.2, 0.9) * duration
        attempts = 0
        while attempts < KILL_TRIES:
            attempts += 1
            _fresh(project)
            killed = _snakemake(project, targets, (stage, delay))
            if killed.get("killed_while_running"):
                break
            delay /= 2  # the job was quicker than in the reference run (or the run ended first): sooner
        unlock = _snakemake(project, (), None, "--unlock")
        resumed = _snakemake(project, targets, None, "--rerun-incomplete")
        leftovers[stage] = _tmp_files(project / "results")
        row = {"stage": stage, "killed_after_s": killed.get("killed_after_s"), "stage_job_s": duration}
        row["kill_attempts"] = attempts
        row |= {"killed_while_running": killed.get("killed_while_running"), "survivors": killed.get("survivors", False)}
        row |= {"unlock_rc": unlock["rc"], "rc": resumed["rc"], "rerun_s": round(sum(resumed["seconds"].values()), 1)}
        if resumed["rc"] != 0:
            row["tail"] = resumed.get("tail", "")[-2000:]
        runs.append(row | compare_folders(reference_results, project / "results", compare, project))
        sys.stderr.write(f"\rfaults: {stage} done ({len(runs)} runs)")
    sys.stderr.write("\n")
    faulted = [r for r in runs if r["stage"] is not None]
    identical = [r for r in faulted if r["rc"] == 0 and not (r["differing"] or r["missing"] or r["extra"])]
    disk = disk_full(project, reference_results, quick)
    return {
        "faults_tried": len(faulted),
        "faults_identical_share": round(len(identical) / len(faulted), 3) if faulted else None,
        "leftover_tmp_files": sum(map(len, leftovers.values())) + disk.pop("tmp_files", 0),
        "leftover_tmp_by_run": {k: v for k, v in leftovers.items() if v},
        "fault_runs": runs,
        "reference_job_s": reference["seconds"],
        "disk_full": disk,
        "faults_s": round(time.perf_counter() - start, 1),
    }


# -- full disks --------------------------------------------------------------------------------------------------------
DISK_SCRIPT = """set -u
D="$1"; OUT="$2"; LIST="$3"; FILL="$4"; shift 4
if [ "$FILL" = ro ]; then
  mount -t tmpfs -o ro,size=64k tmpfs "$D" || exit 97
else
  mount -t tmpfs -o size=64k tmpfs "$D" || exit 97
  head -c "$FILL" /dev/zero > "$D/.filler" 2>/dev/null
fi
"$@" > "$OUT" 2>&1
rc=$?
(cd "$D" && find . -mindepth 1 -type f ! -name .filler -printf '%P\\t%s\\n') > "$LIST"
exit $rc
"""
DISK_FREE_KIB = 8


DISK_COMMANDS = {  # name -> (quick too, the command as the rule writes it); {out}: the full disk's folder
    "sensors": (True, "sensors {wt}/input/a.h5 --mesh {mesh} --out {out}/a --hand-input mean --future 10"),
    "predict-stage rnet": (True, "predict-stage rnet {wt}/cnet/a.h5 --mesh {mesh} --rnet {rnet} --out {out}/a.h5"),
    "prepare": (False, "prepare {data}/a.h5 --out {out}/a.h5 --mesh {mesh} --input-hands flat"),
    "clean-mesh": (
        False,
        "clean-mesh --from-sequence {data}/a.h5 --out {out}/box.ply --report {out}/box.json --scale 1.0"
        " --face-budget 20000",
    ),
    "predict-stage cnet": (
        False,
        "predict-stage cnet {wt}/input/a.h5 --shards {wt}/sensors/a --cnet {cnet} --out {out}/a.h5",
    ),
    "metrics": (False, "metrics {wt}/hands/a.h5 --mesh {mesh} --out {out}/a.json --npz {out}/a.npz"),
    "render": (
        False,
        "render {wt}/input/a.h5 --upgraded {wt}/hands/a.h5 --mesh {mesh} --mp4 {out}/a.mp4 --png {out}/a.png"
        " --width 128 --height 96",
    ),
    "export": (False, "export {wt}/hands/a.h5 --format hdf5 --out {out}/a.h5"),
}


def _disk_commands(ref: Path, project: Path, quick: bool) -> dict[str, list[str]]:
    """Stage commands reading the reference results, writing into ``{out}`` (filled in per command)."""
    import yaml

    weights = yaml.safe_load((project / "config.yaml").read_text())["weights"]
    values = {"wt": ref / "wt", "mesh": ref / "wt" / "meshes" / "box_small.ply", "data": project / "data"}
    values |= {"rnet": weights["rnet"], "cnet": weights["cnet"], "out": "{out}"}
    return {
        name: [word.format(**values) for word in line.split()]
        for name, (in_quick, line) in DISK_COMMANDS.items()
        if in_quick or not quick
    }


def disk_full(project: Path, ref: Path, quick: bool) -> dict[str, Any]:
    """Each stage command with its output folder on a 64 KiB tmpfs with ``DISK_FREE_KIB`` free (with none when its
    outputs fit), and on a read-only tmpfs (``read_only``): exit status, last line, temporary and other files left
    behind (``partial_outputs``: files a failed command left, not written atomically)."""
    if shutil.which("unshare") is None:
        return {"skipped": "no unshare to mount a tmpfs in"}
    folder = project.parent / "disk"
    folder.mkdir()
    (folder / "full_disk.sh").write_text(DISK_SCRIPT)
    out: dict[str, Any] = {"tmp_files": 0, "commands": {}, "read_only": {}}
    for name, words in _disk_commands(ref, project, quick).items():
        for free_kib in (DISK_FREE_KIB, 0):  # a command whose outputs fit in the free space runs again on a full disk
            run = _on_small_disk(folder, f"{name.replace(' ', '_')}_{free_kib}k", str((64 - free_kib) * 1024), words)
            if "skipped" in run:
                return run
            if run["rc"] != 0:
                break
        out["commands"][name] = {"free_kib": free_kib, **run}
        out["read_only"][name] = _on_small_disk(folder, f"{name.replace(' ', '_')}_ro", "ro", words)
        if "skipped" in out["read_only"][name]:
            return out["read_only"][name]
    runs = [*out["commands"].values(), *out["read_only"].values()]
    out["tmp_files"] = sum(len(c["tmp_files"]) for c in runs)
    out["all_failed_cleanly"] = all(c["rc"] != 0 and c["one_line_error"] and not c["tmp_files"] for c in runs)
    out["partial_outputs"] = {
        f"{kind} {n}": c["files_left"]
        for kind, group in (("full", out["commands"]), ("read-only", out["read_only"]))
        for n, c in group.items()
        if c["rc"] and c["files_left"]
    }
    return out


def _on_small_disk(folder: Path, label: str, fill: str, words: list[str]) -> dict[str, Any]:
    """One command writing into a fresh 64 KiB tmpfs at ``folder/label`` (``fill`` bytes taken, or ``"ro"``:
    mounted read-only), in a private mount namespace; what it did, or ``{"skipped": ...}`` without a mount."""
    mount = folder / label
    mount.mkdir()
    log, listing = Path(f"{mount}.out"), Path(f"{mount}.list")
    unshare = ["unshare", "-m"] if os.geteuid() == 0 else ["unshare", "-rm"]
    grip_exe = str(Path(sys.executable).parent / "grip")
    cmd = [*unshare, "sh", str(folder / "full_disk.sh"), str(mount), str(log), str(listing), fill, grip_exe]
    cmd += [w.format(out=mount) for w in words]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    if proc.returncode == 97 or (proc.returncode != 0 and not log.is_file()):
        return {"skipped": f"no mount: {(proc.stderr or proc.stdout).strip()[-300:]}"}
    text = log.read_text(errors="replace") if log.is_file() else ""
    files = [line.split("\t") for line in listing.read_text().splitlines()] if listing.is_file() else []
    tmp = [f for f, _ in files if Path(f).name.startswith(".") and "tmp" in Path(f).name]
    lines = [line for line in text.splitlines() if line.strip()]
    return {
        "rc": proc.returncode,
        "one_line_error": 0 < proc.returncode < 128 and "Traceback" not in text,
        "error": lines[-1][:300] if lines else "",
        "traceback": "Traceback" in text,
        "tmp_files": tmp,
        "files_left": {f: int(size) for f, size in files if f not in tmp},
    }


def _env() -> dict[str, str]:
    from tests.workflow.run import snakemake_env

    return snakemake_env()


def run(quick: bool = False) -> dict[str, Any]:
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="grip_reliability_") as tmp:
        result = fuzz(quick, Path(tmp) / "fuzz")
        try:
            result |= faults(quick, Path(tmp) / "faults")
        except RuntimeError as exc:  # the reference workflow run failed: the fuzz figures still stand
            result |= {"faults_tried": 0, "faults_identical_share": None, "leftover_tmp_files": None}
            result["faults_error"] = str(exc)[-2000:]
    keys = ("fuzz_inputs", "fuzz_unhandled", "faults_tried", "faults_identical_share", "leftover_tmp_files")
    return (
        {k: result.pop(k) for k in keys} | result | {"quick": quick, "total_s": round(time.perf_counter() - start, 1)}
    )


def reproduce(fmt: str, index: int, folder: Path) -> None:
    """Rebuild input ``index`` of ``fmt`` in ``folder`` and read it here, printing any traceback."""
    import logging

    logging.basicConfig(level=logging.WARNING)
    env = Env(folder / "env", _model_dir())
    target = folder / "input"
    shutil.rmtree(target, ignore_errors=True)
    target.mkdir(parents=True)
    inp = MAKERS[fmt](env, np.random.default_rng([SEED, FORMATS.index(fmt), index]), target)
    print(f"{fmt} #{index}: {inp.description}\nfiles in {target}", flush=True)
    for step, call, _, check in inp.steps:
        print(f"-- {step}", flush=True)
        try:
            value = call()
            if check is not None:
                check(value)
            print("accepted")
        except Exception:
            traceback.print_exc()


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--worker", type=Path, help="run the inputs this JSON file lists (the fuzz's child process)")
    parser.add_argument("--reproduce", nargs=2, metavar=("FORMAT", "INDEX"), help="rebuild one input and read it")
    parser.add_argument("--folder", type=Path, default=Path(tempfile.gettempdir()) / "grip_reliability_reproduce")
    args = parser.parse_args()
    if args.reproduce:
        reproduce(args.reproduce[0], int(args.reproduce[1]), args.folder)
        sys.exit(0)
    sys.exit(worker(args.worker))
