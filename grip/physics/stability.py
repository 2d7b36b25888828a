"""Grasp/contact stability of an object held by static bodies (hands, body, table), in pybullet DIRECT mode.

The object is the only dynamic body: a compound of V-HACD convex hulls (cached, see ``vhacd``) with
``PhysicsConfig.mass`` (default 0.2 kg; the GRIP paper used 1 kg), its centre of mass at the mesh's
volume centroid and its inertia tensor computed from the mesh (principal axes as the inertial
frame). The static bodies are concave triangle meshes exactly as given, mass 0. Every check builds
a fresh world (the hands move; pybullet frees mesh shapes only on a reset); what depends on the object
alone (mass properties, hulls) is built once per process (``object_shape``). A rigid static hand does
not squeeze: what holds an object is support, caging, wedging, or the contact forces that resolve a
slight overlap. V-HACD hulls are a little larger than the mesh (~0.3 mm on a 4 cm box), so an object
placed in exact contact starts in a slight overlap.

One simulation from rest runs ``hold_steps`` steps (240 at 1/240 s) and reads the centre-of-mass
travel and the rotation angle at three steps:

- rule (GRIP paper): stable if it moves < 1 mm after 5 steps. Unsupported, an object falls
  ``free_fall_displacement(5)`` = 2.55 mm in 5 steps (semi-implicit Euler), so the rule asks for support;
- protocol (older common practice): the displacement after 35 steps, as a number;
- hold (stricter): stable if it ends < 2 cm from where it started after 1 s.

Each reading is the pose at its step, not the largest travel up to it.

Friction: Bullet multiplies the two bodies' coefficients, so the static bodies get 1.0 and the object
gets ``PhysicsConfig.friction``: that value IS the Coulomb coefficient of every contact. Collision
margins are 0.1 mm (Bullet's 1 mm default would lift an object resting in exact contact by 2 mm), and
linear/angular damping are 0. Object pose convention: world point = R @ v + t for object-frame v.

Cost: building the world takes ~1 ms plus ~1 ms per 1,000 static faces; each step while in contact
costs about 1 us per (hull, static triangle) pair whose bounding boxes overlap, so a 16 cm object
resting on a 3,000-face hand-sized mesh takes ~0.8 s per check, against ~10 ms when nothing touches.

No early stop. A reading fixed at step N is known only at step N: an object past a threshold earlier can
swing or roll back, and a hold that passes can only pass at step 240. The 35- and 240-step travels are
reported as numbers too. Only motion free of contact, with nothing in reach, is settled early, and such
steps cost microseconds. Measured on ``bench physics --quick`` (198 frames), 95 % of the stepping time
went to frames whose hold passes, 4.5 % to frames whose hold fails, and 0.3 % to steps with no contact.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import pybullet as p
import trimesh
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from grip.physics.vhacd import Decomposition, VhacdSettings, cache_key, decompose, default_cache_dir, read_hulls

Mesh = tuple[np.ndarray, np.ndarray]  # (V,3) float vertices, (F,3) int faces
SUPPORT_HALF_EXTENT = 1.0  # m: the support surface is a 2 m x 2 m slab centred under the object
SUPPORT_THICKNESS = 0.1  # m
STATIC_FRICTION = 1.0  # Bullet multiplies coefficients: with 1.0 here, the object's friction is the contact's
ROTATION_TOLERANCE = 1e-3  # max |R^T R - I| accepted for an object rotation
BULLET_DEFAULT_DAMPING = 0.1  # N s/m: btCollisionObject's contact damping where none is set
OBJECT_CACHE_SIZE = 8  # objects whose ``ObjectShape`` a process keeps (``object_shape``)


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation settings; the object's mass is ``mass`` (0.2 kg here, the GRIP paper used 1 kg)."""

    mass: float = 0.2  # kg
    friction: float = 1.0  # Coulomb coefficient of object-static contacts (0.5: few holds, 1.0: more)
    time_step: float = 1 / 240  # s
    gravity: float = 9.81  # m/s^2, along the direction given to each check
    rule_steps: int = 5
    rule_threshold: float = 0.001  # m
    protocol_steps: int = 35
    hold_seconds: float = 1.0
    hold_threshold: float = 0.02  # m
    collision_margin: float = 1e-4  # m, on the object's hulls and on every static mesh
    vhacd_resolution: int = 100_000
    vhacd_concavity: float = 0.001
    vhacd_max_vertices_per_hull: int = 64
    contact_stiffness: float = 0.0  # N/m; > 0 makes the static meshes' contacts compliant (soft finger pads)
    contact_damping: float = 0.0  # N s/m, with ``contact_stiffness`` (see ``pad_contact``)
    # The hold ends early once the object is at rest: 0 runs every step. At rest means under both speeds for
    # this many steps in a row, after the protocol reading, and only where the remaining steps at
    # ``rest_speed`` would not carry the travel across ``hold_threshold``; the hold's reading is then the
    # pose at that step. An object at rest can still creep: on the demo (198 frames of three hand sets) the
    # hold travel moved by up to 1.2 mm against the every-step run and no verdict changed (bench physics).
    rest_steps: int = 0
    rest_speed: float = 0.001  # m/s of the centre of mass
    rest_angular_speed: float = 0.01  # rad/s

    def __post_init__(self) -> None:
        for name in ("mass", "time_step", "gravity", "rule_threshold", "hold_seconds", "hold_threshold"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PhysicsConfig.{name} must be positive, got {getattr(self, name)}")
        for name in ("friction", "collision_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"PhysicsConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("rule_steps", "protocol_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"PhysicsConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.rest_steps < 0 or not (self.rest_speed > 0 and self.rest_angular_speed > 0):
            raise ValueError(
                f"PhysicsConfig.rest_steps must be >= 0 and the rest speeds positive, got {self.rest_steps}, "
                f"{self.rest_speed}, {self.rest_angular_speed}"
            )
        if self.contact_stiffness > 0 and 2 * self.contact_damping < BULLET_DEFAULT_DAMPING:
            raise ValueError(
                f"PhysicsConfig.contact_damping must be >= {BULLET_DEFAULT_DAMPING / 2} with soft contacts, "
                f"got {self.contact_damping}"
            )
        if self.hold_steps < 1:
            raise ValueError(f"PhysicsConfig.hold_seconds={self.hold_seconds} is under one time step")
        self.vhacd_settings()  # validates the V-HACD fields

    @property
    def hold_steps(self) -> int:
        """Steps of the hold test: ``hold_seconds / time_step`` rounded (240 by default)."""
        return round(self.hold_seconds / self.time_step)

    def pad_contact(self) -> tuple[float, float]:
        """Bullet's (contactStiffness, contactDamping) for the static meshes alone.

        The two fields are per-body values as if both the object and the static mesh carried them: Bullet
        combines two bodies' stiffnesses in series and adds their dampings, so a contact acts as a spring of
        ``contact_stiffness / 2`` and a damper of ``2 * contact_damping``. Those effective values go on the
        static meshes only (a body without them counts as 1e18 N/m and 0.1 N s/m), so the object's contact
        with a support stays rigid while its hand contacts are exactly as soft as before.
        """
        return self.contact_stiffness / 2, 2 * self.contact_damping - BULLET_DEFAULT_DAMPING

    def vhacd_settings(self) -> VhacdSettings:
        """The V-HACD part of the config."""
        return VhacdSettings(self.vhacd_resolution, self.vhacd_concavity, self.vhacd_max_vertices_per_hull)


@dataclass(frozen=True)
class StabilityReading:
    """One checked frame: centre-of-mass travel (m) and rotation angle (rad) at the three reading steps."""

    rule_displacement: float
    rule_rotation: float
    protocol_displacement: float
    protocol_rotation: float
    hold_displacement: float
    hold_rotation: float
    rule_stable: bool  # rule_displacement < rule_threshold
    hold_stable: bool  # hold_displacement < hold_threshold


@dataclass(frozen=True)
class StabilityReadings:
    """Readings of T frames: each field of ``StabilityReading`` as a (T,) array (float64 or bool)."""

    rule_displacement: np.ndarray
    rule_rotation: np.ndarray
    protocol_displacement: np.ndarray
    protocol_rotation: np.ndarray
    hold_displacement: np.ndarray
    hold_rotation: np.ndarray
    rule_stable: np.ndarray
    hold_stable: np.ndarray

    @classmethod
    def stack(cls, readings: Sequence[StabilityReading]) -> StabilityReadings:
        """Stack per-frame readings into (T,) arrays."""
        names = [f.name for f in fields(StabilityReading)]
        dtypes = {name: bool if name.endswith("stable") else np.float64 for name in names}
        return cls(**{n: np.array([getattr(r, n) for r in readings], dtype=dtypes[n]) for n in names})

    def __len__(self) -> int:
        return len(self.rule_displacement)


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties in the object frame: (3,) centre of mass, (3,3) principal axes as columns
    (a rotation), (3,) principal moments in kg m^2 about the centre of mass."""

    center_of_mass: np.ndarray
    principal_axes: np.ndarray
    principal_inertia: np.ndarray


@dataclass(frozen=True)
class Support:
    """A flat static support (table, floor): a point on its top face (3,) and its upward normal (3,),
    in the frame of the static meshes."""

    point: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        point, normal = np.asarray(self.point, dtype=np.float64), _unit(self.normal, "support normal")
        if point.shape != (3,) or not np.isfinite(point).all():
            raise ValueError(f"support point must be a finite (3,) vector, got {self.point!r}")
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "normal", normal)

    def transformed(self, rotation: np.ndarray, transl: np.ndarray) -> Support:
        """The support in the frame where a point x is ``rotation @ x + transl``."""
        return Support(rotation @ self.point + transl, rotation @ self.normal)


def free_fall_displacement(n_steps: int, gravity: float = 9.81, time_step: float = 1 / 240) -> float:
    """Distance (m) fallen from rest in n semi-implicit Euler steps: g dt^2 n(n+1)/2 (2.55 mm for 5 steps)."""
    return gravity * time_step**2 * n_steps * (n_steps + 1) / 2


def mass_properties(vertices: np.ndarray, faces: np.ndarray, mass: float) -> MassProperties:
    """Volume centroid and inertia of a closed, outward (V,3)/(F,3) mesh of uniform density and ``mass``."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if not mesh.volume > 0:
        raise ValueError(f"object mesh encloses volume {mesh.volume:.3g} m^3: it must be closed and outward-oriented")
    moments, axes = np.linalg.eigh(mesh.moment_inertia * (mass / mesh.volume))
    axes[:, 2] *= np.sign(np.linalg.det(axes))
    return MassProperties(np.asarray(mesh.center_mass, dtype=np.float64), axes, moments)


@dataclass(frozen=True)
class ObjectShape:
    """What every check of one object needs: its mass properties, its V-HACD decomposition (the OBJ on disk)
    and the (P, 3) corners of those hulls; the arrays are read-only (shared by the checkers of that object)."""

    mass_properties: MassProperties
    decomposition: Decomposition
    hull_points: np.ndarray


_OBJECT_SHAPES: OrderedDict[tuple[str, float, str], ObjectShape] = OrderedDict()


def object_shape(
    vertices: np.ndarray, faces: np.ndarray, config: PhysicsConfig, cache_dir: Path | None = None
) -> ObjectShape:
    """The ``ObjectShape`` of a (V,3)/(F,3) object mesh under ``config``'s mass and V-HACD settings.

    Built once per process for the same mesh bytes, mass, settings and ``cache_dir``: a process checking many
    sequences of one object (a chunked job) decomposes, reads the hulls and integrates the inertia once. The
    last ``OBJECT_CACHE_SIZE`` objects are kept; a hit reports ``decomposition.computed`` False, and an entry
    whose OBJ has left the disk cache is rebuilt.
    """
    start = time.perf_counter()
    vertices, faces = _validated_mesh(vertices, faces, "object mesh")
    settings = config.vhacd_settings()
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = (cache_key(vertices, faces, settings), float(config.mass), str(folder))
    shape = _OBJECT_SHAPES.get(key)
    if shape is not None and shape.decomposition.path.is_file():
        _OBJECT_SHAPES.move_to_end(key)
        reused = replace(shape.decomposition, computed=False, seconds=time.perf_counter() - start)
        return replace(shape, decomposition=reused)
    props = mass_properties(vertices, faces, config.mass)
    decomposition = decompose(vertices, faces, settings, folder)
    shape = ObjectShape(props, decomposition, np.vstack(read_hulls(decomposition.path)))
    for array in (props.center_of_mass, props.principal_axes, props.principal_inertia, shape.hull_points):
        array.flags.writeable = False
    _OBJECT_SHAPES[key] = shape
    while len(_OBJECT_SHAPES) > OBJECT_CACHE_SIZE:
        _OBJECT_SHAPES.popitem(last=False)
    return shape


def clear_object_shapes() -> None:
    """Empty the process's ``object_shape`` cache (the V-HACD files on disk stay)."""
    _OBJECT_SHAPES.clear()


class StabilityChecker:
    """Owns one pybullet DIRECT client holding the object; ``check`` a frame, or ``check_frames`` a sequence.

    A context manager; ``close()`` disconnects. ``client`` and ``object_id`` are the pybullet handles.
    """

    def __init__(
        self,
        object_vertices: np.ndarray,
        object_faces: np.ndarray,
        config: PhysicsConfig | None = None,
        cache_dir: Path | None = None,
    ) -> None:
        """Object mesh (V,3)/(F,3) in its own frame; its V-HACD is cached in ``cache_dir`` (``default_cache_dir()``)."""
        self.config = config if config is not None else PhysicsConfig()
        shape = object_shape(object_vertices, object_faces, self.config, cache_dir)
        self.mass_properties = shape.mass_properties
        self.decomposition: Decomposition = shape.decomposition
        self.hull_points = shape.hull_points  # (P, 3): the collision shape's corners
        self.client: int | None = p.connect(p.DIRECT)
        self.object_id = -1  # the object's body in the world of the latest check

    def resting_support(self, up: np.ndarray) -> Support:
        """The flat support under the object at its own frame's origin, normal ``up``, touching its collision shape."""
        up = _unit(up, "support normal")
        return Support(self.hull_points[np.argmin(self.hull_points @ up)], up)

    def __enter__(self) -> StabilityChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if self.client is not None and p.isConnected(physicsClientId=self.client):
            p.disconnect(physicsClientId=self.client)
        self.client = None

    def check(
        self,
        static_meshes: Sequence[Mesh],
        object_rotation: np.ndarray,
        object_transl: np.ndarray,
        gravity_direction: Sequence[float] = (0.0, 0.0, -1.0),
        stop_on_rule_failure: bool = False,
        support: Support | None = None,
    ) -> StabilityReading:
        """Simulate the object from rest at pose (R (3,3), t (3,)) among static (V,3)/(F,3) meshes.

        ``stop_on_rule_failure``: a gate's shortcut; when the 5-step rule fails, stop there (the
        protocol and hold readings are then NaN and ``hold_stable`` False). ``support``: a flat static
        surface added to the world (a table the object rests on).
        """
        rotation, transl = _validated_pose(object_rotation, object_transl, "object pose")
        gravity = self.config.gravity * _unit(gravity_direction)
        meshes = [_validated_mesh(v, f, f"static mesh {i}") for i, (v, f) in enumerate(static_meshes)]
        return self._simulate(meshes, rotation, transl, gravity, stop_on_rule_failure, support)

    def check_frames(
        self,
        static_meshes: Sequence[Mesh],
        object_rotations: np.ndarray,
        object_transl: np.ndarray,
        gravity_direction: Sequence[float] = (0.0, 0.0, -1.0),
        progress: bool = False,
    ) -> StabilityReadings:
        """``check`` each of T frames: object poses (T,3,3)/(T,3); static meshes ((T,V,3) or constant (V,3), (F,3)).

        Every input is validated before the first simulation; frame i reads exactly as ``check`` on it alone.
        """
        rotations, transl = np.asarray(object_rotations), np.asarray(object_transl)
        if rotations.ndim != 3 or transl.ndim != 2 or len(rotations) != len(transl):
            raise ValueError(f"object poses must be (T,3,3) and (T,3), got {rotations.shape} and {transl.shape}")
        n_frames = len(rotations)
        if n_frames == 0:
            return StabilityReadings.stack([])
        poses = [_validated_pose(rotations[i], transl[i], f"object pose of frame {i}") for i in range(n_frames)]
        gravity = self.config.gravity * _unit(gravity_direction)
        meshes = _validated_sequence_meshes(static_meshes, n_frames)
        readings = []
        for frame in tqdm(range(n_frames), desc="physics", unit="frame", disable=not progress):
            frame_meshes = [(v[frame] if v.ndim == 3 else v, f) for v, f in meshes]
            readings.append(self._simulate(frame_meshes, *poses[frame], gravity))
        return StabilityReadings.stack(readings)

    def _simulate(
        self,
        meshes: list[Mesh],
        rotation: np.ndarray,
        transl: np.ndarray,
        gravity: np.ndarray,
        stop: bool = False,
        support: Support | None = None,
    ) -> StabilityReading:
        """A fresh world, the object at rest at (R, t): run ``hold_steps`` steps and read three of them."""
        c, cid = self.config, self.client
        if cid is None:
            raise RuntimeError("StabilityChecker is closed")
        self._build_world(meshes, gravity)
        if support is not None:
            self._add_support(support)
        start = rotation @ self.mass_properties.center_of_mass + transl
        start_q = _quaternion(rotation @ self.mass_properties.principal_axes)
        p.resetBasePositionAndOrientation(self.object_id, start.tolist(), start_q, physicsClientId=cid)
        marks, states = {c.rule_steps, c.protocol_steps, c.hold_steps}, {}
        at_rest, watch_from = 0, max(c.rule_steps, c.protocol_steps)
        for step in range(1, max(marks) + 1):
            p.stepSimulation(physicsClientId=cid)
            if step in marks:
                states[step] = p.getBasePositionAndOrientation(self.object_id, physicsClientId=cid)
            if stop and step == c.rule_steps:
                rule = _travel(start, start_q, *states[step])
                if not rule[0] < c.rule_threshold:
                    nan = (float("nan"), float("nan"))
                    return StabilityReading(*rule, *nan, *nan, False, False)
            if c.rest_steps and watch_from <= step < c.hold_steps:
                at_rest = at_rest + 1 if self._at_rest() else 0
                settled = self._settled(start, start_q, step) if at_rest >= c.rest_steps else None
                if settled is not None:
                    states[c.hold_steps] = settled
                    break
        rule, protocol, hold = (
            _travel(start, start_q, *states[s]) for s in (c.rule_steps, c.protocol_steps, c.hold_steps)
        )
        return StabilityReading(*rule, *protocol, *hold, rule[0] < c.rule_threshold, hold[0] < c.hold_threshold)

    def _at_rest(self) -> bool:
        """The object moves slower than both rest speeds now."""
        linear, angular = p.getBaseVelocity(self.object_id, physicsClientId=self.client)
        c = self.config
        return bool(np.linalg.norm(linear) < c.rest_speed and np.linalg.norm(angular) < c.rest_angular_speed)

    def _settled(self, start: np.ndarray, start_q: Sequence[float], step: int) -> tuple | None:
        """At rest at ``step``: the pose now if the remaining steps, at ``rest_speed``, could not carry the travel
        across the hold threshold (the hold's verdict is settled and this pose is its reading), else None."""
        c = self.config
        pose = p.getBasePositionAndOrientation(self.object_id, physicsClientId=self.client)
        travel = _travel(start, start_q, *pose)[0]
        return pose if abs(travel - c.hold_threshold) > (c.hold_steps - step) * c.time_step * c.rest_speed else None

    def _build_world(self, meshes: list[Mesh], gravity: np.ndarray) -> None:
        """Empty the world and add the object and the static meshes.

        pybullet frees a triangle-mesh shape only on ``resetSimulation`` (``removeBody`` keeps it, and
        ``removeCollisionShape`` then refuses it), so every check starts from a reset world: no leak, and
        no contact state carried over from the previous check.
        """
        c, cid = self.config, self.client
        p.resetSimulation(physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=c.time_step, deterministicOverlappingPairs=1, physicsClientId=cid)
        p.setGravity(*gravity.tolist(), physicsClientId=cid)
        self.object_id = self._create_object()
        for vertices, faces in meshes:
            shape = p.createCollisionShape(
                p.GEOM_MESH,
                vertices=vertices.tolist(),
                indices=faces.ravel().tolist(),
                flags=p.GEOM_FORCE_CONCAVE_TRIMESH,
                physicsClientId=cid,
            )
            body = p.createMultiBody(0.0, shape, physicsClientId=cid)
            p.changeDynamics(
                body, -1, lateralFriction=STATIC_FRICTION, collisionMargin=c.collision_margin, physicsClientId=cid
            )
            if c.contact_stiffness > 0:
                stiffness, damping = c.pad_contact()
                p.changeDynamics(body, -1, contactStiffness=stiffness, contactDamping=damping, physicsClientId=cid)

    def _add_support(self, support: Support) -> None:
        """A static slab whose top face is the support's plane, centred under the point."""
        c, cid = self.config, self.client
        half = [SUPPORT_HALF_EXTENT, SUPPORT_HALF_EXTENT, SUPPORT_THICKNESS / 2]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        centre = support.point - support.normal * (SUPPORT_THICKNESS / 2)
        body = p.createMultiBody(
            0.0, shape, basePosition=centre.tolist(), baseOrientation=_z_to(support.normal), physicsClientId=cid
        )
        p.changeDynamics(
            body, -1, lateralFriction=STATIC_FRICTION, collisionMargin=c.collision_margin, physicsClientId=cid
        )

    def _create_object(self) -> int:
        """The dynamic object body: V-HACD hulls, inertial frame at the centre of mass along principal axes."""
        props, c, cid = self.mass_properties, self.config, self.client
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(self.decomposition.path), physicsClientId=cid)
        body = p.createMultiBody(
            c.mass,
            shape,
            baseInertialFramePosition=props.center_of_mass.tolist(),
            baseInertialFrameOrientation=_quaternion(props.principal_axes),
            physicsClientId=cid,
        )
        p.changeDynamics(
            body,
            -1,
            localInertiaDiagonal=props.principal_inertia.tolist(),
            lateralFriction=c.friction,
            restitution=0.0,
            linearDamping=0.0,
            angularDamping=0.0,
            collisionMargin=c.collision_margin,
            activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=cid,
        )
        return body


def _quaternion(matrix: np.ndarray) -> list[float]:
    """pybullet (x, y, z, w) quaternion of a (3,3) rotation."""
    return Rotation.from_matrix(matrix).as_quat().tolist()


def _travel(
    start: np.ndarray, start_q: Sequence[float], pos: Sequence[float], q: Sequence[float]
) -> tuple[float, float]:
    """Centre-of-mass distance (m) and rotation angle (rad) from (start (3,), start_q) to (pos (3,), q)."""
    return float(np.linalg.norm(np.subtract(pos, start))), _angle(start_q, q)


def _angle(q0: Sequence[float], q1: Sequence[float]) -> float:
    """Rotation angle (rad, in [0, pi]) from orientation q0 to q1 (pybullet quaternions)."""
    x, y, z, w = p.getDifferenceQuaternion(q0, q1)
    return float(2.0 * np.arctan2(np.linalg.norm([x, y, z]), abs(w)))


def _unit(direction: Sequence[float], what: str = "gravity_direction") -> np.ndarray:
    """(3,) unit vector of a non-zero finite direction."""
    d = np.asarray(direction, dtype=np.float64)
    if d.shape != (3,) or not np.isfinite(d).all() or not np.linalg.norm(d) > 0:
        raise ValueError(f"{what} must be a finite non-zero (3,) vector, got {direction!r}")
    return d / np.linalg.norm(d)


def _z_to(normal: np.ndarray) -> list[float]:
    """pybullet quaternion of a rotation taking +z to the unit ``normal`` (3,)."""
    rotation, _ = Rotation.align_vectors([normal], [[0.0, 0.0, 1.0]])
    return rotation.as_quat().tolist()


def _validated_pose(rotation: np.ndarray, transl: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(3,3) rotation and (3,) translation as float64, or ValueError naming ``what`` is wrong."""
    r, t = np.asarray(rotation, dtype=np.float64), np.asarray(transl, dtype=np.float64)
    if r.shape != (3, 3) or t.shape != (3,):
        raise ValueError(f"{what}: rotation must be (3,3) and translation (3,), got {r.shape} and {t.shape}")
    if not np.isfinite(r).all():
        raise ValueError(f"{what}: rotation has NaN or infinite entries")
    if not np.isfinite(t).all():
        raise ValueError(f"{what}: translation has NaN or infinite entries")
    if np.abs(r.T @ r - np.eye(3)).max() > ROTATION_TOLERANCE or np.linalg.det(r) < 0:
        raise ValueError(f"{what}: rotation is not a rotation matrix (R^T R != I or det < 0)")
    return r, t


def _validated_mesh(vertices: np.ndarray, faces: np.ndarray, what: str) -> Mesh:
    """(V,3) finite float64 vertices and (F,3) int64 faces indexing them, or ValueError naming ``what``."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"{what}: vertices must be a non-empty (V,3) array, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"{what}: faces must be a non-empty (F,3) array, got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"{what}: faces must be integers, got {f.dtype}")
    if not np.isfinite(v).all():
        raise ValueError(f"{what}: vertices have NaN or infinite entries")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{what}: face indices must lie in [0, {len(v)}), got [{f.min()}, {f.max()}]")
    return v, f.astype(np.int64)


def _validated_sequence_meshes(static_meshes: Sequence[Mesh], n_frames: int) -> list[Mesh]:
    """Each mesh as ((T,V,3) or constant (V,3) float64 vertices, (F,3) int64 faces), validated."""
    meshes = []
    for i, (vertices, faces) in enumerate(static_meshes):
        v = np.asarray(vertices, dtype=np.float64)
        if v.ndim != 3:
            meshes.append(_validated_mesh(v, faces, f"static mesh {i}"))
            continue
        if len(v) != n_frames:
            raise ValueError(f"static mesh {i}: {len(v)} frames of vertices for {n_frames} object poses")
        _, f = _validated_mesh(v[0], faces, f"static mesh {i}")
        bad = np.flatnonzero(~np.isfinite(v).all(axis=(1, 2)))
        if len(bad):
            raise ValueError(f"static mesh {i}, frame {bad[0]}: vertices have NaN or infinite entries")
        meshes.append((v, f))
    return meshes
