"""Export dispatch: one upgraded canonical sequence written in a source format (``export_sequence``)."""

from __future__ import annotations

from pathlib import Path

from grip.data.sequence import read_sequence
from grip.export.base import ExportError, check_target, export_provenance, in_source_frame, resolve_source
from grip.export.generic import write_generic, write_hdf5
from grip.export.grab import write_grab
from grip.export.intercap import BODY_FILE, OBJECT_FILE, write_intercap

FORMATS = ("grab", "intercap", "generic", "hdf5")


def export_sequence(
    sequence_file: str | Path,
    fmt: str,
    out: str | Path,
    source: str | Path | None = None,
    smplx_dir: str | Path | None = None,
) -> Path:
    """Export one canonical sequence file; returns what was written (a file, or the InterCap segment folder).

    Args:
        sequence_file: the upgraded canonical ``.h5``.
        fmt: one of ``FORMATS``.
        out: the output file (the segment folder for ``intercap``).
        source: the raw dataset file (GRAB ``.npz``, InterCap ``res_1.pkl`` or segment);
            None: found through the sequence's ``source_file`` provenance.
        smplx_dir: SMPL-X model folder (``grab`` / ``intercap``: the hand PCA basis; a y-up SMPL-X source:
            the rest pelvis); None: ``GRIP_SMPLX_DIR``.
    """
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; one of {FORMATS}")
    sequence_file, out = Path(sequence_file), Path(out)
    seq = read_sequence(sequence_file)
    if fmt in ("grab", "intercap") and seq.body_model != "smplx":
        raise ExportError(f"{sequence_file}: a {seq.body_model} body cannot be written as SMPL-X parameters ({fmt})")
    raw = resolve_source(seq, sequence_file, source)
    if fmt == "grab" and (raw is None or not raw.is_file()):
        raise ExportError(f"{sequence_file}: GRAB export needs the source GRAB .npz (--source); none found")
    protected = [sequence_file] + ([] if raw is None else [raw])
    provenance = export_provenance(seq, sequence_file, raw, fmt)
    if fmt != "hdf5":  # the dataset's formats: back in its own units and up axis (hdf5 stays canonical)
        seq = in_source_frame(seq, smplx_dir)
    if fmt == "intercap":
        segment = raw if raw is not None and raw.is_dir() else None
        segment = raw.parent if raw is not None and raw.name == BODY_FILE else segment
        protected += [] if segment is None else [segment / BODY_FILE, segment / OBJECT_FILE]
        for name in (BODY_FILE, OBJECT_FILE):
            check_target(out / name, protected)
        return write_intercap(seq, out, smplx_dir, provenance, segment)
    check_target(out, protected)
    if fmt == "grab":
        return write_grab(seq, raw, out, smplx_dir, provenance)
    if fmt == "generic":
        return write_generic(seq, sequence_file, out, provenance)
    return write_hdf5(seq, sequence_file, out, provenance)
