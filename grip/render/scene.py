"""Offscreen rendering of triangle meshes: moderngl on EGL (Mesa llvmpipe on machines without a GPU).

* ``Camera``: look-at, vertical field of view, near/far, image size; ``project`` maps world
  points to pixel coordinates with exactly the matrix the shader uses.
* ``Renderer``: all renderers share the process's one GL context and shader program;
  meshes keep their GPU buffers across frames and are updated in place; ``render`` draws
  into a framebuffer reused per (size, samples) and reads back (H, W, 3) uint8, into a
  caller's array if given; ``begin`` / ``draw_view`` / ``read`` compose several views
  (close-ups, insets) in one image with one readback: on llvmpipe a preview's draw time fell by a
  quarter at 480 x 360 and a sixth at 1920 x 720 against a readback per view. Multisampling is
  per call: off by default, since on llvmpipe 4x MSAA costs about 3x the draw time (stills use it).
* Deterministic: the same meshes, colours and camera give the same bytes.
* Shading: per-vertex normals recomputed from the vertices each frame (area-weighted face
  normals, one sparse product), Lambert from a headlight and a fixed key light (both in
  camera space, so any view is lit) plus ambient; two-sided; lit per vertex (on llvmpipe a
  fragment shader that only passes the colour on took 5-15 % off a 1920 x 720 preview's draw time).
* Camera helpers: ``fit_camera`` frames a box tightly from a direction; ``wide_camera``
  frames a whole sequence (body + object); ``follow_cameras`` frames per-frame boxes (the
  active hands and the object) with a temporal Gaussian so the close-up does not jitter.

Conventions: world z up, metres. Pixel coordinates are (x right, y down) with the image's
top-left corner at (0, 0): pixel ``[row, col]`` covers ``[col, col + 1) x [row, row + 1)``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import moderngl
import numpy as np
import scipy.sparse
from scipy.ndimage import gaussian_filter1d

log = logging.getLogger(__name__)

# Colour code (linear RGB in [0, 1]): the paper's input hands blue, generated hands pink.
COLORS: dict[str, tuple[float, float, float]] = {
    "background": (0.94, 0.95, 0.97),
    "body": (0.80, 0.80, 0.80),
    "input_hand": (0.30, 0.52, 0.92),
    "output_hand": (0.96, 0.52, 0.70),
    "object": (0.96, 0.68, 0.16),
    "contact": (0.20, 0.80, 0.30),
    "penetration": (0.90, 0.08, 0.08),
}
UP = np.array([0.0, 0.0, 1.0])
WIDE_ELEVATION = 15.0  # degrees above the horizon
CLOSE_ELEVATION = 30.0

_VERTEX_SHADER = """
#version 330
uniform mat4 view_projection;
uniform mat4 view;
uniform vec3 key_direction;
uniform float ambient;
uniform float head_strength;
uniform float key_strength;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_color;
out vec3 v_color;
void main() {
    gl_Position = view_projection * vec4(in_position, 1.0);
    vec3 position = (view * vec4(in_position, 1.0)).xyz;
    vec3 normal = mat3(view) * in_normal;
    float len = length(normal);
    vec3 to_eye = normalize(-position);
    vec3 n = len > 1e-20 ? normal / len : to_eye;
    if (dot(n, to_eye) < 0.0) n = -n;
    float head = max(dot(n, to_eye), 0.0);
    float key = max(dot(n, key_direction), 0.0);
    v_color = min(in_color * (ambient + head_strength * head + key_strength * key), vec3(1.0));
}
"""

_FRAGMENT_SHADER = """
#version 330
in vec3 v_color;
out vec4 f_color;
void main() {
    f_color = vec4(v_color, 1.0);
}
"""


class RenderError(ValueError):
    """Bad input to the renderer or the previews; the message names the file or the field."""


# -- camera ------------------------------------------------------------------------------


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


@dataclass
class Camera:
    """A pinhole look-at camera.

    Attributes:
        eye, target: (3,) world positions; up: (3,) world up hint.
        fov_y: vertical field of view in degrees; near, far: clip distances (m).
        width, height: image size in pixels.
    """

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray = field(default_factory=lambda: UP.copy())
    fov_y: float = 35.0
    near: float = 0.05
    far: float = 20.0
    width: int = 640
    height: int = 480

    def axes(self) -> np.ndarray:
        """(3, 3) rows (right, up, back) of the camera frame in world coordinates."""
        back = _normalize(np.asarray(self.eye, float) - np.asarray(self.target, float))
        right = np.cross(np.asarray(self.up, float), back)
        if np.linalg.norm(right) < 1e-9:  # looking along ``up``: pick any perpendicular
            right = np.cross([0.0, 1.0, 0.0] if abs(back[1]) < 0.9 else [1.0, 0.0, 0.0], back)
        right = _normalize(right)
        return np.stack([right, np.cross(back, right), back])

    def view_matrix(self) -> np.ndarray:
        """(4, 4) float32 world -> camera (OpenGL: camera looks along -z)."""
        axes = self.axes()
        view = np.eye(4)
        view[:3, :3] = axes
        view[:3, 3] = -axes @ np.asarray(self.eye, float)
        return view.astype(np.float32)

    def projection_matrix(self) -> np.ndarray:
        """(4, 4) float32 OpenGL perspective projection."""
        f = 1.0 / math.tan(math.radians(self.fov_y) / 2)
        n, fa = float(self.near), float(self.far)
        proj = np.zeros((4, 4))
        proj[0, 0] = f * self.height / self.width
        proj[1, 1] = f
        proj[2, 2] = (fa + n) / (n - fa)
        proj[2, 3] = 2 * fa * n / (n - fa)
        proj[3, 2] = -1.0
        return proj.astype(np.float32)

    def view_projection(self) -> np.ndarray:
        """(4, 4) float32: the matrix the vertex shader applies to world positions."""
        return (self.projection_matrix().astype(np.float64) @ self.view_matrix().astype(np.float64)).astype(np.float32)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> (..., 2) pixel coordinates (x right, y down); NaN behind the camera."""
        points = np.asarray(points, dtype=np.float64)
        clip = points @ self.view_projection().astype(np.float64)[:, :3].T + self.view_projection()[:, 3]
        w = clip[..., 3:4]
        ndc = clip[..., :2] / np.where(w > 0, w, np.nan)
        return np.stack([(ndc[..., 0] + 1) * 0.5 * self.width, (1 - ndc[..., 1]) * 0.5 * self.height], axis=-1)


