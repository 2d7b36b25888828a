"""What a mesh file says about itself, checked before pymeshlab reads it.

pymeshlab's readers trust their input: an OBJ face naming a vertex past the last one corrupts its heap
(a segfault or an abort later, not an exception), and its loaders drop NaN/Inf vertices without a word.
So a file's declared size is checked against the limits before any loading; OBJ files are parsed by
trimesh (an out-of-range index is an ``IndexError`` there) and reach pymeshlab as arrays; for the other
formats what pymeshlab's loader dropped is counted from the file. Every failure is one ``MeshError``
naming the file.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from grip.mesh.cleaned import MeshError

log = logging.getLogger(__name__)

_ZERO_INDEX = re.compile(rb"(?m)^[ \t]*f[ \t][^\n#]*?(?<=[ \t/])[-+]?0+(?=[/ \t\r\n]|$)[^\n]*")  # a face corner 0
_NONFINITE = re.compile(rb"(?i)(?<![a-z_])[-+]?(nan|inf)")  # a NaN/Inf token in a text mesh (a hint only)


def read_obj_arrays(src: Path) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(V, 3) float64 finite vertices, (F, 3) int64 triangles of an OBJ (every object and group as one mesh,
    polygons as fans, unreferenced vertices left out), and (NaN/Inf vertices dropped, faces dropped with them),
    read by trimesh. ``MeshError`` when a face names a vertex the file does not define, or it cannot be read.
    """
    zero = _ZERO_INDEX.search(src.read_bytes())
    if zero is not None:  # trimesh would take index 0 as -1: the last vertex
        line = zero.group(0).decode(errors="replace").strip()[:80]
        raise MeshError(src, f"face {line!r} names index 0 (OBJ indices start at 1)")
    try:
        mesh = trimesh.load(src, file_type="obj", process=False, force="mesh")
    except IndexError as exc:  # trimesh indexes the vertex array with the file's face indices
        raise MeshError(src, f"a face names a vertex the file does not define ({exc}; 0-based)") from exc
    except Exception as exc:  # a text parser on a stranger's file: anything it raises means unreadable
        raise MeshError(src, f"unreadable OBJ file ({type(exc).__name__}: {exc})") from exc
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), np.float64)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64)
    if verts.size == 0:
        verts = verts.reshape(0, 3)
    if faces.size == 0:
        faces = faces.reshape(0, 3)
    if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(
            src, f"vertex lines do not all hold 3 coordinates (read as {verts.shape} vertices, {faces.shape} faces)"
        )
    if len(faces) and (faces.min() < 0 or faces.max() >= len(verts)):  # never hand pymeshlab a bad index
        raise MeshError(
            src,
            f"a face names vertex {int(faces.max()) + 1 if faces.min() >= 0 else int(faces.min())}, "
            f"the file defines {len(verts)} that faces use",
        )
    bad = ~np.isfinite(verts).all(axis=1)
    if not bad.any():
        return verts, faces, (0, 0)
    dropped = bad[faces].any(axis=1) if len(faces) else np.zeros(0, bool)
    new_index = np.cumsum(~bad) - 1
    return verts[~bad], new_index[faces[~dropped]], (int(bad.sum()), int(dropped.sum()))


def check_face_limit(src: Path, faces: int | None, limit: int) -> None:
    """MeshError if ``faces`` (when known) is over the face limit."""
    if faces is not None and faces > limit:
        raise MeshError(src, f"mesh has {faces} faces, over the limit of {limit} faces (max_faces)")


@dataclass(frozen=True)
class Declared:
    """What a file says about itself before it is loaded (None: not known without parsing it)."""

    vertices: int | None = None
    faces: int | None = None
    nonfinite_hint: bool = False  # a NaN/Inf token appears in a text file


