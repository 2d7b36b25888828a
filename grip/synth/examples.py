"""Contact-sheet examples for the dataset card: ``examples/<kind>_<sequence>.png``.

For each grasp type, use motion and finger adjustment written (``GROUPS``: the card's section -> the
``SequenceResult`` field naming the kind), up to ``SynthConfig.card_examples`` written sequences are
rendered (``grip.render.render_file``: the wide view, the flat input hands and the ground-truth hands),
distinct objects first, in sequence-id order, so a seed gives the same examples. The columns are the
keyframes of approach, grasp, manipulation and release, plus the held frame where the object is turned
most (a pour, an inspection, a tilt) and the one where the fingers are farthest from the grasp (an
adjustment). A sheet that cannot be rendered (no EGL on the machine, a file that fails to read) is named
in the card with its error; the data set is complete without it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grip.body import load_body_model
from grip.data.sequence import Sequence, SequenceFormatError, read_sequence
from grip.render import RenderError, render_file
from grip.render.sheet import keyframes
from grip.synth.gates import finger_change_frames, grasping_hands, held_frames
from grip.synth.worker import SequenceResult, sequence_file

log = logging.getLogger(__name__)
EXAMPLES_DIR = "examples"
GROUPS = {"grasp_types": "grasp_type", "use_motions": "use_motion", "finger_adjustments": "adjusted_kind"}
TURNED = 0.2  # rad: a held object turned more than this from its first held frame gets a column


def pick_examples(results: list[SequenceResult], per_kind: int, field: str = "grasp_type") -> dict[str, list]:
    """kind (the results' ``field``) -> up to ``per_kind`` written sequences of that kind: one per object first
    (in sequence-id order), then more of the same objects."""
    out: dict[str, list[SequenceResult]] = {}
    for name in sorted({getattr(r, field) for r in results if r.ok} - {""}):
        mine = sorted((r for r in results if r.ok and getattr(r, field) == name), key=lambda r: r.sequence_id)
        seen: set[str] = set()
        first = [r for r in mine if not (r.object_id in seen or seen.add(r.object_id))]
        chosen = (first + [r for r in mine if r not in first])[:per_kind]
        if chosen:
            out[name] = chosen
    return out


def example_frames(seq: Sequence) -> list[int]:
    """The sheet's columns: the keyframes, the held frame turned most (if over ``TURNED``) and the held frame
    whose fingers are farthest from the grasp (if they move)."""
    frames = set(keyframes(seq.phase, seq.n_frames))
    held = held_frames(seq) if seq.phase is not None else np.array([], int)
    if len(held):
        R = seq.object_rotation[held]
        cos = (np.einsum("ji,tji->t", R[0], R) - 1.0) / 2.0  # trace(R0^T Rt) - 1, halved
        turned = np.arccos(np.clip(cos, -1.0, 1.0))
        if turned.max() > TURNED:
            frames.add(int(held[turned.argmax()]))
        if seq.hands_gt is not None and seq.contact is not None:
            hands = grasping_hands(seq, held)
            changes = finger_change_frames(seq, held, hands)
            if len(changes):
                moved = np.abs(seq.hands_gt[changes][:, hands] - seq.hands_gt[held[0]][hands]).max(axis=(1, 2, 3))
                frames.add(int(changes[moved.argmax()]))
    return sorted(frames)


def example_png(name: str, sequence_id: str) -> str:
    """The sheet's path relative to the output folder."""
    return f"{EXAMPLES_DIR}/{name}_{sequence_id}.png"


def write_examples(out: Path, results: list[SequenceResult], per_kind: int, progress: bool = True) -> dict:
    """Render the examples of every group of ``GROUPS`` into ``out/examples``; returns group -> kind ->
    [{"sequence", "object", "png"} or {"sequence", "object", "error"}] (paths relative to ``out``)."""
    chosen = {group: pick_examples(results, per_kind, field) for group, field in GROUPS.items()}
    todo = [(group, name, r) for group, kinds in chosen.items() for name, rs in kinds.items() for r in rs]
    if not todo:
        return {}
    (out / EXAMPLES_DIR).mkdir(parents=True, exist_ok=True)
    body = load_body_model("anny")
    written: dict[str, dict[str, list[dict]]] = {}
    for group, name, r in tqdm(todo, desc="card examples", unit="sheet", disable=not progress):
        entry = {"sequence": r.sequence_id, "object": r.object_id}
        png = example_png(name, r.sequence_id)
        path = sequence_file(out, r.split, r.sequence_id)
        try:
            frames = example_frames(read_sequence(path))
            render_file(path, out / png, body=body, sheet_frames=frames)
            entry["png"] = png
        except (RenderError, SequenceFormatError, OSError) as exc:  # named in the card; the data set stands
            log.warning("no contact sheet for %s: %s", r.sequence_id, exc)
            entry["error"] = f"{type(exc).__name__}: {exc}"
        written.setdefault(group, {}).setdefault(name, []).append(entry)
    return written
