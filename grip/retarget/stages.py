"""The two retarget stages, file to file (``grip retarget-body``, ``grip retarget-hands``: the workflow's).

``retarget_body_file``: the dataset's sequence (SMPL-X) -> its Anny sequence, the fit's errors in its
provenance (``retarget_body``). ``retarget_hands_file``: the hands generated on that Anny sequence -> the
dataset's sequence with the mapped fingers, and a JSON report: the body fit, the mapping's error and each
hand's penetration, depth and contact before (Anny's hands) and after (the dataset model's own hand mesh).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from grip.body import load_body_model
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.evaluate.sequence import HandEvaluator
from grip.files import portable_path, write_json
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.retarget.body import retarget_body
from grip.retarget.hands import map_hands
from grip.sensors.precompute import resolve_mesh

CONTACT_KEYS = ("penetration_exact_cm3_mean", "penetration_depth_mm_max", "contact_ratio", "contact_frames")


def _with_mesh_from(seq: Sequence, source: Path, out: Path) -> Sequence:
    """``seq`` with its object mesh path made valid from ``out``'s folder (it was relative to ``source``'s)."""
    return dataclasses.replace(seq, object_mesh=portable_path(resolve_mesh(seq, source), out.parent))


def retarget_body_file(source: str | Path, out: str | Path, smplx_dir: str | Path | None = None) -> dict[str, Any]:
    """Fit Anny to the sequence in ``source`` and write it to ``out``; returns the fit's summary."""
    source, out = Path(source), Path(out)
    seq = read_sequence(source)
    body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender)
    result = retarget_body(seq, body, load_body_model("anny"))
    moved = _with_mesh_from(result.sequence, source, out)
    moved.provenance["retarget_body_source"] = portable_path(source)
    write_sequence(moved, out)
    return result.summary()


def _contact(evaluator: HandEvaluator) -> dict[str, dict[str, float]]:
    hands = evaluator.evaluate().summary["hands"]
    return {side: {key: values.get(key) for key in CONTACT_KEYS} for side, values in hands.items()}


def retarget_hands_file(
    generated: str | Path,
    source: str | Path,
    mesh: str | Path,
    out: str | Path,
    report: str | Path,
    smplx_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Map the fingers of ``generated`` (Anny) onto ``source``'s body; write ``out`` and the ``report`` JSON."""
    generated, source, out = Path(generated), Path(source), Path(out)
    anny_seq, seq = read_sequence(generated), read_sequence(source)
    anny = load_body_model("anny")
    body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender)
    clean, distance = load_clean_mesh(mesh), distance_for_mesh(mesh)
    mapped = map_hands(anny_seq, anny, seq, body, distance=distance)
    result = _with_mesh_from(mapped.sequence, source, out)
    result.provenance["retarget_hands_source"] = portable_path(generated)
    summary = {
        "sequence": seq.sequence_id,
        "body_fit": json.loads(anny_seq.provenance.get("retarget_body", "{}")),
        "hand_map": mapped.summary(),
        "before": _contact(HandEvaluator(anny, anny_seq, clean, distance)),
        "after": _contact(HandEvaluator(body, result, clean, distance)),
    }
    result.provenance["retarget_hands"] = json.dumps(mapped.summary(), sort_keys=True)
    write_sequence(result, out)
    write_json(report, summary)
    return summary
