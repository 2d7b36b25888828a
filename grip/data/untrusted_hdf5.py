"""Opening an HDF5 file from a stranger: nothing outside the file is read.

HDF5 can make a file read another one without the reader asking: an external link (a group or dataset
that lives in another file), a virtual dataset (a view over datasets of other files) and external raw
storage (a dataset whose bytes are any file on the machine, ``/etc/passwd`` included). h5py follows all
three silently. ``open_untrusted`` opens a file read-only and refuses it, naming the file and the field,
when any object in it is one of these; every reader of dataset files goes through it.

It also walks the file's global heap collections (where variable-length strings live) before libhdf5 does:
libhdf5 2.0 loops forever on a collection with a zero-size free-space entry and reads past the end of one
whose object sizes overrun it, both a few flipped bytes away from a valid file.
"""

from __future__ import annotations

import mmap
import struct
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


GLOBAL_HEAP_SIGNATURE = b"GCOL\x01\x00\x00\x00"  # a collection: signature, version 1, 3 reserved bytes
_HEADER = 16  # collection header (signature, version, reserved, 8-byte size) and object header alike


def global_heap_problem(path: Path) -> str | None:
    """What is wrong with the first damaged global heap collection of ``path``, or None.

    Walks each collection's objects the way libhdf5 reads them (index, references, size; objects padded to
    8 bytes, the free-space entry ``index 0`` spans its own header): every step must advance and the walk must
    end at the collection's end. Assumes 8-byte lengths (h5py's default and every file written here).
    """
    with open(path, "rb") as handle:
        try:
            raw = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # an empty file: h5py will say it is not HDF5
            return None
        with raw:
            start = raw.find(GLOBAL_HEAP_SIGNATURE)
            while start >= 0:
                problem = _collection_problem(raw, start)
                if problem is not None:
                    return f"global heap collection at byte {start}: {problem}"
                start = raw.find(GLOBAL_HEAP_SIGNATURE, start + 1)
    return None


def _collection_problem(raw: mmap.mmap, start: int) -> str | None:
    """The damage of the collection at byte ``start`` of ``raw``, or None when its objects tile it."""
    if start + _HEADER > len(raw):
        return "truncated header"
    (size,) = struct.unpack_from("<Q", raw, start + 8)
    end = start + size
    if size < _HEADER or end > len(raw):
        return f"declares {size} B, the file has {len(raw) - start} B from there"
    at = start + _HEADER
    while at < end:
        if at + _HEADER > end:  # libhdf5 takes a tail shorter than a header as free space
            break
        index, _, _, length = struct.unpack_from("<HHIQ", raw, at)
        step = length if index == 0 else _HEADER + (length + 7) // 8 * 8
        if step <= 0:
            return f"free-space entry at byte {at} has size 0 (libhdf5 would loop on it)"
        if at + step > end:
            return f"object {index} at byte {at} has size {length}, past the collection's end ({size} B)"
        at += step
    return None


def open_untrusted(path: str | Path, error: ErrorFactory, file_field: str = "<file>", **options) -> h5py.File:
    """``path`` opened read-only after checking that it reads nothing outside itself.

    ``error(path, field, problem)`` builds the reader's exception: for an unreadable file (field
    ``file_field``) and for an object that links outside (field: the object's name). ``options`` go to
    ``h5py.File`` (``rdcc_nbytes``, ...).
    """
    path = Path(path)
    try:
        heap = global_heap_problem(path)
        f = h5py.File(path, "r", **options)
    except (OSError, ValueError) as exc:
        raise error(path, file_field, f"is not a readable HDF5 file ({exc})") from exc
    if heap is not None:
        f.close()
        raise error(path, file_field, f"is damaged: {heap}")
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
