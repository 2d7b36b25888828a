"""Which frames physics reads (carried / supported / no contact), the support surface, the named protocols."""

from __future__ import annotations

from types import SimpleNamespace

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY)

# isort: split
import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grip.body.forearms import ForearmPoser, forearm_vertices
from grip.body.hand_meshes import HandBones, static_meshes
from grip.geometry.rotations import axis_angle_to_matrix
from grip.physics import PROTOCOLS, StabilityChecker, Support, protocol_config, stability
from grip.physics.frames import LIFT_CLEARANCE, evenly_spaced, frame_kinds, lowest_points, resting_heights
from grip.physics.protocols import protocol_readings
from grip.physics.sequence import SequencePhysics, plan_frames, subject_rigs
from grip.physics.vhacd import decompose

TABLE, SHELF = 0.75, 1.0


def lift_to_shelf() -> tuple[np.ndarray, np.ndarray]:
    """(T,) lowest points and contact: rests on a table, grasped, lifted, put on a shelf, released."""
    lowest = np.r_[[TABLE] * 10, [TABLE] * 5, np.linspace(TABLE + 0.02, SHELF + 0.05, 20), [SHELF] * 5, [SHELF] * 10]
    contact = np.r_[[False] * 10, [True] * 30, [False] * 10]
    return lowest, contact


def test_lowest_point_of_a_turned_box_is_its_lowest_corner():
    box = trimesh.creation.box((0.2, 0.1, 0.05))
    turn = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
    transl = np.array([0.4, -0.2, 0.9])
    expected = (box.vertices @ turn.T + transl)[:, 2].min()
    got = lowest_points(box.convex_hull.vertices, turn[None], transl[None])
    assert got.shape == (1,) and got[0] == pytest.approx(expected, abs=1e-12)


def test_a_lift_from_table_to_shelf_is_carried_between_the_two_supports():
    lowest, contact = lift_to_shelf()
    kinds = frame_kinds(lowest, contact)
    assert np.flatnonzero(kinds.supported).tolist() == [*range(10, 15), *range(35, 40)]
    assert np.flatnonzero(kinds.carried).tolist() == list(range(15, 35))
    assert kinds.support_height[12] == TABLE and kinds.support_height[37] == SHELF
    assert kinds.counts() == {"frames": 50, "contact": 30, "carried": 20, "supported": 10, "no_contact": 20}


def test_pushing_an_object_along_the_floor_is_supported_on_every_frame():
    lowest = np.full(30, 0.0) + 1e-4 * np.sin(np.arange(30))  # slides, never lifted
    contact = np.r_[[False] * 5, [True] * 20, [False] * 5]
    kinds = frame_kinds(lowest, contact)
    assert kinds.supported.sum() == 20 and not kinds.carried.any()


def test_an_object_touched_on_every_frame_rests_at_its_lowest():
    lowest = np.r_[[0.5] * 5, np.linspace(0.5, 0.8, 10), [0.8] * 5]
    kinds = frame_kinds(lowest, np.ones(20, bool))
    assert kinds.supported[:5].all() and kinds.carried[6:].all()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-2.0, 2.0), st.booleans()), min_size=1, max_size=60))
def test_resting_heights_come_from_the_nearest_free_frames(frames):
    lowest = np.array([h for h, _ in frames])
    contact = np.array([c for _, c in frames])
    before, after = resting_heights(lowest, contact)
    free = np.flatnonzero(~contact)
    for t in range(len(lowest)):
        if len(free) == 0:
            assert before[t] == after[t] == lowest.min()
            continue
        earlier, later = free[free <= t], free[free >= t]
        assert before[t] == lowest[earlier[-1] if len(earlier) else later[0]]
        assert after[t] == lowest[later[0] if len(later) else earlier[-1]]
    kinds = frame_kinds(lowest, contact)
    assert not (kinds.carried & kinds.supported).any() and ((kinds.carried | kinds.supported) == contact).all()
    near = np.minimum(np.abs(lowest - before), np.abs(lowest - after))
    assert (kinds.supported == contact & (near <= LIFT_CLEARANCE)).all()


