"""Writing upgraded sequences back in their source formats (docs/export_format.md).

``export_sequence(sequence_file, fmt, out)`` reads a canonical (upgraded) sequence and
writes it as ``grab`` (``.npz``), ``intercap`` (a segment folder with ``res_1.pkl`` /
``res_2.pkl``), ``generic`` (``.npz``) or ``hdf5`` (canonical), next to, never over,
the raw data. Every export carries its provenance (grip version, weights and config
hashes, source file and its hash) and is written atomically.

Names are imported on first use (PEP 562): a command-line parser in this package loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY: dict[str, str] = {}
_LAZY |= dict.fromkeys(("ExportError",), "grip.export.base")
_LAZY |= dict.fromkeys(("FORMATS", "export_sequence"), "grip.export.formats")

if TYPE_CHECKING:
    from grip.export.base import ExportError
    from grip.export.formats import FORMATS, export_sequence

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = ["FORMATS", "ExportError", "export_sequence"]
