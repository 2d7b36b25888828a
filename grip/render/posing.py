"""A sequence's frames posed on the CPU in batches and uploaded into one renderer's meshes.

``SequencePoser`` poses the body (``grip.body.skinning.BodySkinner``: the body without its hands),
both sides' hand surfaces (the fast path, ``HandPoser.surfaces``) and the object for ``CHUNK`` frames
at a time and yields them as ``Posed`` batches; ``SequenceScene`` holds one renderer's meshes for the
sequence (body, each side's hands coloured input blue / upgraded pink, object) and updates their GPU
buffers in place per frame.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import torch
import trimesh

from grip.body.skinning import POSE_THREADS, BodySkinner, body_faces_without_hands
from grip.data.sequence import Sequence
from grip.files import write_npz
from grip.mesh.simplify import subset_decimation
from grip.paths import cache_dir
from grip.render.scene import COLORS, Renderer, RenderError
from grip.runtime import torch_threads

CHUNK = 64  # frames posed per batch
COARSE_BODY_FACES = 4000  # the body in small views (the whole-body inset): triangles under a pixel there
_COARSE_BODIES: dict[str, tuple[np.ndarray, np.ndarray]] = {}
SIDE_LABELS = {"input": "input hands", "output": "upgraded hands"}
HAND_COLORS = {"input": COLORS["input_hand"], "output": COLORS["output_hand"]}


# -- posing ---------------------------------------------------------------------------------


@dataclass
class Posed:
    """Frames ``start .. start + B`` ready to draw.

    Attributes:
        body: side -> (B, V, 3) full-body vertices (both sides share one array when the
            rotations differ only in the fingers).
        hands: side -> [(B, Vh + 1, 3) left, right] closed hand surfaces.
        object_vertices, object_normals: (B, Vo, 3).
    """

    start: int
    body: dict[str, np.ndarray]
    hands: dict[str, list[np.ndarray]]
    object_vertices: np.ndarray
    object_normals: np.ndarray


class SequencePoser:
    """Batched posing of one sequence (body, both sides' hands, object) on the CPU."""

    def __init__(self, body, seq: Sequence, mesh, rotations: dict[str, np.ndarray]) -> None:
        self.body = body
        self.seq = seq
        self.shape = torch.as_tensor(np.asarray(seq.shape), dtype=body.dtype)
        self.poser = body.hand_poser(self.shape)
        self.rotations = rotations
        self.translation = np.asarray(seq.root_transl, dtype=np.float32)
        fingers = body.finger_joint_index().reshape(-1).numpy()
        others = np.setdiff1d(np.arange(body.n_joints), fingers)
        self.shared_body = len(rotations) > 1 and np.array_equal(
            rotations["input"][:, others], rotations["output"][:, others]
        )
        try:
            shaded = trimesh.graph.smooth_shade(mesh, angle=np.radians(30))
        except Exception:  # odd meshes: plain vertex normals
            shaded = mesh
        self.object_faces = np.asarray(shaded.faces)
        self.object_rest = np.asarray(shaded.vertices, dtype=np.float64)
        self.object_rest_normals = np.asarray(shaded.vertex_normals, dtype=np.float64)
        self.object_corners = np.asarray(mesh.bounding_box.vertices, dtype=np.float64)
        n_vertices = getattr(body, "n_vertices", None)
        if n_vertices is None:
            with torch.no_grad():
                side = next(iter(rotations))
                n_vertices = int(body.forward(self.shape, *self._torch(side, slice(0, 1))).vertices.shape[1])
        self.n_body_vertices = int(n_vertices)
        self.skinner = BodySkinner(body, self.shape, self.n_body_vertices)

    def _torch(self, side: str, index) -> tuple[torch.Tensor, torch.Tensor]:
        rot = torch.as_tensor(self.rotations[side][index], dtype=self.body.dtype)
        return rot, torch.as_tensor(self.translation[index], dtype=self.body.dtype)

    def hands(self, side: str, index) -> list[np.ndarray]:
        """[(B, Vh + 1, 3) left, right] hand surfaces of frames ``index`` (a slice or an index array)."""
        with torch.no_grad(), torch_threads(POSE_THREADS):
            return [s.float().numpy() for s in self.poser.surfaces(*self._torch(side, index))]

    def body_vertices(self, side: str, index) -> np.ndarray:
        """(B, V, 3) float32 full body of frames ``index``."""
        return self.skinner(*self._torch(side, index))

    def object_pose(self, index) -> tuple[np.ndarray, np.ndarray]:
        """(B, Vo, 3) vertices and normals of the object in frames ``index``."""
        rot = np.asarray(self.seq.object_rotation[index], dtype=np.float64)
        transl = np.asarray(self.seq.object_transl[index], dtype=np.float64)
        verts = np.einsum("bij,vj->bvi", rot, self.object_rest) + transl[:, None]
        normals = np.einsum("bij,vj->bvi", rot, self.object_rest_normals)
        return verts.astype(np.float32), normals.astype(np.float32)

    def object_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) lo and hi of the object's oriented bounding-box corners in the world."""
        corners = np.einsum("tij,cj->tci", self.seq.object_rotation, self.object_corners)
        corners = corners + np.asarray(self.seq.object_transl)[:, None]
        return corners.min(1), corners.max(1)

    def chunks(self, frames: list[int] | None = None, chunk: int = CHUNK):
        """Yield ``Posed`` batches over all frames in order (or over the listed frames, one by one)."""
        spans = [(s, min(s + chunk, self.seq.n_frames)) for s in range(0, self.seq.n_frames, chunk)]
        if frames is not None:
            spans = [(f, f + 1) for f in frames]
        for start, stop in spans:
            index = slice(start, stop)
            bodies, hands = {}, {}
            for side in self.rotations:
                if side == "output" and self.shared_body:
                    bodies[side] = bodies["input"]
                else:
                    bodies[side] = self.body_vertices(side, index)
                hands[side] = self.hands(side, index)
            verts, normals = self.object_pose(index)
            yield Posed(start, bodies, hands, verts, normals)