def view_direction(facing: np.ndarray, azimuth_deg: float = 0.0, elevation_deg: float = 20.0) -> np.ndarray:
    """(3,) unit vector from the subject to the camera.

    ``facing`` (3,) is where the subject faces (its horizontal part is used); azimuth turns the
    camera towards the subject's right (positive) or left, elevation raises it.
    """
    f = np.asarray(facing, dtype=np.float64).copy()
    f[2] = 0.0
    f = _normalize(f) if np.linalg.norm(f) > 1e-9 else np.array([0.0, -1.0, 0.0])
    right = np.cross(f, UP)
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    horizontal = math.cos(a) * f + math.sin(a) * right
    return _normalize(math.cos(e) * horizontal + math.sin(e) * UP)


def fit_camera(
    lo: np.ndarray,
    hi: np.ndarray,
    direction: np.ndarray,
    width: int = 640,
    height: int = 480,
    fov_y: float = 35.0,
    margin: float = 1.1,
) -> Camera:
    """The camera looking at the centre of the box ``lo``, ``hi`` (3,) from ``direction`` (3,), closest with
    all 8 corners inside the image (field of view shrunk by ``margin``)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = 0.5 * (lo + hi)
    cam = Camera(eye=centre + direction, target=centre, fov_y=fov_y, width=width, height=height)
    right, up, back = cam.axes()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - centre
    tan_y = math.tan(math.radians(fov_y) / 2) / margin
    tan_x = tan_y * width / height
    # corner depth = d - rel.back must satisfy |rel.right| <= tan_x depth and |rel.up| <= tan_y depth
    along = corners @ back
    need = np.maximum(np.abs(corners @ right) / tan_x, np.abs(corners @ up) / tan_y) + along
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    distance = max(float(need.max()), float(along.max()) + 0.05, 2 * radius * 0.25)
    cam.eye = centre + distance * np.asarray(direction, float) / np.linalg.norm(direction)
    cam.near = max(0.01, 0.02 * distance)  # whatever is between the camera and the box stays visible
    cam.far = distance + 2 * radius + 5.0
    return cam


def wide_camera(
    points: np.ndarray, facing: np.ndarray, width: int = 640, height: int = 480, azimuth_deg: float = 25.0
) -> Camera:
    """One static camera framing all ``points`` (..., 3) (e.g. body and object over every frame)."""
    flat = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    direction = view_direction(facing, azimuth_deg, elevation_deg=WIDE_ELEVATION)
    return fit_camera(flat.min(0), flat.max(0), direction, width, height, fov_y=35.0, margin=1.08)


def smooth_boxes(lo: np.ndarray, hi: np.ndarray, sigma_frames: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian low-pass (sigma in frames, edges held) of per-frame boxes ``lo``, ``hi`` (T, 3)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if sigma_frames <= 0 or len(lo) < 2:
        return lo, hi
    return (
        gaussian_filter1d(lo, sigma_frames, axis=0, mode="nearest"),
        gaussian_filter1d(hi, sigma_frames, axis=0, mode="nearest"),
    )


def follow_cameras(
    lo: np.ndarray,
    hi: np.ndarray,
    facing: np.ndarray,
    width: int = 640,
    height: int = 480,
    azimuth_deg: float = 35.0,
    smooth_frames: float = 6.0,
) -> list[Camera]:
    """Per-frame close-up cameras framing the boxes ``lo``, ``hi`` (T, 3), smoothed over time.

    The box corners are low-pass filtered (``smooth_boxes``) before fitting and the view
    direction is fixed, so the close-up follows without jitter.
    """
    lo, hi = smooth_boxes(lo, hi, smooth_frames)
    direction = view_direction(facing, azimuth_deg, elevation_deg=CLOSE_ELEVATION)
    return [fit_camera(a, b, direction, width, height, fov_y=35.0, margin=1.15) for a, b in zip(lo, hi, strict=True)]


# -- per-vertex colours and normals ---------------------------------------------------------


def distance_colors(
    distances: np.ndarray,
    base: tuple[float, float, float] = COLORS["output_hand"],
    contact_m: float = 0.005,
    falloff_m: float = 0.02,
) -> np.ndarray:
    """(..., V) signed distances (m, negative inside) -> (..., V, 3) colours.

    Penetrating vertices are red, vertices within ``contact_m`` green, and the colour fades
    back to ``base`` over ``falloff_m`` beyond that.
    """
    d = np.asarray(distances, dtype=np.float64)[..., None]
    base_c = np.asarray(base, dtype=np.float64)
    t = np.clip((d - contact_m) / falloff_m, 0.0, 1.0)
    colors = (1 - t) * np.asarray(COLORS["contact"]) + t * base_c
    return np.where(d < 0, np.asarray(COLORS["penetration"]), colors).astype(np.float32)


class VertexNormals:
    """Area-weighted vertex normals of a fixed topology: one sparse (V, F) product per frame."""

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        faces = np.asarray(faces, dtype=np.int64)
        rows = faces.reshape(-1)
        cols = np.repeat(np.arange(len(faces)), 3)
        ones = np.ones(len(rows), dtype=np.float32)
        self.faces = faces
        self.incidence = scipy.sparse.csr_matrix((ones, (rows, cols)), shape=(n_vertices, len(faces)))

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        """(V, 3) -> (V, 3) float32 unnormalised normals (the shader normalises)."""
        v = np.asarray(vertices, dtype=np.float32)
        a, b, c = v[self.faces[:, 0]], v[self.faces[:, 1]], v[self.faces[:, 2]]
        return np.asarray(self.incidence @ np.cross(b - a, c - a), dtype=np.float32)


# -- GL context, program, meshes -------------------------------------------------------------

_CONTEXT = None
_PROGRAMS: dict[int, object] = {}


def gl_context():
    """The process's one standalone moderngl context (EGL, headless), created on first use."""
    global _CONTEXT
    if _CONTEXT is None:
        start = time.perf_counter()
        try:
            _CONTEXT = moderngl.create_standalone_context(backend="egl")
        except Exception as exc:  # no EGL: fall back to the platform default (GLX / WGL / CGL)
            log.warning("EGL context failed (%s); trying the default backend", exc)
            try:
                _CONTEXT = moderngl.create_standalone_context()
            except Exception as exc2:
                raise RenderError(f"cannot create an OpenGL 3.3 context: {exc2}") from exc2
        log.info(
            "OpenGL context %s (%s) in %.2f s",
            _CONTEXT.info["GL_RENDERER"],
            _CONTEXT.info["GL_VERSION"],
            time.perf_counter() - start,
        )
    return _CONTEXT


