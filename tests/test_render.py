"""Offscreen renderer (moderngl, EGL) and sequence previews (MP4, contact sheet)."""

from __future__ import annotations

import dataclasses
import re

import imageio.v3 as iio
import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from grip.body.skinning import BodySkinner, body_faces_without_hands
from grip.demo import BOX_HALF, make_demo_sequence
from grip.render.preview import render_preview, render_video
from grip.render.scene import (
    COLORS,
    Camera,
    Renderer,
    RenderError,
    distance_colors,
    fit_camera,
    follow_cameras,
    view_direction,
)
from grip.render.sheet import keyframes, sheet_layout

BACKGROUND = np.array([round(255 * c) for c in COLORS["background"]])


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    r = Renderer(samples=0)
    yield r
    r.release()


@pytest.fixture
def clean(renderer):
    """The module's renderer with no meshes."""
    for mesh in renderer.meshes:
        mesh.release()
    renderer.meshes.clear()
    return renderer


@pytest.fixture(scope="module")
def anny32():
    from grip.body.anny_backend import AnnyBody

    return AnnyBody(dtype=torch.float32)


@pytest.fixture(scope="module")
def demo(anny32):
    seq, flat, gt = make_demo_sequence(anny32, n_frames=30)
    return seq, flat, gt, trimesh.creation.box(extents=2 * BOX_HALF)


def _add(renderer: Renderer, mesh: trimesh.Trimesh, color):
    m = renderer.add_mesh(mesh.faces, len(mesh.vertices), color)
    m.set_vertices(mesh.vertices)
    return m


def _camera(**kw) -> Camera:
    return Camera(eye=np.array([0.3, -1.5, 0.4]), target=np.zeros(3), width=160, height=120, **kw)


# -- renderer --------------------------------------------------------------------------------


def test_views_drawn_into_regions_of_one_image_equal_their_own_renders(clean):
    """``begin`` + ``draw_view`` per region + one ``read``: each region holds exactly the pixels that view
    renders alone (the viewport maps whole pixels), and a cleared inset drawn over another view too."""
    _add(clean, trimesh.creation.box(extents=(0.3, 0.2, 0.25)), COLORS["object"])
    _add(clean, trimesh.creation.icosphere(2, 0.12).apply_translation([0.2, 0.0, 0.1]), COLORS["input_hand"])
    left, right = _camera(), Camera(eye=np.array([-1.2, 0.8, 0.6]), target=np.zeros(3), width=160, height=120)
    inset = Camera(eye=np.array([0.0, -2.5, 1.5]), target=np.zeros(3), width=48, height=40)
    alone = [clean.render(c) for c in (left, right, inset)]
    clean.begin(320, 120)
    clean.draw_view(left, left=0)
    clean.draw_view(right, left=160)
    clean.draw_view(inset, left=320 - 48, top=0, clear=True)
    image = clean.read(320, 120)
    pairs = [
        (image[:, :160], alone[0]),
        (image[40:, 160:], alone[1][40:]),
        (image[:, 160 : 320 - 48], alone[1][:, : 160 - 48]),
        (image[:40, 320 - 48 :], alone[2]),
    ]
    for got, want in pairs:  # the same pixels covered; colours interpolated from another origin round alike
        difference = np.abs(got.astype(int) - want.astype(int))
        assert difference.max() <= 1 and (difference > 0).mean() < 1e-3


def test_box_renders_its_colour_where_project_puts_it(clean):
    _add(clean, trimesh.creation.box(extents=(0.3, 0.3, 0.3)), COLORS["object"])
    cam = _camera()
    img = clean.render(cam)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    x, y = cam.project(np.zeros(3))
    assert np.allclose([x, y], [80, 60])  # the target is the image centre
    centre = img[int(y), int(x)].astype(int)
    # object colour (amber) under Lambert shading: clearly not background, red > green > blue
    assert np.abs(centre - BACKGROUND).max() > 60
    assert centre[0] > centre[1] > centre[2]
    assert np.array_equal(img[2, 2], BACKGROUND) and np.array_equal(img[-3, -3], BACKGROUND)


