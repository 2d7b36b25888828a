"""The synthetic engine's objects: real meshes from ``pybullet_data`` (zlib licence).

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

The split is deterministic: ``test_objects`` and ``validation_objects`` are pinned by
name; every other object goes to test / validation / train by a hash of its id and
the split seed, with the configured fractions.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

from grip.mesh.clean import CleanConfig, clean_mesh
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


@dataclass(frozen=True)
class ObjectEntry:
    """One catalogue object: ``source`` is a path under pybullet_data, or "box:WxDxH"."""

    object_id: str
    source: str
    scale: float  # for sources; boxes carry their size in ``source``
    large: bool


def pybullet_data_dir() -> Path:
    return Path(pybullet_data.getDataPath())


def _normalised_scale(path: Path, largest: float) -> float:
    mesh = trimesh.load(path, force="mesh", process=False)
    extent = float(np.max(mesh.extents)) if len(mesh.vertices) else 0.0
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
    recipe = {"source": entry.source, "scale": entry.scale}
    if ply.is_file() and report.is_file() and json.loads(report.read_text()).get("recipe") == recipe:
        return ply
    ply.unlink(missing_ok=True)
    if entry.source.startswith("box:"):
        size = [float(s) for s in entry.source[4:].split("x")]
        raw = out_dir / f".{entry.object_id}.raw.ply"
        trimesh.creation.box(extents=size).export(raw)
        clean_mesh(raw, ply, report, CleanConfig())
        raw.unlink()
    else:
        clean_mesh(pybullet_data_dir() / entry.source, ply, report, CleanConfig(scale=entry.scale))
    data = json.loads(report.read_text())
    data["recipe"] = recipe
    report.write_text(json.dumps(data, indent=1))
    return ply
