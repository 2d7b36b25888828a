"""Compare two workflow results folders file by file: are the outputs the same?

    python scripts/compare_results.py RESULTS_A RESULTS_B [--root-a DIR --root-b DIR]

Every file must exist in both. A file passes when its bytes are equal; otherwise an HDF5 file passes when
every dataset (dtype, shape, bytes) and every attribute is equal except the wall-clock ones, and a JSON
file passes when it is equal after dropping wall-clock keys. Wall-clock values are the only ones two runs
of the same code may differ in: ``created_utc``/``exported_utc`` and the file hashes that cover them
(``*source_sha256``, ``*sequence_sha256``, ``input_sha256`` of an input written in another run), and timings
(``elapsed_s``, ``seconds``). The checkout folders (``--root-a``/``--root-b``, default: each results
folder's grandparent) are replaced by one placeholder in strings. Prints one line per differing file and
exits 1 when any differs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

WALL_CLOCK_ATTRS = {
    "created_utc",
    "provenance_export_exported_utc",
    "provenance_source_sha256",
    "provenance_export_sequence_sha256",
    "input_sha256",
    "source_sha256",
}
WALL_CLOCK_KEYS = {"created_utc", "elapsed_s", "seconds", "input_sha256", "source_sha256"}
ROOT = "<checkout>"


def _normal(value: object, root: str) -> object:
    """``value`` with wall-clock keys dropped and the checkout folder replaced, recursively."""
    if isinstance(value, dict):
        return {k: _normal(v, root) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [_normal(v, root) for v in value]
    if isinstance(value, str):
        return value.replace(root, ROOT)
    return value


def _attrs(obj: h5py.HLObject, root: str) -> dict[str, object]:
    out = {}
    for key, value in obj.attrs.items():
        if key in WALL_CLOCK_ATTRS:
            continue
        value = value.decode() if isinstance(value, bytes) else value
        out[key] = value.replace(root, ROOT) if isinstance(value, str) else np.asarray(value).tolist()
    return out


def _h5_items(path: Path, root: str) -> dict[str, object]:
    """name -> (attributes, and for datasets dtype, shape, bytes) of every object in an HDF5 file."""
    items: dict[str, object] = {}
    with h5py.File(path, "r") as f:
        items["/"] = _attrs(f, root)

        def visit(name: str, obj: h5py.HLObject) -> None:
            entry: dict[str, object] = {"attrs": _attrs(obj, root)}
            if isinstance(obj, h5py.Dataset):
                data = obj[()]
                entry["data"] = (str(obj.dtype), obj.shape, data.tobytes() if isinstance(data, np.ndarray) else data)
            items[name] = entry

        f.visititems(visit)
    return items


def equal_but_for_wall_clock(a: Path, b: Path, root_a: str, root_b: str) -> bool:
    """Two files whose bytes differ: equal once their wall-clock values are left out (HDF5, JSON)."""
    if a.suffix == ".h5":
        return _h5_items(a, root_a) == _h5_items(b, root_b)
    if a.suffix == ".json":
        return _normal(json.loads(a.read_text()), root_a) == _normal(json.loads(b.read_text()), root_b)
    return False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--root-a", type=Path, default=None)
    parser.add_argument("--root-b", type=Path, default=None)
    args = parser.parse_args(argv)
    root_a = str((args.root_a or args.a.resolve().parents[1]).resolve())
    root_b = str((args.root_b or args.b.resolve().parents[1]).resolve())
    files_a = {p.relative_to(args.a) for p in args.a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(args.b) for p in args.b.rglob("*") if p.is_file()}
    problems = [f"only in {args.a}: {p}" for p in sorted(files_a - files_b)]
    problems += [f"only in {args.b}: {p}" for p in sorted(files_b - files_a)]
    identical = 0
    for rel in sorted(files_a & files_b):
        if (args.a / rel).read_bytes() == (args.b / rel).read_bytes():
            identical += 1
        elif not equal_but_for_wall_clock(args.a / rel, args.b / rel, root_a, root_b):
            problems.append(f"differs: {rel}")
    print("\n".join(problems))
    common = len(files_a & files_b)
    different = sum(p.startswith("differs") for p in problems)
    print(
        f"{common} files in both: {identical} byte-identical, {common - identical - different} equal but for "
        f"wall-clock values, {different} different; {len(files_a ^ files_b)} in one only"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