@pytest.mark.parametrize("point", [(0.0, 0.0, 0.0), (0.25, 0.1, 0.15), (-0.3, -0.2, -0.1)])
def test_project_matches_a_rendered_marker(clean, point):
    point = np.array(point)
    marker = trimesh.creation.icosphere(subdivisions=2, radius=0.012)
    marker.apply_translation(point)
    _add(clean, marker, (0.0, 0.0, 0.0))
    cam = _camera()
    img = clean.render(cam).astype(int)
    rows, cols = np.nonzero(np.abs(img - BACKGROUND).max(-1) > 30)
    assert len(rows) > 3
    found = np.array([cols.mean() + 0.5, rows.mean() + 0.5])  # pixel centres
    assert np.linalg.norm(found - cam.project(point)) < 1.5


def test_same_inputs_same_bytes(clean):
    box = trimesh.creation.box(extents=(0.3, 0.2, 0.4))
    box.apply_transform(trimesh.transformations.rotation_matrix(0.4, [0.3, 0.2, 1.0]))
    _add(clean, box, COLORS["output_hand"])
    cam = _camera()
    first = clean.render(cam).tobytes()
    assert clean.render(cam).tobytes() == first
    other = Renderer(samples=0)
    try:
        _add(other, box, COLORS["output_hand"])
        assert other.render(cam).tobytes() == first
    finally:
        other.release()


def test_per_vertex_colours_show_up(clean):
    # a subdivided quad facing the camera: left half painted red, right half green
    plane = trimesh.creation.box(extents=(0.6, 0.01, 0.4)).subdivide().subdivide()
    colors = np.where(plane.vertices[:, :1] < -0.05, COLORS["penetration"], COLORS["contact"])
    mesh = clean.add_mesh(plane.faces, len(plane.vertices), colors)
    mesh.set_vertices(plane.vertices)
    cam = Camera(eye=np.array([0.0, -1.2, 0.0]), target=np.zeros(3), width=160, height=120)
    img = clean.render(cam).astype(int)
    (lx, ly), (rx, ry) = cam.project(np.array([[-0.2, -0.005, 0.0], [0.2, -0.005, 0.0]]))
    left, right = img[int(ly), int(lx)], img[int(ry), int(rx)]
    assert left[0] > 2 * left[1] and left[0] > 2 * left[2]  # red
    assert right[1] > 2 * right[0] and right[1] > 2 * right[2]  # green
    mesh.set_color(COLORS["body"])  # one colour again: grey everywhere
    grey = clean.render(cam).astype(int)[int(ly), int(lx)]
    assert abs(grey[0] - grey[1]) < 6 and abs(grey[1] - grey[2]) < 6


def test_distance_colours():
    c = distance_colors(np.array([[-0.001, 0.0, 0.5]]), base=(0.1, 0.2, 0.3))
    assert c.shape == (1, 3, 3)
    assert np.allclose(c[0, 0], COLORS["penetration"]) and np.allclose(c[0, 1], COLORS["contact"])
    assert np.allclose(c[0, 2], (0.1, 0.2, 0.3))


def test_msaa_smooths_edges_without_moving_them(clean):
    _add(clean, trimesh.creation.box(extents=(0.3, 0.3, 0.3)), COLORS["object"])
    cam = _camera()
    hard, soft = clean.render(cam, samples=0), clean.render(cam, samples=4)
    assert hard.shape == soft.shape
    mixed = lambda img: (np.abs(img.astype(int) - BACKGROUND).max(-1) > 0).sum()  # noqa: E731
    assert abs(mixed(hard) - mixed(soft)) < 0.05 * mixed(hard)  # same silhouette
    assert len(np.unique(soft.reshape(-1, 3), axis=0)) > len(np.unique(hard.reshape(-1, 3), axis=0))


def test_fit_camera_keeps_the_box_inside_and_follow_is_smooth():
    lo, hi = np.array([-0.2, -0.1, 0.3]), np.array([0.1, 0.3, 0.9])
    cam = fit_camera(lo, hi, view_direction(np.array([0.0, -1.0, 0.0]), 30.0, 20.0), 200, 100)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    px = cam.project(corners)
    assert (px >= 0).all() and (px[:, 0] <= 200).all() and (px[:, 1] <= 100).all()
    assert px[:, 0].max() - px[:, 0].min() > 150 or px[:, 1].max() - px[:, 1].min() > 75  # tight on one axis
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 60)[:, None]
    centre = np.hstack([t, 0 * t, 0.5 + 0 * t]) + 0.01 * rng.standard_normal((60, 3))
    cams = follow_cameras(centre - 0.1, centre + 0.1, np.array([0.0, -1.0, 0.0]), smooth_frames=5)
    targets = np.array([c.target for c in cams])
    assert np.abs(np.diff(targets, 2, axis=0)).max() < 0.2 * np.abs(np.diff(centre, 2, axis=0)).max()
    assert np.abs(targets[:, 0] - t[:, 0]).max() < 0.05  # still follows