def declared_counts(src: Path) -> Declared:
    """The vertex and face counts the header (PLY, OFF, binary STL) or the lines (OBJ, ASCII STL) declare.

    OBJ polygons count as one face each (a lower bound of the triangles); files whose header cannot be
    parsed declare nothing (pymeshlab then says what is wrong).
    """
    suffix = src.suffix.lower()
    if suffix == ".ply":
        return _ply_header(src)
    if suffix == ".off":
        return _off_header(src)
    size = src.stat().st_size
    if suffix == ".stl":
        with open(src, "rb") as handle:
            head = handle.read(84)
        if len(head) == 84 and 84 + 50 * int(np.frombuffer(head[80:84], "<u4")[0]) == size:
            return Declared(faces=int(np.frombuffer(head[80:84], "<u4")[0]))
        data = src.read_bytes()
        return Declared(faces=data.count(b"endfacet"), nonfinite_hint=_NONFINITE.search(data) is not None)
    data = src.read_bytes()  # OBJ: at most max_bytes; its NaN/Inf vertices are counted exactly when it is read
    lines = [data.count(b"\n" + key) + int(data.startswith(key)) for key in (b"v ", b"f ", b"v\t", b"f\t")]
    return Declared(lines[0] + lines[2], lines[1] + lines[3])


_PLY_LINE = re.compile(
    rb"(ply|format (ascii|binary_little_endian|binary_big_endian) 1\.0|(comment|obj_info)( .*)?|element \w+ \d+"
    rb"|property (list \w+ \w+|\w+) \w+)"
)


def check_ply_header(src: Path) -> None:
    """``MeshError`` unless ``src`` starts with a complete, well-formed PLY header: pymeshlab's PLY reader
    crashes the process (SIGSEGV) on a header cut before ``end_header``."""
    with open(src, "rb") as handle:
        head = handle.read(65536)
    end = head.find(b"end_header")
    if end < 0:
        raise MeshError(src, "PLY header has no end_header in its first 64 KiB (a cut or damaged file)")
    lines = [b" ".join(line.split()) for line in head[:end].split(b"\n") if line.strip()]
    if not lines or lines[0] != b"ply":
        raise MeshError(src, "does not start with a PLY header ('ply')")
    for number, line in enumerate(lines, start=1):
        if _PLY_LINE.fullmatch(line) is None:
            raise MeshError(
                src, f"PLY header line {number} is not a PLY header line: {line[:60].decode(errors='replace')!r}"
            )


def _ply_header(src: Path) -> Declared:
    """Vertex and face counts from a PLY header (ASCII or binary)."""
    with open(src, "rb") as handle:
        head = handle.read(65536)
    if b"end_header" not in head:
        return Declared()
    counts = dict(re.findall(rb"(?m)^element[ \t]+(\w+)[ \t]+(\d+)", head.split(b"end_header")[0]))
    as_int = {key.decode(): int(value) for key, value in counts.items()}
    return Declared(as_int.get("vertex"), as_int.get("face"))


def _off_header(src: Path) -> Declared:
    """Vertex and face counts from an OFF header ("OFF" then "vertices faces edges")."""
    with open(src, "rb") as handle:
        head = handle.read(65536)
    tokens = b" ".join(line.split(b"#")[0] for line in head.splitlines()[:50]).split()
    if not tokens or not tokens[0].endswith(b"OFF"):
        return Declared()
    numbers = tokens[1:3]
    if len(numbers) < 2 or not all(token.isdigit() for token in numbers):
        return Declared()
    return Declared(int(numbers[0]), int(numbers[1]))


def count_nonfinite(src: Path, declared: Declared, vertices: int, faces: int) -> tuple[int, int]:
    """(vertices with NaN/Inf coordinates, faces using them) in ``src``: pymeshlab's loader drops both silently.

    Counted from the file with trimesh, only when the loaded mesh has fewer vertices (PLY, OFF) or faces
    (STL) than the file declares, or an ASCII STL holds a NaN/Inf token (OBJ files never reach pymeshlab's
    loader: ``read_obj_arrays`` counts theirs). An STL has no
    shared vertices: each face corner counts.
    """
    suspect = declared.nonfinite_hint
    suspect |= declared.vertices is not None and src.suffix.lower() != ".stl" and vertices < declared.vertices
    suspect |= declared.faces is not None and src.suffix.lower() == ".stl" and faces < declared.faces
    if not suspect:
        return 0, 0
    try:
        raw = trimesh.load(src, process=False, force="mesh")
        bad = ~np.isfinite(np.asarray(raw.vertices, np.float64)).all(axis=1)
        used = np.asarray(raw.faces, np.int64)
    except Exception:  # trimesh cannot read what pymeshlab could: the count is unknown
        log.warning("%s: could not count NaN/Inf vertices (trimesh cannot read the file)", src)
        return 0, 0
    return int(bad.sum()), int(bad[used].any(axis=1).sum()) if len(used) else 0
