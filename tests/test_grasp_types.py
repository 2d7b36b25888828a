"""Grasp types: the contacts each requires, the draws per job, the pinch placement, the flat bound, the config."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest
import torch
import trimesh

from grip.data.sequence import PHASES, read_sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.synth.config import SynthConfig, SynthConfigError, plan
from grip.synth.engine import generate
from grip.synth.gates import check_sequence
from grip.synth.grasp import (
    PAD_DEPTH,
    SIDE_TILT,
    TOUCH_DOWN,
    TOUCH_GAP,
    GraspConfig,
    optimise,
    pinch_axis,
    place_candidates,
    preshape_angles,
    world_surface,
)
from grip.synth.grasp_types import FLAT, POWER, PRECISION, PUSH, TOUCH, draw_type, measured_type
from grip.synth.hand import GraspHand

T, F = True, False


@pytest.mark.parametrize(
    ("kind", "pads", "palm", "ok"),
    [
        (POWER, (T, T, T, F, F), T, T),  # thumb + 2
        (POWER, (T, T, F, F, F), T, F),  # thumb + 1
        (POWER, (F, T, T, T, T), T, F),  # no thumb
        (PRECISION, (T, T, F, F, F), F, T),  # two-finger pinch
        (PRECISION, (T, T, T, F, F), F, T),  # three-finger pinch
        (PRECISION, (T, T, T, F, F), T, F),  # palm on the object: not a pinch
        (PRECISION, (T, T, F, T, F), F, F),  # ring finger touches
        (PRECISION, (T, F, T, F, F), F, F),  # no index
        (FLAT, (F, T, T, T, F), T, T),  # palm + 3 fingers, thumb free
        (FLAT, (F, T, T, T, T), F, F),  # palm off
        (FLAT, (T, T, T, F, F), T, F),  # 2 fingers only
        (TOUCH, (F, T, F, F, F), F, T),  # the index pad alone
        (TOUCH, (T, T, F, F, F), F, F),  # the thumb too: a pinch, not a touch
        (TOUCH, (F, T, F, F, F), T, F),  # the palm on the object
    ],
)
def test_each_type_requires_its_contacts(kind, pads, palm, ok):
    assert bool(kind.contact_ok(np.array(pads), np.array(palm))) is ok


def test_contacts_per_frame_and_the_configured_finger_count():
    pads = np.array([(T, T, T, F, F), (T, T, F, F, F)])
    assert POWER.contact_ok(pads, np.array([T, T])).tolist() == [True, False]
    assert POWER.contact_ok(pads, np.array([T, T]), min_fingers=1).tolist() == [True, True]


def test_the_measured_type_reads_contacts_and_the_flat_bound():
    straight, bent = np.full(15, 0.2), np.full(15, 0.9)
    assert measured_type(np.array((F, T, T, T, T)), True, straight) == "flat"
    assert measured_type(np.array((T, T, T, T, T)), True, bent) == "power"  # flexed: a wrap, not flat
    assert measured_type(np.array((T, T, F, F, F)), False, bent) == "precision"
    assert measured_type(np.array((F, T, F, F, F)), False, bent) == "touch"  # the index pad alone
    assert measured_type(np.array((F, T, T, F, F)), False, bent) == "other"


def test_draws_fit_the_hands_and_follow_the_shares():
    shares = {"power": 1.0, "precision": 1.0, "flat": 1.0}
    one = Counter(draw_type(shares, 1, np.random.default_rng([0, i])) for i in range(2000))
    two = Counter(draw_type(shares, 2, np.random.default_rng([0, i])) for i in range(2000))
    assert set(one) == {"power", "precision"} and set(two) == {"power", "flat"}
    assert 900 < one["precision"] < 1100 and 900 < two["flat"] < 1100  # 1000 +- 6.3 sigma
    assert draw_type({"flat": 1.0}, 1, np.random.default_rng(0)) == "power"  # nothing fits one hand: power


def test_the_plan_draws_types_without_moving_the_other_draws():
    base = SynthConfig(
        sequences=40, objects=("random_001", "box_large", "duck"), test_objects=(), validation_objects=()
    )
    typed = dataclasses.replace(base, grasp_types=(("flat", 1.0), ("power", 1.0), ("precision", 1.0)))
    old, new = plan(base), plan(typed)
    assert {j.grasp_type for j in old} == {"power"}
    assert [dataclasses.replace(j, grasp_type="power") for j in new] == old
    for job in new:
        assert job.grasp_type in (("power", "flat") if len(job.sides) == 2 else ("power", "precision"))
    assert {j.grasp_type for j in new} == {"power", "flat", "precision"}


def test_grasp_type_configs_are_validated_and_hashed():
    base = SynthConfig()
    assert SynthConfig.from_dict({"grasp_types": {"power": 1.0}}).digest() == base.digest()
    flat = SynthConfig.from_dict({"grasp_types": {"power": 0.5, "flat": 0.5}})
    assert flat.digest() != base.digest() and dict(flat.grasp_types) == {"power": 0.5, "flat": 0.5}
    for value, match in (
        ({"hook": 1.0}, "unknown grasp type 'hook'"),
        ({"power": -1.0}, "grasp_types.power"),
        ({"power": 0.0}, "at least one share"),
        (["power"], "expected a mapping"),
    ):
        with pytest.raises(SynthConfigError, match=match):
            SynthConfig.from_dict({"grasp_types": value})


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box((0.04, 0.05, 0.06))
    mesh.apply_translation([0.0, 0.0, 0.03])  # resting on z = 0
    return mesh, GridSDF(MeshDistance.build(mesh.vertices, mesh.faces))


def test_a_pinch_is_placed_across_the_object(anny, box):
    mesh, sdf = box
    hand = GraspHand(anny, torch.full((6,), 0.5, dtype=torch.float64), "right")
    config = GraspConfig()
    frames = place_candidates(hand, mesh, sdf, config, np.random.default_rng(3), kind=PRECISION)
    assert len(frames) == config.optimised
    start = preshape_angles(hand, kind=PRECISION).double().numpy()
    for frame in frames:
        np.testing.assert_allclose(frame[:3, :3] @ frame[:3, :3].T, np.eye(3), atol=1e-9)
        verts = world_surface(hand, frame, start)
        thumb = verts[hand.groups.pads[0]].mean(0)
        index = verts[hand.groups.pads[1]].mean(0)
        # the thumb pad's centre sits PAD_DEPTH off a face; the pinch axis crosses the box (through its inside)
        _, distance, triangle = mesh.nearest.on_surface(thumb[None])
        assert abs(distance[0] - PAD_DEPTH) < 1e-6 and not mesh.contains(thumb[None])[0]
        normal = mesh.face_normals[triangle[0]]
        assert (index - thumb) @ normal < -0.03  # the fingers go across, to the opposite face's side
    wide = trimesh.creation.box((0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match="no two opposite surface points"):
        place_candidates(hand, wide, sdf, config, np.random.default_rng(3), kind=PRECISION)


def test_flat_grasps_keep_the_fingers_nearly_straight(anny, box):
    mesh, sdf = box
    hand = GraspHand(anny, torch.full((6,), 0.5, dtype=torch.float64), "right")
    config = dataclasses.replace(GraspConfig(), optimised=2)
    frames = place_candidates(hand, mesh, sdf, config, np.random.default_rng(1), kind=FLAT)
    _, angles = optimise(hand, frames, sdf, 0.0, config, iterations=20, kind=FLAT)
    assert angles[:, 3:, 0].max() <= FLAT.max_flexion + 1e-6
    _, power = optimise(hand, frames, sdf, 0.0, config, iterations=20)
    assert power[:, 3:, 0].max() > FLAT.max_flexion  # the bound is the type's, not the optimiser's


def test_a_file_names_its_grasp_type_or_reads_as_power():
    from types import SimpleNamespace

    from grip.synth.gates import _file_grasp_type

    assert _file_grasp_type(SimpleNamespace(sequence_id="a", provenance={})) is POWER
    assert _file_grasp_type(SimpleNamespace(sequence_id="a", provenance={"grasp_type": "flat"})) is FLAT
    with pytest.raises(ValueError, match="box_s00_00001: provenance grasp_type: unknown grasp type 'hook'"):
        _file_grasp_type(SimpleNamespace(sequence_id="box_s00_00001", provenance={"grasp_type": "hook"}))


def test_a_pinch_keeps_thumb_and_index_on_the_axis_it_was_placed_on(anny, box):
    mesh, sdf = box
    hand = GraspHand(anny, torch.full((6,), 0.5, dtype=torch.float64), "right")
    config = dataclasses.replace(GraspConfig(), optimised=4)
    frames = place_candidates(hand, mesh, sdf, config, np.random.default_rng(3), kind=PRECISION)
    thumb, axis = pinch_axis(hand, world_surface(hand, np.eye(4), preshape_angles(hand, kind=PRECISION).numpy()))

    def off_axis(weight: float) -> float:
        """Summed distance (m) of the thumb and index pad centres from the placed axis after optimisation."""
        out, angles = optimise(hand, frames, sdf, 0.0, dataclasses.replace(config, pinch_weight=weight), kind=PRECISION)
        total = 0.0
        for start, frame, a in zip(frames, out, angles, strict=True):
            verts, point, direction = (
                world_surface(hand, frame, a),
                start[:3, :3] @ thumb + start[:3, 3],
                start[:3, :3] @ axis,
            )
            for pad in hand.groups.pads[:2]:
                d = verts[pad].mean(0) - point
                total += float(np.linalg.norm(d - (d @ direction) * direction))
        return total

    assert off_axis(config.pinch_weight) < 0.75 * off_axis(0.0)  # measured: about half


def test_a_touch_points_the_index_down_at_the_top(anny, box):
    mesh, sdf = box
    hand = GraspHand(anny, torch.full((6,), 0.5, dtype=torch.float64), "right")
    config = GraspConfig()
    frames = place_candidates(hand, mesh, sdf, config, np.random.default_rng(2), kind=TOUCH)
    start = preshape_angles(hand, kind=TOUCH).double().numpy()
    top = mesh.bounds[1, 2]
    for frame in frames:
        np.testing.assert_allclose(frame[:3, :3] @ frame[:3, :3].T, np.eye(3), atol=1e-9)
        pad = world_surface(hand, frame, start)[hand.groups.pads[1]].mean(0)
        assert pad[2] == pytest.approx(top + PAD_DEPTH + TOUCH_GAP)  # above a point of the top face
        assert mesh.bounds[0, 0] <= pad[0] <= mesh.bounds[1, 0] and mesh.bounds[0, 1] <= pad[1] <= mesh.bounds[1, 1]
        distal = frame[:3, :3] @ hand.distal
        assert distal[2] == pytest.approx(-np.sin(TOUCH_DOWN))  # pointing down at the surface
    assert measured_type([F, T, F, F, F], False, start[:, 0]) == "touch"
    on_a_corner = np.eye(4)
    on_a_corner[:3, :3] = trimesh.geometry.align_vectors([1.0, 1.0, 1.0], [0.0, 0.0, 1.0])[:3, :3]
    tipped = mesh.copy().apply_transform(on_a_corner)  # every face normal at most 0.58 upwards
    with pytest.raises(ValueError, match="faces up"):
        place_candidates(hand, tipped, sdf, config, np.random.default_rng(2), kind=TOUCH)


def test_touches_leave_the_object_where_it_is_and_pushes_slide_it_on_the_table(tmp_path):
    """Touch and push jobs: written with their contacts on every held frame and no physics gate (nothing is
    carried); a touch leaves the object where it is, a push slides it along the table (upright, at the same
    height, only while the hand is on it); the gates read from the files pass with their types."""
    config = SynthConfig(
        name="touch",
        seed=7,
        sequences=4,
        subjects=1,
        objects=("toy_cube", "box_small"),
        test_objects=(),
        validation_objects=(),
        left_share=0.5,
        bimanual_small_share=0.0,
        grasp_types=(("push", 1.0), ("touch", 1.0)),
        workers=1,
        card_examples=0,
    )
    card = generate(config, tmp_path, progress=False)
    assert card["grasp_types"]["touch"]["written"] >= 1 and card["grasp_types"]["push"]["written"] >= 1, card
    for path in sorted((tmp_path / "sequences").rglob("*.h5")):
        seq = read_sequence(path)
        kind = seq.provenance["grasp_type"]
        held = seq.phase == PHASES.index("manipulation")
        assert held.sum() >= 8 and seq.contact[held].any(1).all()
        travel = np.linalg.norm(seq.object_transl - seq.object_transl[0], axis=1)
        if kind == "touch":
            assert travel.max() == 0.0
        else:
            assert kind == "push" and 0.05 < travel.max() < 0.16  # MotionConfig.push_distance, the IK's slack
            np.testing.assert_allclose(seq.object_transl[:, 2], seq.object_transl[0, 2])
            np.testing.assert_allclose(seq.object_rotation, np.broadcast_to(seq.object_rotation[0], (len(held), 3, 3)))
            moving = np.flatnonzero(np.diff(travel) > 1e-6) + 1
            assert held[moving].all()
        reading = check_sequence(seq, path.parent / seq.object_mesh)
        assert reading.ok and reading.carried_checked == 0, reading.failures
    assert card["gates"]["touches"] >= 2 and card["carried_physics"]["checked_frames"] == 0
    assert card["moved_without_contact_frames"] == 0


def test_a_push_is_placed_with_the_palm_on_a_side(anny, box):
    mesh, sdf = box
    hand = GraspHand(anny, torch.full((6,), 0.5, dtype=torch.float64), "left")
    frames = place_candidates(hand, mesh, sdf, GraspConfig(), np.random.default_rng(4), kind=PUSH)
    palms = np.einsum("kij,j->ki", frames[:, :3, :3], hand.volar)
    assert len(frames) and np.all(np.abs(palms[:, 2]) < np.sin(SIDE_TILT) + 1e-9)  # facing a side, not the top
    assert not PUSH.holds and not TOUCH.holds and POWER.holds