def test_renderer_rejects_bad_meshes(clean):
    with pytest.raises(RenderError, match="faces"):
        clean.add_mesh(np.zeros((0, 3), int), 3, COLORS["body"], "empty thing")
    mesh = clean.add_mesh(np.array([[0, 1, 2]]), 3, COLORS["body"], "tri")
    with pytest.raises(RenderError, match=r"tri: vertices have shape \(4, 3\)"):
        mesh.set_vertices(np.zeros((4, 3)))


# -- previews ---------------------------------------------------------------------------------


def test_keyframes_follow_the_phases():
    phase = np.array([0, 0, 1, 1, 1, 2, 2, 3, 3, 4, 5], dtype=np.int8)
    assert keyframes(phase, 11) == [2, 5, 7, 9]
    assert keyframes(None, 31) == [0, 10, 20, 30]
    assert keyframes(np.zeros(9, np.int8), 9, count=3) == [0, 4, 8]  # rest only: evenly spaced


def test_body_without_hands_and_batched_skinning(anny32, demo):
    seq, _, gt, _ = demo
    faces = body_faces_without_hands(anny32)
    n_hand = sum(int((h.surface_faces < len(h.surface_vertices)).all(1).sum()) for h in anny32.hands)
    assert len(faces) == len(anny32.faces) - n_hand
    skin = BodySkinner(anny32, anny32.default_shape(), anny32.n_vertices)
    rot = torch.as_tensor(gt[::10], dtype=torch.float32)
    transl = torch.as_tensor(seq.root_transl[::10], dtype=torch.float32)
    with torch.no_grad():
        ref = anny32.forward(anny32.default_shape(), rot, transl).vertices.numpy()
    assert np.abs(skin(rot, transl) - ref).max() < 1e-5


def test_preview_video_and_contact_sheet(anny32, demo, tmp_path):
    seq, flat, gt, box = demo
    failed = np.zeros(seq.n_frames, bool)
    failed[20:23] = True
    size = (320, 240)
    green = [np.broadcast_to(COLORS["contact"], (30, len(h.surface_vertices) + 1, 3)) for h in anny32.hands]
    out = render_preview(
        anny32, seq, box, flat, gt, tmp_path / "p.mp4", tmp_path / "p.png", failed, size, output_hand_colors=green
    )
    assert out["frames"] == 30 and out["failed_frames"] == 3 and out["active_hands"] == [1]
    frames = iio.imread(tmp_path / "p.mp4", index=None)
    assert frames.shape == (30, 240, 320, 3)
    border = frames[21, 1, 100:220].astype(int).mean(0)  # top border of a failed frame: red
    assert border[0] > 150 and border[1] < 90 and border[2] < 90
    plain = frames[5, 1, 100:220].astype(int).mean(0)
    assert plain[0] < 150 or plain[1] > 150
    # per-vertex colours of the upgraded hands: green on the right half only; blue on the left only
    f = frames[-1].astype(int)
    is_green = (f[..., 1] > 1.6 * f[..., 0]) & (f[..., 1] > 1.6 * f[..., 2])
    is_blue = (f[..., 2] > 1.6 * f[..., 0]) & (f[..., 2] > f[..., 1] + 40)
    assert is_green[40:, 160:].sum() > 300 and is_green[40:, :160].sum() < 20
    assert is_blue[40:, :160].sum() > 300 and is_blue[40:, 160:].sum() < 20
    assert out["keyframes"] == keyframes(seq.phase, 30)
    with Image.open(tmp_path / "p.png") as sheet:
        assert sheet.size == sheet_layout(len(out["keyframes"]), size)[2] == tuple(out["sheet_size"])


