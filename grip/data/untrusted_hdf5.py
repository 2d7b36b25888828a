"""Opening an HDF5 file from a stranger: nothing outside the file is read.

HDF5 can make a file read another one without the reader asking: an external link (a group or dataset
that lives in another file), a virtual dataset (a view over datasets of other files) and external raw
storage (a dataset whose bytes are any file on the machine, ``/etc/passwd`` included). h5py follows all
three silently. ``open_untrusted`` opens a file read-only and refuses it, naming the file and the field,
when any object in it is one of these; every reader of dataset files goes through it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import h5py

ErrorFactory = Callable[[Path, str, str], Exception]  # (file, field, problem) -> the reader's error


def outside_reference(f: h5py.File) -> tuple[str, str] | None:
    """(object name, what it reads from outside) of the first object of ``f`` that reads another file, or None.

    Visits every link without following external ones; soft links stay inside the file.
    """

    def check(name: str, link: h5py.HardLink | h5py.SoftLink | h5py.ExternalLink) -> tuple[str, str] | None:
        if isinstance(link, h5py.ExternalLink):
            return name, f"is an external link to {link.filename!r} (path {link.path!r})"
        if not isinstance(link, h5py.HardLink):
            return None
        node = f.get(name)
        if isinstance(node, h5py.Dataset):
            if node.is_virtual:
                sources = sorted({m.file_name for m in node.virtual_sources()})
                return name, f"is a virtual dataset over {sources}"
            if node.external:
                return name, f"stores its bytes in external files {[e[0] for e in node.external]}"
        return None

    return f.visititems_links(check)


def open_untrusted(path: str | Path, error: ErrorFactory, file_field: str = "<file>", **options) -> h5py.File:
    """``path`` opened read-only after checking that it reads nothing outside itself.

    ``error(path, field, problem)`` builds the reader's exception: for an unreadable file (field
    ``file_field``) and for an object that links outside (field: the object's name). ``options`` go to
    ``h5py.File`` (``rdcc_nbytes``, ...).
    """
    path = Path(path)
    try:
        f = h5py.File(path, "r", **options)
    except (OSError, ValueError) as exc:
        raise error(path, file_field, f"is not a readable HDF5 file ({exc})") from exc
    try:
        found = outside_reference(f)
    except (OSError, KeyError, RuntimeError, ValueError, SystemError) as exc:  # SystemError: h5py on flipped bytes
        f.close()
        raise error(path, file_field, f"has an unreadable object header ({exc})") from exc
    if found is not None:
        f.close()
        name, problem = found
        raise error(path, name, f"{problem}: a dataset file may not read other files")
    return f


def read_bounded(node: object, path: Path, field: str, error: ErrorFactory, max_bytes: int) -> object:
    """The values of ``node``, a dataset of an untrusted file, once it is one and declares at most ``max_bytes``
    (a 3 KB file can declare terabytes); ``error`` otherwise, naming the file and the field."""
    if not isinstance(node, h5py.Dataset):
        raise error(path, field, "is not a dataset")
    if node.size * node.dtype.itemsize > max_bytes:
        raise error(path, field, f"declares {node.shape} {node.dtype}, over {max_bytes} B")
    return node[()]
