"""Upgrading sequence files: the pipeline's hands (and ANet's arms) written into a copy of each input.

``predict_many`` (what ``Pipeline.predict_many`` and ``grip predict`` run) reads each file, predicts
it batched or streamed, and writes ``upgraded_sequence``: the input with the predicted fingers (and
denoised arms) in ``pose``, everything else unchanged, its provenance naming the weights, the config
and the source file. A failing file is recorded and skipped.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from grip.body.base import BodyModel
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.files import portable_path, sha256_file
from grip.geometry.distance import MeshDistance
from grip.inference.pipeline import Pipeline
from grip.inference.steps import Prediction, replace_joints, with_rotvec
from grip.inference.streaming import stream_sequence
from grip.mesh.cleaned import distance_for_mesh
from grip.sensors.precompute import resolve_mesh

log = logging.getLogger(__name__)


@dataclass
class PredictReport:
    """What ``predict_many`` did: written files (input -> output), failures (input -> error), time per stage."""

    written: dict[str, str] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    frames: int = 0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def frames_per_s(self) -> float:
        """Frames over the models' and sensors' time (file reading and writing excluded)."""
        return self.frames / self.timings["total"] if self.timings.get("total") else 0.0


def predict_many(
    pipeline: Pipeline,
    paths: Iterable[str | Path],
    out_dir: str | Path,
    mesh: str | Path | None = None,
    stream: bool = False,
    progress: bool = True,
    smplx_dir: str | Path | None = None,
) -> PredictReport:
    """Upgrade sequence files into ``out_dir/<input file name>``; a failing file is recorded and skipped.

    ``mesh``: one cleaned mesh for every sequence (default: each file's ``object/mesh``);
    ``stream``: run each sequence frame by frame through ``StreamingPredictor`` (same outputs);
    ``smplx_dir``: the SMPL-X model folder, for subjects of another gender than the weights'
    (``Pipeline.for_sequence``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report, distances = PredictReport(), {}
    for path in tqdm([Path(p) for p in paths], desc="predict", unit="seq", disable=not progress):
        try:
            prediction = _upgrade_file(pipeline, path, out / path.name, mesh, distances, stream, report, smplx_dir)
        except Exception as exc:  # one sequence's failure of any kind is recorded; the others go on
            report.failed[str(path)] = f"{type(exc).__name__}: {exc}"
            log.error("predict: %s: %s", path, exc)
            continue
        report.written[str(path)] = str(out / path.name)
        report.frames += prediction.n_frames
        for stage, seconds in prediction.timings.items():
            report.timings[stage] = report.timings.get(stage, 0.0) + seconds
    return report


def _upgrade_file(
    pipeline: Pipeline,
    path: Path,
    target: Path,
    mesh: str | Path | None,
    distances: dict[Path, MeshDistance],
    stream: bool,
    report: PredictReport,
    smplx_dir: str | Path | None = None,
) -> Prediction:
    if str(target) in report.written.values():
        raise ValueError(f"another input has the file name {path.name}: its output {target} was written already")
    if target.resolve() == path.resolve():
        raise ValueError(f"the output {target} would overwrite the input: choose another --out")
    seq = read_sequence(path)
    pipeline = pipeline.for_sequence(seq, smplx_dir)
    mesh_path = resolve_mesh(seq, path, Path(mesh) if mesh is not None else None)
    if mesh_path not in distances:
        distances[mesh_path] = distance_for_mesh(mesh_path)
    if stream:
        prediction = stream_sequence(pipeline, seq, distances[mesh_path])
    else:
        prediction = pipeline.predict_sequence(seq, distances[mesh_path])
    relative = portable_path(mesh_path, target.parent)
    upgraded = upgraded_sequence(seq, prediction, pipeline.body, pipeline.provenance(path), relative)
    if mesh is not None:
        upgraded.object_mesh_sha256 = sha256_file(mesh_path, chars=16)
    write_sequence(upgraded, target)
    return prediction


def upgraded_sequence(
    seq: Sequence,
    prediction: Prediction,
    body: BodyModel,
    provenance: dict[str, str],
    object_mesh: str | None = None,
) -> Sequence:
    """``seq`` with the predicted fingers (and ANet's arms) in ``pose``; all else kept (``hands_gt``
    included), ``provenance`` added, ``object_mesh`` replaced when given (a path valid from the new
    file's folder). The creation time becomes the time of writing."""
    fingers = body.finger_joint_index().reshape(-1).tolist()
    hands = prediction.hands.reshape(prediction.n_frames, len(fingers), 3, 3)
    rotvec = replace_joints(seq.joint_rotvec(), fingers, hands)
    if prediction.arms is not None:
        rotvec = replace_joints(rotvec, prediction.arm_joints, prediction.arms)
    kept = {k: v for k, v in seq.provenance.items() if k != "created_utc"}
    upgraded = with_rotvec(seq, rotvec)
    return dataclasses.replace(
        upgraded, root_orient=seq.root_orient, object_mesh=object_mesh or seq.object_mesh, provenance=kept | provenance
    )