def test_single_view_video(anny32, demo, tmp_path):
    seq, _, gt, box = demo
    out = render_video(anny32, seq, box, gt, tmp_path / "v.mp4", size=(161, 121), view="close")
    assert out["size"] == [160, 120]  # rounded down to even
    meta = iio.immeta(tmp_path / "v.mp4")
    frames = iio.imread(tmp_path / "v.mp4", index=None)
    assert frames.shape == (30, 120, 160, 3) and abs(meta["fps"] - seq.fps) < 1e-6


def test_preview_errors_name_the_file_or_field(anny32, demo, tmp_path):
    seq, flat, gt, box = demo
    missing = tmp_path / "nowhere" / "box.ply"
    with pytest.raises(RenderError, match=re.escape(str(missing))):
        render_preview(anny32, seq, missing, flat, gt, tmp_path / "a.mp4", tmp_path / "a.png")
    with pytest.raises(RenderError, match=r"'box\.ply' is empty"):
        render_preview(anny32, seq, trimesh.Trimesh(), flat, gt, tmp_path / "a.mp4", tmp_path / "a.png")
    empty_file = tmp_path / "empty.ply"
    empty_file.write_bytes(b"")
    with pytest.raises(RenderError, match=re.escape(str(empty_file))):
        render_preview(anny32, seq, empty_file, flat, gt, tmp_path / "a.mp4", tmp_path / "a.png")
    per_frame = ("root_orient", "root_transl", "pose", "object_rotation", "object_transl", "contact", "phase")
    hands_gt = None if seq.hands_gt is None else seq.hands_gt[:0]
    empty = dataclasses.replace(seq, hands_gt=hands_gt, **{k: getattr(seq, k)[:0] for k in per_frame})
    with pytest.raises(RenderError, match=r"root_transl.*zero frames"):
        render_preview(anny32, empty, box, flat[:0], gt[:0], tmp_path / "a.mp4", tmp_path / "a.png")
    with pytest.raises(RenderError, match="output_rotations has 29 frames"):
        render_preview(anny32, seq, box, flat, gt[:-1], tmp_path / "a.mp4", tmp_path / "a.png")
    with pytest.raises(RenderError, match="failed has shape"):
        render_preview(anny32, seq, box, flat, gt, tmp_path / "a.mp4", None, failed=np.zeros(3, bool))
    assert not (tmp_path / "a.mp4").exists()


def test_batched_skinning_with_pose_correctives(smplx_body):
    """SMPL-X layout (pose-corrective blend shapes): the same skinning as the model's own forward."""
    from tests.conftest import random_rotations

    shape = smplx_body.default_shape()
    skin = BodySkinner(smplx_body, shape, smplx_body.n_vertices)
    rot = random_rotations(smplx_body, 3, seed=1)
    transl = torch.tensor([[0.1, -0.2, 0.3]], dtype=torch.float64).expand(3, 3)
    with torch.no_grad():
        ref = smplx_body.forward(shape, rot, transl).vertices.numpy()
    assert np.abs(skin(rot, transl) - ref).max() < 1e-4


def test_the_coarse_body_is_built_once_cached_and_rebuilt_from_a_bad_cache(anny32, tmp_path, monkeypatch):
    """The inset's coarse body: original vertices, within the face budget, read back from the grip cache,
    and rebuilt (not trusted) when the cached file is corrupt."""
    from grip.render import posing

    monkeypatch.setenv("GRIP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(posing, "_COARSE_BODIES", {})
    faces = body_faces_without_hands(anny32)
    index, coarse = posing.coarse_body(anny32, faces)
    assert len(coarse) <= posing.COARSE_BODY_FACES and index.max() < anny32.n_vertices
    assert set(np.unique(faces).tolist()) >= set(index.tolist())  # every coarse vertex is one of the body's
    (cached,) = (tmp_path / "grip" / "render").glob("coarse_body_*.npz")
    calls = []
    monkeypatch.setattr(posing, "subset_decimation", lambda *a: calls.append(a) or (index, coarse))
    monkeypatch.setattr(posing, "_COARSE_BODIES", {})
    again = posing.coarse_body(anny32, faces)
    assert not calls and np.array_equal(again[0], index) and np.array_equal(again[1], coarse)
    cached.write_bytes(b"not an npz")
    monkeypatch.setattr(posing, "_COARSE_BODIES", {})
    posing.coarse_body(anny32, faces)
    assert len(calls) == 1