def _program(ctx):
    key = id(ctx)
    if key not in _PROGRAMS:
        _PROGRAMS[key] = ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
    return _PROGRAMS[key]


def _as_color(color, n_vertices: int, what: str) -> np.ndarray:
    """(3,) or (V, 3) colour in [0, 1] -> (V, 3) float32."""
    c = np.asarray(color, dtype=np.float32)
    if c.shape == (3,):
        return np.broadcast_to(c, (n_vertices, 3))
    if c.shape != (n_vertices, 3):
        raise RenderError(f"{what}: colours have shape {c.shape}, expected (3,) or ({n_vertices}, 3)")
    return c


class Mesh:
    """A triangle mesh on the GPU: fixed faces, vertex positions and colours updated in place."""

    def __init__(self, renderer: Renderer, faces: np.ndarray, n_vertices: int, color, name: str = "mesh") -> None:
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise RenderError(f"{name}: faces have shape {faces.shape}, expected (F > 0, 3)")
        if faces.min() < 0 or faces.max() >= n_vertices:
            raise RenderError(f"{name}: face indices outside [0, {n_vertices})")
        ctx = renderer.ctx
        self.name = name
        self.n_vertices = int(n_vertices)
        self.visible = True
        self.normals = VertexNormals(faces, n_vertices)
        size = self.n_vertices * 12
        self._positions = ctx.buffer(reserve=size)
        self._normal_buffer = ctx.buffer(reserve=size)
        self._colors = ctx.buffer(reserve=size)
        self._indices = ctx.buffer(faces.astype(np.uint32).tobytes())
        self.vao = ctx.vertex_array(
            renderer.program,
            [
                (self._positions, "3f", "in_position"),
                (self._normal_buffer, "3f", "in_normal"),
                (self._colors, "3f", "in_color"),
            ],
            index_buffer=self._indices,
            index_element_size=4,
        )
        self.bounds = (np.zeros(3), np.zeros(3))
        self.set_color(color)

    def set_vertices(self, vertices: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Upload (V, 3) positions (and their normals, computed here when not given)."""
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        if v.shape != (self.n_vertices, 3):
            raise RenderError(f"{self.name}: vertices have shape {v.shape}, expected ({self.n_vertices}, 3)")
        n = self.normals(v) if normals is None else np.ascontiguousarray(normals, dtype=np.float32)
        self._positions.write(v)
        self._normal_buffer.write(n)
        self.bounds = (v.min(0), v.max(0))

    def set_color(self, color) -> None:
        """One (3,) colour for the mesh or (V, 3) per-vertex colours, in [0, 1]."""
        self._colors.write(np.ascontiguousarray(_as_color(color, self.n_vertices, self.name)))

    def release(self) -> None:
        """Free the mesh's GPU buffers."""
        for obj in (self.vao, self._positions, self._normal_buffer, self._colors, self._indices):
            obj.release()


class Renderer:
    """Draws meshes into reused framebuffers (one per image size and sample count) and reads them back.

    ``samples``: default MSAA sample count (0 or 1: none); ``ambient`` and ``key_direction``
    (camera space: x right, y up, z towards the viewer) set the lighting.
    """

    def __init__(
        self,
        samples: int = 0,
        background: tuple[float, float, float] = COLORS["background"],
        ambient: float = 0.28,
        key_direction: tuple[float, float, float] = (-0.45, 0.6, 0.65),
    ) -> None:
        self.ctx = gl_context()
        self.program = _program(self.ctx)
        self.samples = int(samples)
        self.background = tuple(float(c) for c in background)
        self.meshes: list[Mesh] = []
        self._targets: dict[tuple[int, int, int], tuple] = {}
        self._current: tuple | None = None  # (framebuffer, image height) of the image being drawn
        key = np.asarray(key_direction, dtype=np.float64)
        self._lighting = {
            "key_direction": tuple(float(x) for x in key / np.linalg.norm(key)),
            "ambient": float(ambient),
            "head_strength": 0.55,
            "key_strength": 0.3,
        }

    def add_mesh(self, faces: np.ndarray, n_vertices: int, color=COLORS["body"], name: str = "mesh") -> Mesh:
        """A new mesh drawn by every ``render`` while ``mesh.visible``."""
        mesh = Mesh(self, faces, n_vertices, color, name)
        self.meshes.append(mesh)
        return mesh

    def _samples(self, samples: int | None) -> int:
        samples = self.samples if samples is None else int(samples)
        return min(samples, self.ctx.max_samples) if samples > 1 else 0

    def _target(self, width: int, height: int, samples: int) -> tuple:
        """(draw framebuffer, resolve framebuffer or None, readback buffer) for one size, made once."""
        key = (int(width), int(height), samples)
        if key not in self._targets:
            ctx = self.ctx
            size = key[:2]
            color = ctx.renderbuffer(size, components=4, samples=samples)
            depth = ctx.depth_renderbuffer(size, samples=samples)
            draw = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4)]) if samples else None
            buffer = np.empty((size[1], size[0], 3), dtype=np.uint8)
            self._targets[key] = (draw, resolve, buffer)
        return self._targets[key]

    def draw(self, camera: Camera, samples: int | None = None) -> None:
        """Draw the visible meshes seen by ``camera`` (no readback); ``samples`` overrides the MSAA count."""
        self.begin(camera.width, camera.height, samples)
        self.draw_view(camera)

    def begin(self, width: int, height: int, samples: int | None = None) -> None:
        """Start a (W, H) image: bind its framebuffer and clear it; ``draw_view`` then fills parts of it."""
        draw, _, _ = self._target(width, height, self._samples(samples))
        draw.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        draw.viewport = (0, 0, width, height)
        draw.clear(*self.background, 1.0, depth=1.0)
        self._current = (draw, int(height))
        for name, value in self._lighting.items():
            self.program[name].value = value

    def draw_view(self, camera: Camera, left: int = 0, top: int = 0, clear: bool = False) -> None:
        """Draw the visible meshes seen by ``camera`` into the (camera.width, camera.height) region of the
        image ``begin`` started whose top-left pixel is (``left``, ``top``); ``clear``: clear that region
        first (colour and depth: a view drawn over another, e.g. an inset)."""
        fbo, height = self._current
        bottom = height - top - camera.height  # GL counts rows from the bottom
        region = (int(left), int(bottom), int(camera.width), int(camera.height))
        if clear:
            fbo.clear(*self.background, 1.0, depth=1.0, viewport=region)
        fbo.viewport = region
        self.program["view_projection"].write(np.ascontiguousarray(camera.view_projection().T))
        self.program["view"].write(np.ascontiguousarray(camera.view_matrix().T))
        for mesh in self.meshes:
            if mesh.visible:
                mesh.vao.render(moderngl.TRIANGLES)

    def read(self, width: int, height: int, out: np.ndarray | None = None, samples: int | None = None) -> np.ndarray:
        """(H, W, 3) uint8 of the last ``draw`` at that size, top row first; written into ``out`` if given."""
        draw, resolve, buffer = self._target(width, height, self._samples(samples))
        source = draw
        draw.viewport = (0, 0, width, height)
        if resolve is not None:
            self.ctx.copy_framebuffer(resolve, draw)
            source = resolve
        source.read_into(buffer, viewport=(0, 0, width, height), components=3, alignment=1)
        if out is None:
            return buffer[::-1].copy()
        np.copyto(out, buffer[::-1])
        return out

    def sync(self, width: int, height: int, samples: int | None = None) -> None:
        """Wait until the last ``draw`` at that size is rasterised, without reading it back (one pixel is
        read: llvmpipe rasterises lazily, and a frame cleared before anyone reads it is never drawn)."""
        draw, _, _ = self._target(width, height, self._samples(samples))
        draw.read(viewport=(0, 0, 1, 1), components=3)

    def render(self, camera: Camera, out: np.ndarray | None = None, samples: int | None = None) -> np.ndarray:
        """Draw and read back: (H, W, 3) uint8 (into ``out``, e.g. a view of a bigger frame, if given)."""
        self.draw(camera, samples)
        return self.read(camera.width, camera.height, out, samples)

    def release(self) -> None:
        """Free this renderer's buffers and framebuffers (the context and program stay)."""
        for mesh in self.meshes:
            mesh.release()
        self.meshes.clear()
        for draw, resolve, _ in self._targets.values():
            for fbo in (draw, resolve):
                if fbo is not None:
                    for att in (*fbo.color_attachments, fbo.depth_attachment):
                        if att is not None:
                            att.release()
                    fbo.release()
        self._targets.clear()