@pytest.fixture(scope="module")
def box_checker(tmp_path_factory):
    box = trimesh.creation.box((0.04, 0.04, 0.04))
    with StabilityChecker(box.vertices, box.faces, cache_dir=tmp_path_factory.mktemp("vhacd")) as checker:
        yield checker


def test_a_box_on_its_support_stays_and_falls_without_it(box_checker):
    on_table = Support(np.array([0.0, 0.0, -0.02]), np.array([0.0, 0.0, 1.0]))  # the box's bottom face
    resting = box_checker.check([], np.eye(3), np.zeros(3), support=on_table)
    falling = box_checker.check([], np.eye(3), np.zeros(3))
    assert resting.rule_stable and resting.hold_stable and resting.hold_displacement < 1e-3
    assert not falling.rule_stable and not falling.hold_stable


def test_the_support_turned_with_gravity_reads_the_same(box_checker):
    turn = Rotation.from_euler("xyz", [0.4, 0.9, -0.3]).as_matrix()
    table = Support(np.array([0.3, -0.1, 0.73]), np.array([0.0, 0.0, 1.0]))
    pose = np.array([0.3, -0.1, 0.75])  # the box on the table, world frame
    world = box_checker.check([], np.eye(3), pose, support=table)
    local = box_checker.check(
        [], turn, turn @ pose, gravity_direction=turn @ [0.0, 0.0, -1.0], support=table.transformed(turn, np.zeros(3))
    )
    assert world.hold_stable and local.hold_stable
    assert local.hold_displacement == pytest.approx(world.hold_displacement, abs=2e-4)


def test_a_support_needs_a_finite_point_and_a_direction():
    with pytest.raises(ValueError, match="support normal"):
        Support(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="support point"):
        Support(np.array([0.0, np.nan, 0.0]), np.array([0.0, 0.0, 1.0]))


def test_protocols_name_their_settings_and_readings():
    grip_config, tta = protocol_config("grip"), protocol_config("grasptta")
    assert grip_config.contact_stiffness == 3000.0 and grip_config.mass == 0.2 and grip_config.friction == 1.0
    assert tta.contact_stiffness == 0.0 and tta.mass == 1.0 and tta.friction == 3.0 and tta.vhacd_resolution == 1000
    assert set(PROTOCOLS) == {"grip", "grasptta"}
    readings = protocol_readings(tta)
    assert readings["rule"]["steps"] == 5 and readings["displacement"]["steps"] == 35
    assert readings["hold"]["threshold_mm"] == 20.0
    with pytest.raises(ValueError, match="unknown physics protocol 'paper'"):
        protocol_config("paper")


def test_forearms_are_posed_as_the_full_body_poses_them(anny):
    shape = anny.default_shape()
    torch.manual_seed(0)
    rotations = axis_angle_to_matrix(0.3 * torch.randn(3, anny.n_joints, 3, dtype=torch.float64)).to(anny.dtype)
    transl = torch.tensor([[0.1, -0.2, 0.9]] * 3, dtype=anny.dtype)
    poser = ForearmPoser(anny, shape)
    full = anny.forward(shape, rotations, transl).vertices.double().numpy()
    for side, posed, faces in zip(("left", "right"), poser.vertices(rotations, transl), poser.faces, strict=True):
        ids = forearm_vertices(anny, shape, side)
        assert posed.shape == (3, len(ids), 3) and np.abs(posed - full[:, ids]).max() < 1e-5
        assert len(faces) > 100 and faces.min() >= 0 and faces.max() < len(ids)
        wanted = {tuple(sorted(f)) for f in np.asarray(anny.faces) if np.isin(f, ids).all()}
        assert {tuple(sorted(ids[f])) for f in faces} == wanted


