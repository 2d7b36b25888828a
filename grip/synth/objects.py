"""The synthetic engine's objects: real meshes from ``pybullet_data`` (zlib licence), and the user's own.

Each catalogue entry names a mesh file under ``pybullet_data.getDataPath()`` and
how it is sized: random_urdfs keep their URDF scale (0.015, largest side 9-15 cm);
the named objects are scaled so their largest side is a stated size (the OBJ files
come in arbitrary units); boxes have stated extents (jenga's OBJ is a unit cube that
its URDF scales to 15 x 5 x 3 cm, so it is listed as that box; the OBJs under
``table/`` and ``table_square/`` are unit cubes too and are not used). Large objects
(trays, small tables, the shelf pod, big boxes) are carried with both hands.

Objects rest on the table in their modelled orientation. Every mesh goes through
``grip.mesh.clean`` once (merged into one watertight manifold, metres); one that
cannot be cleaned is left out and named in the dataset card.

**Own meshes** (``OwnObject``, the config's ``own_objects`` and ``own_object_folder``): any mesh file trimesh
reads (.obj .ply .stl .off .glb), in m, cm or mm or scaled to a stated largest side, cleaned like every other
(``grip.mesh.clean``, as the workflow's ``clean_mesh`` does); carried with both hands when its largest side is
at least ``LARGE_SIDE`` unless ``large`` says otherwise. Its id (default: the file's stem) names its files, so it
must be a plain name; its ``label`` (class) goes to the dataset card.

The split is deterministic: ``test_objects`` and ``validation_objects`` are pinned by
name; every other object goes to test / validation / train by a hash of its id and
the split seed, with the configured fractions.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

from grip.files import sha256_file
from grip.mesh.clean import DEFAULT_MAX_BYTES, UNITS_TO_METRES, CleanConfig, clean_mesh
from grip.mesh.cleaned import MeshError

SPLITS = ("train", "validation", "test")
NAMED_SMALL = {  # id: (path, largest side in metres)
    "duck": ("duck.obj", 0.10),
    "bunny": ("bunny.obj", 0.12),
    "mug": ("objects/mug.obj", 0.12),
    "teddy": ("teddy2_VHACD_CHs.obj", 0.16),
    "lego": ("lego/lego.obj", 0.06),
    "toy_cube": ("toys/cube.obj", 0.06),
    "toy_cylinder": ("toys/cylinder.obj", 0.09),
    "toy_prism": ("toys/prism.obj", 0.08),
    "shape_sorter": ("toys/shape_sorter.obj", 0.14),
}
NAMED_LARGE = {
    "tray": ("tray/tray_textured.obj", 0.40),
    "shelf_pod": ("kiva_shelf/meshes/pod_lowres.stl", 0.38),
}
BOXES = {
    "jenga": (0.15, 0.05, 0.03),
    "box_small": (0.06, 0.06, 0.12),
    "box_medium": (0.20, 0.14, 0.10),
    "box_large": (0.32, 0.24, 0.20),
    "box_flat": (0.36, 0.26, 0.08),
}
LARGE_BOXES = ("box_large", "box_flat")
RANDOM_URDF_SCALE = 0.015
LARGE_SIDE = 0.30  # m: an own object at least this long is carried with both hands (the catalogue's: 0.32-0.40)
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")
OBJECT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
FILE = "file:"


@dataclass(frozen=True)
class ObjectEntry:
    """One object: ``source`` is a path under pybullet_data, "box:WxDxH", or "file:<absolute path>" (own mesh)."""

    object_id: str
    source: str
    scale: float  # for sources; boxes carry their size in ``source``
    large: bool
    units: str = "m"  # of an own mesh file
    label: str = ""  # an own object's class (the card's); empty: its id


@dataclass(frozen=True)
class OwnObject:
    """One of the user's meshes, as the synth config lists it.

    Attributes:
        mesh: the file (absolute once the config is loaded; relative paths are the config file's).
        id: the object's id (default: the file's stem); a plain name, it names the object's files.
        units: the file's units ("m", "cm", "mm"); ignored with ``largest_side``.
        largest_side: metres: scale the mesh so its largest side is this (None: as modelled, in ``units``).
        large: carried with both hands (None: when the largest side is at least ``LARGE_SIDE``).
        label: the object's class for the card (default: the id).
    """

    mesh: str
    id: str = ""
    units: str = "m"
    largest_side: float | None = None
    large: bool | None = None
    label: str = ""

    @property
    def object_id(self) -> str:
        return self.id or Path(self.mesh).stem


class OwnObjectError(ValueError):
    """An own mesh cannot be used (the message names the field and the file)."""


def largest_extent(path: Path) -> float:
    """Largest side of a mesh file in its own units, 0 when empty (kept per file version: planning reads the
    catalogue's and the own meshes' sizes often)."""
    stat = path.stat()
    return _extent(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=256)
def _extent(path: str, mtime_ns: int, size: int) -> float:
    del mtime_ns, size  # the cache key only
    mesh = trimesh.load(path, force="mesh", process=False)
    return float(np.max(mesh.extents)) if len(getattr(mesh, "vertices", ())) else 0.0


def own_entry(obj: OwnObject, field: str) -> ObjectEntry:
    """The catalogue entry of an own mesh; ``OwnObjectError`` naming ``field`` (e.g. ``own_objects[2]``)."""
    path = Path(obj.mesh)
    if not OBJECT_ID.fullmatch(obj.object_id):
        raise OwnObjectError(f"{field}.id: {obj.object_id!r} is not a plain name (letters, digits, _ . -; <= 64)")
    if obj.units not in UNITS_TO_METRES:
        raise OwnObjectError(f"{field}.units: {obj.units!r} is not one of {sorted(UNITS_TO_METRES)}")
    if obj.largest_side is not None and not 0.01 <= obj.largest_side <= 2.0:
        raise OwnObjectError(f"{field}.largest_side: {obj.largest_side} m is not a hand-held size (0.01 .. 2 m)")
    if not path.is_file():
        raise OwnObjectError(f"{field}.mesh: {path}: no such file")
    size = path.stat().st_size
    if size > DEFAULT_MAX_BYTES:
        raise OwnObjectError(f"{field}.mesh: {path}: {size} bytes, over the {DEFAULT_MAX_BYTES} a mesh may be")
    try:
        extent = largest_extent(path)
    except (ValueError, OSError, IndexError, KeyError) as exc:
        raise OwnObjectError(f"{field}.mesh: {path}: not a mesh trimesh can read ({exc})") from None
    if not np.isfinite(extent) or extent <= 0:
        raise OwnObjectError(f"{field}.mesh: {path}: the mesh is empty or not finite")
    if obj.largest_side is not None:
        scale, units, side = obj.largest_side / extent, "m", obj.largest_side
    else:
        scale, units, side = 1.0, obj.units, extent * UNITS_TO_METRES[obj.units]
        if not 0.01 <= side <= 2.0:
            likely = [f"units: {u} ({extent * f:.3g} m)" for u, f in UNITS_TO_METRES.items() if 0.01 <= extent * f <= 2]
            hint = f"give {' or '.join(likely)} or largest_side" if likely else "give largest_side"
            raise OwnObjectError(
                f"{field}: {path}: largest side {side:.3g} m in {obj.units} is not a hand-held size: {hint}"
            )
    large = side >= LARGE_SIDE if obj.large is None else bool(obj.large)
    return ObjectEntry(obj.object_id, FILE + str(path.resolve()), scale, large, units, obj.label or obj.object_id)


def folder_objects(folder: Path, units: str) -> list[OwnObject]:
    """Every mesh file directly in ``folder`` (sorted by name), as own objects in ``units``."""
    if not folder.is_dir():
        raise OwnObjectError(f"own_object_folder: {folder}: no such folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise OwnObjectError(f"own_object_folder: {folder}: no mesh file ({', '.join(MESH_SUFFIXES)})")
    return [OwnObject(str(p.resolve()), units=units) for p in files]


def pybullet_data_dir() -> Path:
    return Path(pybullet_data.getDataPath())


def _normalised_scale(path: Path, largest: float) -> float:
    extent = largest_extent(path)
    if extent <= 0:
        raise MeshError(path, "the mesh is empty")
    return largest / extent


def catalogue(n_random: int = 1000) -> list[ObjectEntry]:
    """Every object the engine can use (random_urdfs 000 .. n_random - 1, then the named ones)."""
    root = pybullet_data_dir()
    entries = []
    for i in range(n_random):
        rel = f"random_urdfs/{i:03d}/{i:03d}.obj"
        if (root / rel).is_file():
            entries.append(ObjectEntry(f"random_{i:03d}", rel, RANDOM_URDF_SCALE, False))
    for table, large in ((NAMED_SMALL, False), (NAMED_LARGE, True)):
        for object_id, (rel, largest) in table.items():
            if (root / rel).is_file():
                entries.append(ObjectEntry(object_id, rel, _normalised_scale(root / rel, largest), large))
    for object_id, size in BOXES.items():
        entries.append(ObjectEntry(object_id, "box:" + "x".join(f"{s:g}" for s in size), 1.0, object_id in LARGE_BOXES))
    return entries


def split_of(object_id: str, seed: int, fractions: tuple[float, float], pinned: dict[str, str]) -> str:
    """ "train", "validation" or "test" for an object; ``fractions`` = (test, validation)."""
    if object_id in pinned:
        return pinned[object_id]
    u = int(hashlib.sha256(f"{seed}:{object_id}".encode()).hexdigest()[:12], 16) / float(16**12)
    return "test" if u < fractions[0] else "validation" if u < fractions[0] + fractions[1] else "train"


def prepare_mesh(entry: ObjectEntry, out_dir: Path) -> Path:
    """The cleaned watertight mesh of ``entry`` as ``out_dir/<id>.ply`` (reused when present)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    ply = out_dir / f"{entry.object_id}.ply"
    report = out_dir / f"{entry.object_id}.json"
    recipe: dict = {"source": entry.source, "scale": entry.scale}
    if entry.units != "m":  # catalogue entries keep their recipe (and their cleaned meshes)
        recipe["units"] = entry.units
    if entry.source.startswith(FILE):
        recipe["sha256"] = sha256_file(entry.source[len(FILE) :])
    if ply.is_file() and report.is_file() and json.loads(report.read_text()).get("recipe") == recipe:
        return ply
    ply.unlink(missing_ok=True)
    if entry.source.startswith("box:"):
        size = [float(s) for s in entry.source[4:].split("x")]
        raw = out_dir / f".{entry.object_id}.raw.ply"
        trimesh.creation.box(extents=size).export(raw)
        clean_mesh(raw, ply, report, CleanConfig())
        raw.unlink()
    elif entry.source.startswith(FILE):
        clean_mesh(Path(entry.source[len(FILE) :]), ply, report, CleanConfig(scale=entry.scale, units=entry.units))
    else:
        clean_mesh(pybullet_data_dir() / entry.source, ply, report, CleanConfig(scale=entry.scale))
    data = json.loads(report.read_text())
    data["recipe"] = recipe
    report.write_text(json.dumps(data, indent=1))
    return ply
