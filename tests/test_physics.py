"""Stability checks in real pybullet (DIRECT): support, caging, pinching, gravity, friction, V-HACD cache, COM."""

from __future__ import annotations

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY)

# isort: split
import dataclasses

import numpy as np
import pybullet as p
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from grip.physics import PhysicsConfig, StabilityChecker, VhacdSettings, decompose, free_fall_displacement, stability
from grip.physics.stability import mass_properties
from grip.physics.vhacd import cache_key

I3 = np.eye(3)
HALF = 0.02  # half-size (m) of the 4 cm test box


def _box(size, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(size, transform=trimesh.transformations.translation_matrix(centre))


def _mesh(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.vertices), np.asarray(m.faces)


def _plate(top: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A 30 x 30 x 1 cm static slab whose top face is at z = ``top``."""
    return _mesh(_box((0.3, 0.3, 0.01), (0.0, 0.0, top - 0.005)))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("vhacd")


@pytest.fixture(scope="module")
def box_checker(cache):
    with StabilityChecker(*_mesh(_box((2 * HALF,) * 3)), cache_dir=cache) as checker:
        yield checker


def _checker(cache, mesh: trimesh.Trimesh, **config) -> StabilityChecker:
    return StabilityChecker(*_mesh(mesh), PhysicsConfig(**config), cache_dir=cache)


def _cup() -> trimesh.Trimesh:
    """An open cylindrical cup (manifold3d difference): inner radius 3 cm, 5 mm floor with its top at z = 0."""
    outer = trimesh.creation.cylinder(radius=0.035, height=0.06, sections=48)
    inner = trimesh.creation.cylinder(radius=0.03, height=0.06, sections=48)
    inner.apply_translation((0.0, 0.0, 0.005))
    cup = trimesh.boolean.difference([outer, inner], engine="manifold")
    cup.apply_translation((0.0, 0.0, 0.025))
    return cup


def test_sphere_resting_in_concave_cup_stays_and_is_caged(cache):
    """A 2 cm ball on the cup's floor stays; under gravity tilted 40 deg the wall cages it, a bare floor does not."""
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    cup, floor = _mesh(_cup()), _plate(top=0.0)
    tilted = (np.sin(np.radians(40)), 0.0, -np.cos(np.radians(40)))
    with _checker(cache, ball) as checker:
        upright = checker.check([cup], I3, np.array([0.0, 0.0, 0.02]))
        assert upright.rule_stable and upright.hold_stable
        assert upright.hold_displacement < 5e-3  # the faceted ball rolls onto a face
        assert checker.check([cup], I3, np.array([0.0, 0.0, 0.02])) == upright  # no state kept between checks
        caged = checker.check([cup], I3, np.array([0.0, 0.0, 0.02]), tilted)
        assert caged.hold_stable and caged.hold_displacement < 0.012  # rolls the 1 cm gap to the wall, then held
        rolled = checker.check([floor], I3, np.array([0.0, 0.0, 0.02]), tilted)
        assert not rolled.hold_stable and rolled.hold_displacement > 0.1


def test_free_fall_fails_every_reading_with_the_euler_displacement(box_checker):
    """Unsupported: the 5-step displacement is 9.81 (1/240)^2 (1+2+3+4+5) = 2.55 mm; nothing is stable."""
    reading = box_checker.check([], I3, np.array([0.1, -0.2, 0.3]))
    expected = 9.81 * (1 / 240) ** 2 * (1 + 2 + 3 + 4 + 5)
    assert free_fall_displacement(5) == pytest.approx(expected, abs=1e-12)
    assert abs(reading.rule_displacement - expected) < 1e-6
    assert abs(reading.protocol_displacement - free_fall_displacement(35)) < 1e-6
    assert abs(reading.hold_displacement - free_fall_displacement(240)) < 1e-6
    assert not reading.rule_stable and not reading.hold_stable
    assert max(reading.rule_rotation, reading.protocol_rotation, reading.hold_rotation) < 1e-9


def test_box_pinched_between_two_static_boxes_stays(box_checker):
    """Jaws overlapping the 4 cm box by 0.5 mm a side (friction 1) hold it; 2 mm away a side they do not."""

    def jaws(gap: float) -> list[tuple[np.ndarray, np.ndarray]]:
        x = HALF + gap + 0.01
        return [_mesh(_box((0.02, 0.06, 0.06), (-x, 0.0, 0.0))), _mesh(_box((0.02, 0.06, 0.06), (x, 0.0, 0.0)))]

    held = box_checker.check(jaws(-0.0005), I3, np.zeros(3))
    assert held.rule_stable and held.hold_stable
    dropped = box_checker.check(jaws(0.002), I3, np.zeros(3))
    assert not dropped.rule_stable and not dropped.hold_stable


def test_gravity_direction_matters(box_checker):
    """A box on a plate stays under -z gravity and leaves it under +z."""
    on_plate = np.array([0.0, 0.0, HALF])
    down = box_checker.check([_plate()], I3, on_plate, (0.0, 0.0, -1.0))
    assert down.rule_stable and down.hold_stable and down.hold_displacement < 1e-3
    up = box_checker.check([_plate()], I3, on_plate, (0.0, 0.0, 2.0))  # any length: only the direction counts
    assert not up.rule_stable and not up.hold_stable
    assert abs(up.rule_displacement - free_fall_displacement(5)) < 1e-6


def test_friction_is_the_contact_coefficient(cache):
    """Gravity 30 deg off the plate normal (tan = 0.577): friction 0.7 holds, 0.4 slides (Bullet's product of the
    two bodies' coefficients would make 0.7 act as 0.49 and slide)."""
    tilted = (np.sin(np.radians(30)), 0.0, -np.cos(np.radians(30)))
    on_plate = np.array([0.0, 0.0, HALF])
    for friction, holds in ((0.7, True), (0.4, False)):
        with _checker(cache, _box((2 * HALF,) * 3), friction=friction) as checker:
            assert checker.check([_plate()], I3, on_plate, tilted).hold_stable is holds


def test_vhacd_is_cached_per_mesh_and_settings(tmp_path, monkeypatch):
    """The second checker for a mesh reads the cached OBJ (default folder under GRIP_CACHE_DIR), much faster."""
    monkeypatch.setenv("GRIP_CACHE_DIR", str(tmp_path))
    mesh = _box((0.03, 0.05, 0.07))
    with StabilityChecker(*_mesh(mesh)) as first, StabilityChecker(*_mesh(mesh)) as second:
        assert first.decomposition.computed and not second.decomposition.computed
        assert first.decomposition.path == second.decomposition.path
        assert first.decomposition.path.parent == tmp_path / "grip" / "vhacd"
        assert first.decomposition.path.is_file() and first.decomposition.n_hulls >= 1
        assert second.decomposition.seconds < first.decomposition.seconds / 10
        assert second.check([], I3, np.zeros(3)) == first.check([], I3, np.zeros(3))
    assert [f.name for f in (tmp_path / "grip" / "vhacd").iterdir()] == [first.decomposition.path.name]  # no temp
    settings = VhacdSettings()
    other = dataclasses.replace(settings, resolution=50_000)
    assert cache_key(*_mesh(mesh), settings) != cache_key(*_mesh(mesh), other)
    assert decompose(*_mesh(mesh), other, tmp_path / "other").computed


def test_the_object_shape_is_built_once_per_process(tmp_path, monkeypatch):
    """Checkers of one mesh (the same bytes, new arrays) share its mass properties and hulls: V-HACD and the
    inertia run once; another mass or mesh builds anew, and the cache keeps the last OBJECT_CACHE_SIZE."""
    built = []  # (object height (m), mass) of every ObjectShape built

    def counted(vertices: np.ndarray, faces: np.ndarray, mass: float):
        built.append((round(float(np.ptp(vertices[:, 2])), 3), mass))
        return mass_properties(vertices, faces, mass)

    monkeypatch.setattr(stability, "mass_properties", counted)
    monkeypatch.setattr(stability, "OBJECT_CACHE_SIZE", 2)
    stability.clear_object_shapes()
    box, other = _box((0.03, 0.05, 0.07)), _box((0.04, 0.04, 0.02))
    with _checker(tmp_path, box) as first, StabilityChecker(*_mesh(box.copy()), cache_dir=tmp_path) as second:
        assert built == [(0.07, 0.2)] and second.hull_points is first.hull_points
        assert first.decomposition.computed and not second.decomposition.computed
        assert second.check([_plate(-0.035)], I3, np.zeros(3)) == first.check([_plate(-0.035)], I3, np.zeros(3))
    _checker(tmp_path, box, mass=1.0).close()
    _checker(tmp_path, other).close()  # the third entry: evicts the 0.2 kg box
    _checker(tmp_path, box, mass=1.0).close()
    assert built == [(0.07, 0.2), (0.07, 1.0), (0.02, 0.2)]
    _checker(tmp_path, box).close()
    assert built[3:] == [(0.07, 0.2)]
    with pytest.raises(ValueError, match="read-only"):
        first.hull_points[0, 0] = 1.0
    stability.clear_object_shapes()


def test_centre_of_mass_is_the_volume_centroid(cache):
    """An L whose mesh origin is ~36 cm from its centroid: pybullet's inertial frame is trimesh's center_mass, the
    inertia is the mesh's, and the L balances on a thin pillar under the centroid but not 2 cm from it."""
    arms = [_box((0.1, 0.04, 0.02), (0.05, 0.02, 0.01)), _box((0.04, 0.06, 0.02), (0.02, 0.07, 0.01))]
    ell = trimesh.boolean.union(arms, engine="manifold")
    ell.apply_translation((0.3, 0.2, 0.0))
    centroid = np.asarray(ell.center_mass)
    assert np.linalg.norm(centroid) > 0.3 and np.linalg.norm(centroid - ell.bounds.mean(axis=0)) > 0.01

    def pillar(x: float, y: float) -> tuple[np.ndarray, np.ndarray]:
        return _mesh(_box((0.006, 0.006, 0.02), (x, y, -0.01)))

    with _checker(cache, ell, mass=0.3) as checker:
        on_pillar = checker.check([pillar(*centroid[:2])], I3, np.zeros(3))
        info = p.getDynamicsInfo(checker.object_id, -1, physicsClientId=checker.client)
        np.testing.assert_allclose(info[3], centroid, atol=1e-9)
        np.testing.assert_allclose(checker.mass_properties.center_of_mass, centroid, atol=1e-12)
        inertia = ell.moment_inertia * (0.3 / ell.volume)
        np.testing.assert_allclose(sorted(info[2]), np.linalg.eigvalsh(inertia), rtol=1e-9)
        assert info[0] == pytest.approx(0.3)
        assert on_pillar.rule_stable and on_pillar.hold_stable and on_pillar.hold_displacement < 2e-3
        off_centre = checker.check([pillar(centroid[0] + 0.02, centroid[1])], I3, np.zeros(3))
        assert not off_centre.hold_stable and off_centre.hold_rotation > 0.5  # it tips off


def test_check_frames_matches_check_per_frame(box_checker):
    """Per-frame (T,V,3) and constant (V,3) static meshes; frame i reads exactly as ``check`` on frame i."""
    plate_v, plate_f = _plate()
    drops = np.array([0.0, 0.05, 0.0])  # frame 1: the plate is 5 cm lower
    plates = plate_v[None] - drops[:, None, None] * np.array([0.0, 0.0, 1.0])
    table_v, table_f = _plate(top=-1.0)  # constant, far below
    rotations, transl = np.repeat(I3[None], 3, axis=0), np.tile([0.0, 0.0, HALF], (3, 1))
    transl[2, 0] = 0.05
    readings = box_checker.check_frames([(plates, plate_f), (table_v, table_f)], rotations, transl)
    assert len(readings) == 3 and readings.hold_stable.dtype == bool
    np.testing.assert_array_equal(readings.hold_stable, [True, False, True])
    for frame in range(3):
        single = box_checker.check([(plates[frame], plate_f), (table_v, table_f)], rotations[frame], transl[frame])
        assert single.hold_displacement == readings.hold_displacement[frame]
        assert single.rule_rotation == readings.rule_rotation[frame]
    assert len(box_checker.check_frames([], np.zeros((0, 3, 3)), np.zeros((0, 3)))) == 0


def test_static_vertices_no_face_uses_change_nothing(box_checker):
    """The per-bone hand meshes carry only their own vertices: vertices no face uses (here 500, spread over
    2 m) leave the simulation of a tilted box dropped onto a plate bit for bit the same."""
    plate_v, plate_f = _plate()
    extra = np.random.default_rng(0).uniform(-1.0, 1.0, (500, 3))
    padded = (np.vstack([extra, plate_v]), plate_f + len(extra))
    tilted = Rotation.from_euler("xyz", [0.3, 0.2, 0.1]).as_matrix()
    at = np.array([0.0, 0.0, 0.04])
    alone = box_checker.check([(plate_v, plate_f)], tilted, at)
    assert alone.rule_displacement > 1e-3 and alone.hold_rotation > 0.1  # it falls and turns onto a face
    assert box_checker.check([padded], tilted, at) == alone


def test_bad_input_raises_value_error_naming_the_problem(box_checker, cache):
    box_v, box_f = _mesh(_box((0.04, 0.04, 0.04)))
    with pytest.raises(ValueError, match="object mesh: vertices"):
        StabilityChecker(np.zeros((0, 3)), box_f, cache_dir=cache)
    with pytest.raises(ValueError, match="object mesh: faces"):
        StabilityChecker(box_v, np.zeros((0, 3), dtype=int), cache_dir=cache)
    with pytest.raises(ValueError, match="closed and outward"):
        StabilityChecker(box_v, box_f[:, ::-1], cache_dir=cache)
    nan_rotation = I3.copy()
    nan_rotation[0, 0] = np.nan
    with pytest.raises(ValueError, match="rotation has NaN"):
        box_checker.check([], nan_rotation, np.zeros(3))
    with pytest.raises(ValueError, match="translation has NaN"):
        box_checker.check([], I3, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="not a rotation matrix"):
        box_checker.check([], 2 * I3, np.zeros(3))
    with pytest.raises(ValueError, match="static mesh 1: face indices"):
        box_checker.check([_plate(), (box_v, box_f + 100)], I3, np.zeros(3))
    with pytest.raises(ValueError, match="static mesh 0: vertices have NaN"):
        box_checker.check([(np.full((8, 3), np.nan), box_f)], I3, np.zeros(3))
    with pytest.raises(ValueError, match="gravity_direction"):
        box_checker.check([], I3, np.zeros(3), (0.0, 0.0, 0.0))
    frames = np.repeat(box_v[None], 2, axis=0)
    frames[1, 0, 0] = np.inf
    with pytest.raises(ValueError, match="static mesh 0, frame 1"):
        box_checker.check_frames([(frames, box_f)], np.repeat(I3[None], 2, axis=0), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="3 frames of vertices for 2"):
        box_checker.check_frames([(np.repeat(box_v[None], 3, 0), box_f)], np.repeat(I3[None], 2, 0), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"PhysicsConfig\.mass"):
        PhysicsConfig(mass=0.0)
    with pytest.raises(ValueError, match="vhacd resolution"):
        PhysicsConfig(vhacd_resolution=10)


def test_gate_shortcut_stops_after_a_failed_rule_and_agrees_otherwise():
    box = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    plate = trimesh.creation.box(extents=(0.2, 0.2, 0.01))
    plate.apply_translation((0, 0, -0.025))
    with StabilityChecker(box.vertices, box.faces) as checker:
        falling = checker.check([], np.eye(3), np.zeros(3), stop_on_rule_failure=True)
        assert not falling.rule_stable and not falling.hold_stable and np.isnan(falling.hold_displacement)
        resting = [(plate.vertices, plate.faces)]
        full = checker.check(resting, np.eye(3), np.zeros(3))
        short = checker.check(resting, np.eye(3), np.zeros(3), stop_on_rule_failure=True)
        assert full == short and full.hold_stable


def _counting_steps(monkeypatch) -> list[int]:
    """Count pybullet steps (``grip.physics.stability`` calls them through the module)."""
    count, step = [0], p.stepSimulation

    def counted(*args, **kwargs):
        count[0] += 1
        return step(*args, **kwargs)

    monkeypatch.setattr(p, "stepSimulation", counted)
    return count


@pytest.mark.parametrize("scene", ["plate", "cup", "pinch"])
def test_a_settled_hold_ends_early_and_reads_as_the_full_hold(cache, monkeypatch, scene):
    """An object at rest (box on a plate, ball in the cup) stops once settled: fewer steps, the same verdicts,
    the rule and protocol readings bit for bit, the hold's travel within the stated bound. The rigidly pinched
    box holds but keeps turning (about 0.2 rad/s, 11 degrees over the hold): never at rest, read in full."""
    jaws = [_mesh(_box((0.02, 0.06, 0.06), (-(HALF + 0.0095), 0.0, 0.0)))]
    jaws.append(_mesh(_box((0.02, 0.06, 0.06), (HALF + 0.0095, 0.0, 0.0))))
    shape, statics, at = {
        "plate": (_box((2 * HALF,) * 3), [_plate()], (0.0, 0.0, HALF)),
        "cup": (trimesh.creation.icosphere(subdivisions=2, radius=0.02), [_mesh(_cup())], (0.0, 0.0, 0.02)),
        "pinch": (_box((2 * HALF,) * 3), jaws, (0.0, 0.0, 0.0)),
    }[scene]
    steps = _counting_steps(monkeypatch)
    with _checker(cache, shape) as exact, _checker(cache, shape, rest_steps=12) as early:
        full = exact.check(statics, I3, np.array(at))
        assert steps[0] == 240
        steps[0] = 0
        short = early.check(statics, I3, np.array(at))
    if scene == "pinch":
        assert steps[0] == 240 and short == full
        return
    assert 35 < steps[0] < 240
    assert short.hold_stable == full.hold_stable is True and short.rule_stable == full.rule_stable
    assert short.rule_displacement == full.rule_displacement
    assert short.protocol_displacement == full.protocol_displacement
    bound = (240 - steps[0]) / 240 * early.config.rest_speed
    assert abs(short.hold_displacement - full.hold_displacement) <= bound + 1e-6


def test_a_falling_object_never_settles(box_checker, cache, monkeypatch):
    """Free fall is never at rest: the rest stop runs every step and reads exactly as before."""
    steps = _counting_steps(monkeypatch)
    with _checker(cache, _box((2 * HALF,) * 3), rest_steps=12) as early:
        reading = early.check([], I3, np.zeros(3))
    assert steps[0] == 240
    assert reading == box_checker.check([], I3, np.zeros(3))


def test_rest_settings_are_validated():
    with pytest.raises(ValueError, match="rest_steps"):
        PhysicsConfig(rest_steps=-1)
    with pytest.raises(ValueError, match="rest speeds"):
        PhysicsConfig(rest_steps=5, rest_speed=0.0)