def test_a_forearm_joins_the_scene_only_within_reach_of_the_object(anny):
    box = trimesh.creation.box((0.1, 0.1, 0.1))  # object frame: top face at z = 0.05
    with SequencePhysics(anny, anny.default_shape().numpy(), box) as physics:
        sizes = [int(faces.max()) + 1 for faces in physics.forearms.faces]
        above = [np.tile([0.0, 0.0, 0.05 + gap], (n, 1)) for n, gap in zip(sizes, (0.02, 0.005), strict=True)]
        meshes = physics.forearm_meshes(above)  # left 2 cm above the top face, right 5 mm above
        assert len(meshes) == 1 and meshes[0][1] is physics.forearms.faces[1]
        assert physics.forearm_meshes([np.add(v, [0.0, 0.0, 0.5]) for v in above]) == []


def test_bone_meshes_carry_only_their_own_vertices_and_the_same_triangles(anny):
    bones = HandBones(anny, anny.default_shape(), "right")
    rng = np.random.default_rng(0)
    surface = rng.normal(size=(int(bones.faces.max()) + 1, 3))
    near = rng.random(len(surface)) < 0.002
    full = static_meshes(surface, bones.faces, bones.parts, near)
    compact = bones.static_meshes(surface, near)
    assert 0 < len(compact) == len(full) < len(bones.parts)
    for (v, f), (own, own_faces) in zip(full, compact, strict=True):
        np.testing.assert_array_equal(own[own_faces], v[f])
        assert len(own) == len(np.unique(f)) < len(v)


def test_sequences_of_one_object_and_subject_build_them_once(anny, monkeypatch):
    """A process checking many sequences of one object (a chunked job) builds its collision shape once, and
    the hand and forearm rigs once per body shape."""
    decomposed = []
    monkeypatch.setattr(stability, "decompose", lambda *a: decomposed.append(1) or decompose(*a))
    stability.clear_object_shapes()
    box, shape = trimesh.creation.box((0.1, 0.08, 0.06)), anny.default_shape().numpy()
    with SequencePhysics(anny, shape, box) as first, SequencePhysics(anny, shape.copy(), box.copy()) as second:
        assert decomposed == [1] and second.checker.hull_points is first.checker.hull_points
        assert second.forearms is first.forearms and second.hands == first.hands
        assert subject_rigs(anny, shape).forearms is first.forearms
        other = subject_rigs(anny, shape + 0.1)
        assert other.forearms is not first.forearms and other.hands[0] is not first.hands[0]
    stability.clear_object_shapes()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 10_000), unique=True, max_size=60), st.integers(0, 70))
def test_evenly_spaced_keeps_count_frames_from_the_first_to_the_last(frames, count):
    frames = np.array(sorted(frames), dtype=np.int64)
    kept = evenly_spaced(frames, count)
    assert len(kept) == min(count, len(frames)) and np.isin(kept, frames).all() and (np.diff(kept) > 0).all()
    if 2 <= count <= len(frames):
        assert kept[0] == frames[0] and kept[-1] == frames[-1]
        gaps = np.diff(np.searchsorted(frames, kept))  # positions in frames: spread within one of each other
        assert gaps.max() - gaps.min() <= 1


def test_a_plans_sample_takes_its_frames_from_the_plan():
    lowest, contact = lift_to_shelf()
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    T = len(lowest)
    rotation = np.broadcast_to(np.eye(3), (T, 3, 3))
    transl = np.c_[np.zeros((T, 2)), lowest + 0.05]
    seq = SimpleNamespace(object_rotation=rotation, object_transl=transl)  # the fields plan_frames reads
    plan = plan_frames(seq, box, contact, every=1, max_frames=12, max_supported=6)
    sample = plan.sample(4, 2)
    assert len(plan.carried) == 12 and len(sample.carried) == 4 and len(sample.supported) == 2
    assert np.isin(sample.carried, plan.carried).all() and np.isin(sample.supported, plan.supported).all()
    assert (sample.max_frames, sample.max_supported) == (4, 2) and sample.kinds is plan.kinds
    same = plan.sample(None, None)
    assert same.carried is plan.carried and same.max_frames == 12
    with pytest.raises(ValueError, match="count must be >= 0"):
        plan.sample(-1, 2)
