"""After RNet: the fingers smoothed in time, then moved just enough to leave the object.

What it fixes, measured on the shipped demo (six sequences, the shipped weights): RNet's mean penetration
over contact frames is 2.6x the ground truth's and its deepest vertex 34 mm inside; its fingers jitter
1.4x the ground truth's. The penetration comes from the fingers' vertices (every vertex deeper than 3 mm
is skinned to finger bones alone), so moving the fingers alone can remove it.

1. **Smoothing**: each finger joint's rotation becomes the Gaussian-weighted chordal mean of its
   neighbours in time (``smooth_sigma`` frames, ``grip.geometry.rotations.smooth_rotations``).
2. **Projection**, per hand: the frames where the hand is within ``reach`` of the object (exact signed
   distance, ``MeshDistance``: the one the sensors use). On those frames the finger rotations become
   ``R_t exp([d_t])`` with per-joint axis-angle offsets d_t (t frames, 15 joints), found by Adam from
   d = 0 (its step decayed linearly to 0, so the offsets settle rather than rattle) on

       w_k * sum_v [relu(-sd_v - margin)^2               penetration, mm^2 (surface vertices v)
                    + deep * relu(-sd_v - deep_mm)^2]    ... and much more of it for the deep ones
     + contact * sum_(v closing) relu(sd_v + depth)^2    what is near closes onto the surface, mm^2
     + prior * sum_v |x_v - x_v^0|^2                     stay near the smoothed surface, mm^2
     + accel * sum_j |d_(t+1)j - 2 d_tj + d_(t-1)j|^2    no new jitter over consecutive frames, degrees^2

   where w_k grows from 1 to ``penetration_growth`` over the iterations (a penalty that tends to a
   constraint; its ``deep`` part reaches the few vertices buried far, which the smoothness term, spreading
   each correction over neighbouring frames, otherwise leaves inside) and the closing vertices are those
   within ``contact_band_mm`` of the surface (or inside) at the start, their weight fading to 0 over the
   next 0.5 mm. The contact term is there because the calibrated physics holds an object through the pads'
   overlap (skin is soft): fingers pushed just clear of the surface hold nothing, and on the carried frames
   the ground truth holds and the networks' hands drop, their fingers hover millimetres off the surface
   where the ground truth's touch it. Every term is continuous in the input, so inputs equal to rounding give
   fingers equal to about that (no threshold decides which frames or vertices count); a frame where
   nothing reaches in or comes near gets no gradient and is only smoothed.

   sd is read from the object's distance grids (``GridSDF``, trilinear: differentiable). The surfaces
   come from ``grip.body.fingers.FingerSurfaces``: exact, the arm and the palm held where the body puts
   them.

``ContactProjection.project`` returns the new fingers and a ``ProjectionReport``: the frames moved, how far
(degrees per joint), the deepest vertex before and after (exact distances) and the seconds taken.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.body.fingers import FingerSurfaces
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.geometry.rotations import axis_angle_to_matrix, smooth_rotations
from grip.runtime import ProcessCache

DEGREES = 180.0 / np.pi
MM = 1000.0
REFRESH = 10  # iterations between re-reads of which vertices are near the object
NEAR_BAND = 0.005  # m: vertices this close (or inside) are read from the grid; others cannot reach in by then
DEPTH_CHUNK = 256  # frames posed at once for the exact depths
ADAM_EPS = 1.0  # the loss's gradients are 1e2-1e4 per radian where a term acts (mm^2 terms)
SURFACE_CACHE = 16  # body shapes whose finger surfaces a projection keeps
CONTACT_FADE_MM = 0.5  # the contact term's weight fades from 1 to 0 over this much beyond contact_band_mm


@dataclass(frozen=True)
class ProjectionConfig:
    """The smoothing's and the projection's settings (module docstring); in every upgraded file's provenance.

    Attributes:
        smooth_sigma: frames; the Gaussian's standard deviation (0: no smoothing).
        iterations: Adam steps (0: no projection).
        step: Adam's learning rate (radians per step, about).
        margin_mm: the depth left alone (skin is soft: the ground truth's pads are mostly 0.3-1.3 mm inside).
        reach: metres; a frame is projected while the hand is this close to the object.
        prior: weight of the squared vertex displacement (mm^2) against the penetration (mm^2).
        accel: weight of the offsets' squared second difference over consecutive frames (degrees^2).
        contact: weight of the contact term: vertices within ``contact_band_mm`` of the surface (or inside) at
            the start pulled to ``contact_depth_mm`` inside (mm^2; the weight fades to 0 over the next 0.5 mm):
            the fingers close onto the object, which is what the physics needs to hold it.
        penetration_growth: the penetration term's weight grows from 1 to this over the iterations.
        deep_mm, deep: vertices deeper than ``deep_mm`` pay ``deep`` times more per mm^2 beyond it (the
            thumb buried 15 mm in a frame or two, which the other terms leave where it is).
    """

    smooth_sigma: float = 3.0
    iterations: int = 60
    step: float = 0.03
    margin_mm: float = 0.5
    reach: float = 0.01
    prior: float = 0.01
    accel: float = 60.0
    contact: float = 0.3
    contact_depth_mm: float = 0.2
    contact_band_mm: float = 8.0
    penetration_growth: float = 10.0
    deep_mm: float = 2.0
    deep: float = 10.0

    def __post_init__(self) -> None:
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        for name in (f.name for f in fields(self) if f.type == "float"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"projection {name} must be a finite number >= 0, got {value}")
        if self.penetration_growth < 1:
            raise ValueError(f"projection penetration_growth must be >= 1, got {self.penetration_growth}")

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class ProjectionReport:
    """What the projection did to one sequence (per hand: left, right).

    Attributes:
        frames: (2,) frames projected (the hand within ``reach`` of the object).
        mean_change_deg, max_change_deg: (2,) finger-joint rotation change over the projected frames.
        depth_before_mm, depth_after_mm: (2,) the deepest vertex over the sequence (exact, 0 when outside).
        seconds: wall time.
    """

    frames: list[int]
    mean_change_deg: list[float]
    max_change_deg: list[float]
    depth_before_mm: list[float]
    depth_after_mm: list[float]
    seconds: float

    def reproducible(self) -> dict:
        """The report without its clock reading (what a file may record: equal inputs, equal bytes)."""
        return {k: v for k, v in asdict(self).items() if k != "seconds"}


@dataclass
class _Scene:
    """One sequence as the projection reads it: body rotations (T, J, 3, 3) with the given fingers, root
    translations (T, 3), object poses (T, 3, 3), (T, 3), the hands' finger-only surfaces and the object's
    distances (exact, and the differentiable grid)."""

    rotations: torch.Tensor
    transl: torch.Tensor
    object_rot: torch.Tensor
    object_transl: torch.Tensor
    hands: FingerSurfaces
    distance: MeshDistance
    grid: GridSDF

    def local(self, points: torch.Tensor, frames: torch.Tensor | slice) -> torch.Tensor:
        """(B, V, 3) world points at ``frames`` -> the object's frame, ``R^T (p - t)``."""
        rotation, transl = self.object_rot[frames], self.object_transl[frames]
        return torch.einsum("bji,bvj->bvi", rotation, points - transl[:, None])

    def points_local(self, points: torch.Tensor, index: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        """The (N,) ``index`` (N, 2) entries (row, vertex) of (B, V, 3) world points at ``frames`` (B,) -> (N, 3)
        in the object's frame: only the points read are transformed (and carry gradients back)."""
        rows = frames[index[:, 0]]
        moved = points[index[:, 0], index[:, 1]] - self.object_transl[rows]
        return torch.einsum("nji,nj->ni", self.object_rot[rows], moved)


class ContactProjection:
    """The smoothing and the contact projection (module docstring) for one body model."""

    def __init__(self, body: BodyModel, config: ProjectionConfig | None = None) -> None:
        self.body = body
        self.config = config or ProjectionConfig()
        self._surfaces: ProcessCache[FingerSurfaces] = ProcessCache(SURFACE_CACHE)

    def surfaces(self, shape: np.ndarray) -> FingerSurfaces:
        """The finger-only surfaces of a body shape (the last ``SURFACE_CACHE`` shapes' kept: a chunk job's
        subjects)."""
        key = np.asarray(shape, dtype=np.float64).tobytes()
        return self._surfaces.get(key, lambda: FingerSurfaces(self.body, torch.as_tensor(shape, dtype=self.body.dtype)))

    def project(
        self, seq: Sequence, fingers: torch.Tensor, distance: MeshDistance
    ) -> tuple[torch.Tensor, ProjectionReport]:
        """Fingers (T, 2, 15, 3, 3) on ``seq``'s body and object -> smoothed and projected fingers
        (T, 2, 15, 3, 3) float32 on the CPU, and the report."""
        start = time.perf_counter()
        fingers = torch.as_tensor(fingers).detach().to("cpu", torch.float32)  # the object's grids are on the CPU
        if fingers.shape != (seq.n_frames, 2, 15, 3, 3):
            raise ValueError(f"fingers must be ({seq.n_frames}, 2, 15, 3, 3), got {tuple(fingers.shape)}")
        fingers = smooth_rotations(fingers, self.config.smooth_sigma)
        scene = _Scene(
            rotations=self.body.set_fingers(seq.joint_rotations(torch.float64), fingers.double()),
            transl=torch.as_tensor(seq.root_transl, dtype=self.body.dtype),
            object_rot=torch.as_tensor(seq.object_rotation, dtype=torch.float32),
            object_transl=torch.as_tensor(seq.object_transl, dtype=torch.float32),
            hands=self.surfaces(seq.shape),
            distance=distance,
            grid=GridSDF(distance),
        )
        before = self._depths(scene, fingers)
        out = fingers.clone()
        frames, mean_change, max_change = [], [], []
        for h in range(2):
            chosen = self._frames(before[h])
            frames.append(len(chosen))
            if len(chosen) == 0 or self.config.iterations == 0:
                mean_change.append(0.0)
                max_change.append(0.0)
                continue
            offsets = self._solve(scene, h, fingers[chosen, h], chosen)
            out[chosen, h] = fingers[chosen, h] @ axis_angle_to_matrix(offsets)
            angle = offsets.norm(dim=-1) * DEGREES
            mean_change.append(float(angle.mean()))
            max_change.append(float(angle.max()))
        after = self._depths(scene, out)
        report = ProjectionReport(
            frames=frames,
            mean_change_deg=mean_change,
            max_change_deg=max_change,
            depth_before_mm=[float(max(-d.min(), 0.0) * MM) if len(d) else 0.0 for d in before],
            depth_after_mm=[float(max(-d.min(), 0.0) * MM) if len(d) else 0.0 for d in after],
            seconds=time.perf_counter() - start,
        )
        return out, report

    def _depths(self, scene: _Scene, fingers: torch.Tensor) -> list[torch.Tensor]:
        """Per hand (T,) the exact minimum signed distance (m) of its surface vertices with ``fingers``."""
        rotations = self.body.set_fingers(scene.rotations, fingers.double()).to(self.body.dtype)
        out: list[list[torch.Tensor]] = [[], []]
        with torch.no_grad():
            for lo in range(0, len(rotations), DEPTH_CHUNK):
                frames = slice(lo, lo + DEPTH_CHUNK)
                surfaces = scene.hands.poser.surfaces(rotations[frames], scene.transl[frames])
                for h, surface in enumerate(surfaces):
                    local = scene.local(surface[:, :-1].float(), frames)
                    out[h].append(scene.distance.signed_distance(local).min(-1).values)
        return [torch.cat(parts) for parts in out]

    def _frames(self, depth: torch.Tensor) -> torch.Tensor:
        """(T,) minimum signed distances -> (K,) frames to project: the hand within ``reach`` of the object.

        No threshold on the depth: a frame whose fingers neither reach in nor touch gets no gradient and stays
        as it is, so nothing here jumps when an input moves by a rounding error."""
        return torch.nonzero(depth < self.config.reach)[:, 0]

    def _solve(self, scene: _Scene, h: int, fingers: torch.Tensor, chosen: torch.Tensor) -> torch.Tensor:
        """Axis-angle offsets (K, 15, 3) of hand ``h``'s fingers (K, 15, 3, 3) at the chosen (K,) frames."""
        c = self.config
        held = scene.hands.hold(scene.rotations[chosen], scene.transl[chosen])
        offsets = torch.zeros(len(chosen), 15, 3, requires_grad=True)
        # eps: gradients far below the terms' scale (a rounding error's) take steps in proportion, not Adam's
        # full step, so equal inputs to float precision give equal fingers to about that precision.
        optimiser = torch.optim.Adam([offsets], lr=c.step, eps=ADAM_EPS)
        # Adam's steps keep about ``step`` in size near the optimum, frame by frame: decayed to nothing,
        # so the offsets settle instead of rattling (which the next frame would see as jitter).
        schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda k: 1.0 - k / c.iterations)
        step1 = (chosen[1:] - chosen[:-1] == 1).float()[:, None, None]  # 1 between consecutive frames
        step2 = step1[1:] * step1[:-1]
        with torch.no_grad():
            start = scene.hands.hand(held, h, fingers)  # (K, V, 3)
        near = torch.empty(0, 2, dtype=torch.long)
        with torch.no_grad():  # the vertices near the surface now close onto it (weights fade to 0)
            start_sd = scene.grid(scene.local(start, chosen)) * MM
            fade = ((c.contact_band_mm - start_sd) / CONTACT_FADE_MM).clamp(0.0, 1.0)
            closing = torch.nonzero(fade > 0)
            close_weight = fade[closing[:, 0], closing[:, 1]]
        for k in range(c.iterations):
            vertices = scene.hands.hand(held, h, fingers @ axis_angle_to_matrix(offsets))
            if k % REFRESH == 0:  # the vertices that can reach into the object before the next refresh
                with torch.no_grad():
                    near = torch.nonzero(scene.grid(scene.local(vertices, chosen)) < NEAR_BAND)
            sd = scene.grid(scene.points_local(vertices, near, chosen))
            depth = -sd * MM
            penetration = torch.relu(depth - c.margin_mm).square().sum()
            penetration = penetration + c.deep * torch.relu(depth - c.deep_mm).square().sum()
            prior = ((vertices - start) * MM).square().sum()
            degrees = offsets * DEGREES
            accel = ((degrees[2:] - 2 * degrees[1:-1] + degrees[:-2]).square() * step2).sum()
            pressing = scene.grid(scene.points_local(vertices, closing, chosen))
            contact = (close_weight * torch.relu(pressing * MM + c.contact_depth_mm).square()).sum()
            weight = c.penetration_growth ** (k / c.iterations)  # towards a constraint: deep vertices end out
            loss = weight * penetration + c.contact * contact + c.prior * prior + c.accel * accel
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
        return offsets.detach()
