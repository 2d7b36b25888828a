"""Contact-sheet examples of each grasp type for the dataset card: ``examples/<type>_<sequence>.png``.

Per type, up to ``SynthConfig.card_examples`` written sequences are rendered (``grip.render.render_file``:
keyframes of approach, grasp, manipulation and release; the wide view, the flat input hands and the
ground-truth hands), choosing distinct objects first, in sequence-id order, so a seed gives the same
examples. A sheet that cannot be rendered (no EGL on the machine, a file that fails to read) is named in
the card with its error; the data set is complete without it.
"""

from __future__ import annotations

import logging
from pathlib import Path

from tqdm import tqdm

from grip.body import load_body_model
from grip.data.sequence import SequenceFormatError
from grip.render import RenderError, render_file
from grip.synth.worker import SequenceResult, sequence_file

log = logging.getLogger(__name__)
EXAMPLES_DIR = "examples"


def pick_examples(results: list[SequenceResult], per_type: int) -> dict[str, list[SequenceResult]]:
    """type -> up to ``per_type`` written sequences of that type: one per object first (in sequence-id
    order), then more of the same objects."""
    out: dict[str, list[SequenceResult]] = {}
    for name in sorted({r.grasp_type for r in results if r.ok}):
        mine = sorted((r for r in results if r.ok and r.grasp_type == name), key=lambda r: r.sequence_id)
        seen: set[str] = set()
        first = [r for r in mine if not (r.object_id in seen or seen.add(r.object_id))]
        chosen = (first + [r for r in mine if r not in first])[:per_type]
        if chosen:
            out[name] = chosen
    return out


def example_png(name: str, sequence_id: str) -> str:
    """The sheet's path relative to the output folder."""
    return f"{EXAMPLES_DIR}/{name}_{sequence_id}.png"


def write_examples(out: Path, results: list[SequenceResult], per_type: int, progress: bool = True) -> dict:
    """Render the examples of ``pick_examples`` into ``out/examples``; returns type -> [{"sequence", "object",
    "png"} or {"sequence", "object", "error"}] (paths relative to ``out``)."""
    chosen = pick_examples(results, per_type)
    if not chosen:
        return {}
    (out / EXAMPLES_DIR).mkdir(parents=True, exist_ok=True)
    body = load_body_model("anny")
    written: dict[str, list[dict]] = {}
    todo = [(name, r) for name, rs in chosen.items() for r in rs]
    for name, r in tqdm(todo, desc="card examples", unit="sheet", disable=not progress):
        entry = {"sequence": r.sequence_id, "object": r.object_id}
        png = example_png(name, r.sequence_id)
        try:
            render_file(sequence_file(out, r.split, r.sequence_id), out / png, body=body)
            entry["png"] = png
        except (RenderError, SequenceFormatError, OSError) as exc:  # named in the card; the data set stands
            log.warning("no contact sheet for %s: %s", r.sequence_id, exc)
            entry["error"] = f"{type(exc).__name__}: {exc}"
        written.setdefault(name, []).append(entry)
    return written