# -- the scene on the GPU -------------------------------------------------------------------


def coarse_body(body, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index (V',) into the body's vertices, faces (F', 3) into ``vertices[index]``): ``faces`` (the
    body without its hands) decimated to ``COARSE_BODY_FACES`` on the model's default shape at rest, so
    the same model gives the same coarse mesh in any sequence. Kept per process and in the grip cache
    (``cache_dir()/grip/render``, keyed by the rest mesh's bytes): the decimation takes about 0.5 s."""
    with torch.no_grad():
        rest = body.forward(body.default_shape(), body.identity_rotations(1), torch.zeros(1, 3, dtype=body.dtype))
    vertices = rest.vertices[0].double().numpy()
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    digest = hashlib.sha256(vertices.tobytes() + faces.tobytes() + str(COARSE_BODY_FACES).encode()).hexdigest()[:20]
    if digest not in _COARSE_BODIES:
        path = cache_dir() / "grip" / "render" / f"coarse_body_{digest}.npz"
        try:
            with np.load(path, allow_pickle=False) as cached:
                index, coarse = cached["index"], cached["faces"]
            if not (index.max() < len(vertices) and coarse.max() < len(index) and coarse.min() >= 0):
                raise ValueError(f"{path}: indices out of range")
        except (OSError, KeyError, ValueError):  # absent, unreadable or not this body's: build it again
            index, coarse = subset_decimation(vertices, faces, COARSE_BODY_FACES)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_npz(path, {"index": index, "faces": coarse})
        _COARSE_BODIES[digest] = (index, coarse)
    return _COARSE_BODIES[digest]


def _check_hand_colors(poser: SequencePoser, hand_colors: dict) -> dict[str, list[np.ndarray]]:
    """Validated {side: [left (T, Vl + 1, 3), right (T, Vr + 1, 3)] float32} per-vertex hand colours."""
    out = {}
    for side, colors in hand_colors.items():
        if side not in poser.rotations:
            raise RenderError(f"{side}_hand_colors: this preview has no {side} hands")
        if len(colors) != 2:
            raise RenderError(f"{side}_hand_colors: expected one array per hand (left, right), got {len(colors)}")
        out[side] = []
        for hand, c in zip(poser.body.hands, colors, strict=True):
            c = np.asarray(c, dtype=np.float32)
            expect = (poser.seq.n_frames, len(hand.surface_vertices) + 1, 3)
            if c.shape != expect:
                raise RenderError(f"{side}_hand_colors[{hand.side}] has shape {c.shape}, expected {expect}")
            out[side].append(c)
    return out


class SequenceScene:
    """One renderer's meshes for a sequence: body without hands, both sides' hands, object.

    ``hand_colors``: optional {side: [left, right]}, (T, Vh + 1, 3) per-vertex colours of that
    side's hand surfaces per frame (e.g. ``distance_colors`` of their distances to the object,
    penetration in red); without them each side has its one colour.
    """

    def __init__(self, renderer: Renderer, poser: SequencePoser, hand_colors: dict | None = None) -> None:
        body = poser.body
        self.renderer = renderer
        self.poser = poser
        self.hand_colors = _check_hand_colors(poser, hand_colors or {})
        faces = body_faces_without_hands(body)
        self.body_mesh = renderer.add_mesh(faces, poser.n_body_vertices, COLORS["body"], "body")
        self.coarse_index, coarse_faces = coarse_body(body, faces)
        self.coarse_body = renderer.add_mesh(coarse_faces, len(self.coarse_index), COLORS["body"], "body (coarse)")
        self.coarse_body.visible = False
        self.hand_meshes = {
            side: [
                renderer.add_mesh(h.surface_faces, len(h.surface_vertices) + 1, HAND_COLORS[side], f"{side} {h.side}")
                for h in body.hands
            ]
            for side in poser.rotations
        }
        self.object_mesh = renderer.add_mesh(
            poser.object_faces, len(poser.object_rest), COLORS["object"], "object " + poser.seq.object_id
        )
        self._body_source: dict[bool, np.ndarray | None] = {False: None, True: None}  # per coarse/full mesh
        self.labels = dict(SIDE_LABELS)  # what each side's hands are, e.g. "ground-truth hands"

    def update(self, posed: Posed, k: int) -> None:
        """Upload frame ``posed.start + k``: every side's hands and the object (the body per ``show``)."""
        self._posed, self._k = posed, k
        self._body_source = {False: None, True: None}
        for side, meshes in self.hand_meshes.items():
            colors = self.hand_colors.get(side)
            for h, (mesh, surf) in enumerate(zip(meshes, posed.hands[side], strict=True)):
                mesh.set_vertices(surf[k])
                if colors is not None:
                    mesh.set_color(colors[h][posed.start + k])
        self.object_mesh.set_vertices(posed.object_vertices[k], posed.object_normals[k])

    def show(self, side: str, coarse: bool = False) -> None:
        """Make ``side``'s hands (and body) the visible ones; ``coarse``: the coarse body (small views)."""
        body = self._posed.body[side]
        if self._body_source[coarse] is not body:
            if coarse:
                self.coarse_body.set_vertices(body[self._k][self.coarse_index])
            else:
                self.body_mesh.set_vertices(body[self._k])
            self._body_source[coarse] = body
        self.body_mesh.visible, self.coarse_body.visible = not coarse, coarse
        for s, meshes in self.hand_meshes.items():
            for mesh in meshes:
                mesh.visible = s == side
