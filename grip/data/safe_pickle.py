"""Unpickling untrusted dataset files without running their code.

Several datasets ship pickles: GRAB's ``.npz`` files hold 0-d object arrays (a
pickle after each member's ``.npy`` header), InterCap ships ``.pkl`` files. A
pickle can call any importable function (``os.system``, ``builtins.eval``...), so
``np.load(allow_pickle=True)`` / ``pickle.load`` on a downloaded file runs
whatever the file says. Here a restricted ``pickle.Unpickler`` resolves only the
globals that plain containers and numpy arrays need:

* numpy: ``numpy.dtype``, ``_reconstruct`` and ``scalar`` from
  ``numpy.core.multiarray`` / ``numpy._core.multiarray``, ``_frombuffer`` from
  ``numpy.core.numeric`` / ``numpy._core.numeric`` (pickle protocol 5), and
  ``numpy.ndarray`` as the type argument of ``_reconstruct`` only (not callable);
* containers: ``set``, ``frozenset``, ``complex``, ``bytes`` and ``bytearray`` (from
  data, not from a size), in ``builtins`` or Python 2's ``__builtin__``, and
  ``collections.OrderedDict``;
* ``_codecs.encode``, which protocol-2 pickles use for bytes, limited to latin-1.

Anything else raises ``UnsafePickleError`` naming the file and the refused global,
before anything is called. What the allowed callables build is checked too:

* ``_reconstruct`` only builds plain ``ndarray`` objects of at most one element
  (real pickles build an empty array, then fill it from the data in the file);
* ``BUILD`` (``__setstate__``) is allowed on arrays and dtypes only; an array's
  state must carry exactly the data its shape and dtype need (no allocation the
  file does not pay for), and a dtype's state must be the one numpy itself writes
  for that dtype, up to byte order (a crafted state can flag a float dtype as
  holding object pointers). Structured and datetime dtypes are therefore refused.

The unpickler is CPython's pure-Python one (``pickle._Unpickler``): its memo is a
dict, where the C unpickler sizes an array by the largest memo index in the file
(one corrupt ``LONG_BINPUT`` could ask for tens of GB), and its ``BUILD`` step can
be intercepted.

``load_npz_objects`` reads an ``.npz`` member by member: the ``.npy`` header is
parsed with ``numpy.lib.format`` (``read_magic``, ``read_array_header_1_0/2_0``),
numeric arrays are read without pickle after checking that the member holds
exactly the bytes its header announces, and object arrays are unpickled with the
restricted unpickler; 0-d object arrays become their item (``.item()``).
"""

from __future__ import annotations

import collections
import io
import math
import pickle
import zipfile
from collections.abc import Collection
from pathlib import Path
from typing import Any, BinaryIO, ClassVar

import numpy as np
import numpy._core.multiarray as _multiarray
import numpy._core.numeric as _numeric
from numpy.lib import format as npy_format

MAX_MEMBER_BYTES = 4 << 30  # largest npz member accepted (GRAB's largest are a few hundred MB)
MAX_HEADER_BYTES = 10_000


class UnsafePickleError(ValueError):
    """A pickle asked for a global outside the allowlist; nothing was called."""

    def __init__(self, source: str | Path, global_name: str) -> None:
        self.source, self.global_name = str(source), global_name
        super().__init__(
            f"{source}: refusing to unpickle: the data asks for '{global_name}', which is not a numpy array, "
            "dtype or plain container (the file may be malicious or not what it claims to be)"
        )


class PickleDataError(ValueError):
    """Data that is not a readable pickle / npz (truncated, corrupt, wrong layout)."""

    def __init__(self, source: str | Path, member: str, problem: str) -> None:
        self.source, self.member, self.problem = str(source), member, problem
        super().__init__(f"{source}: {member}: {problem}")


class _NdarrayType:
    """What ``numpy.ndarray`` resolves to: the type argument of ``_reconstruct``.

    Not callable: ``ndarray(shape, object)`` would allocate whatever shape the file names.
    """


_NDARRAY = _NdarrayType()


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    """numpy's ``_reconstruct`` limited to plain ndarrays of at most one element."""
    if subtype is not _NDARRAY:
        raise pickle.UnpicklingError(f"_reconstruct of {subtype!r} (only numpy.ndarray is allowed)")
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    if not all(isinstance(d, int) and d >= 0 for d in dims) or math.prod(dims) > 1:
        raise pickle.UnpicklingError(f"_reconstruct with shape {shape!r} (pickles start from an empty array)")
    return _multiarray._reconstruct(np.ndarray, dims, dtype)


def _latin1_encode(text: str, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes objects (latin-1 only)."""
    if not isinstance(text, str) or encoding.replace("_", "-").lower() not in ("latin1", "latin-1", "iso-8859-1"):
        raise pickle.UnpicklingError(f"_codecs.encode with encoding {encoding!r} (only latin-1 is allowed)")
    return text.encode("latin-1")


def _bytes_of(*args: Any) -> bytes:
    """``bytes(...)`` as protocol 0-2 pickles use it (``bytes()``, ``bytes(list_of_ints)``), never ``bytes(n)``."""
    if args and not isinstance(args[0], list | tuple | bytes | bytearray):
        raise pickle.UnpicklingError(f"bytes({type(args[0]).__name__}) (only bytes() and bytes(list) are allowed)")
    return bytes(*args)


def _bytearray_of(*args: Any) -> bytearray:
    """``bytearray(...)`` from bytes or a list, never ``bytearray(n)``."""
    return bytearray(_bytes_of(*args[:1]))


_CONTAINERS = {"set": set, "frozenset": frozenset, "complex": complex, "bytearray": _bytearray_of, "bytes": _bytes_of}
ALLOWED_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): _NDARRAY,
    ("numpy", "dtype"): np.dtype,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("_codecs", "encode"): _latin1_encode,
    **{(m, "_reconstruct"): _reconstruct for m in ("numpy.core.multiarray", "numpy._core.multiarray")},
    **{(m, "scalar"): _multiarray.scalar for m in ("numpy.core.multiarray", "numpy._core.multiarray")},
    **{(m, "_frombuffer"): _numeric._frombuffer for m in ("numpy.core.numeric", "numpy._core.numeric")},
    **{(m, name): obj for m in ("builtins", "__builtin__") for name, obj in _CONTAINERS.items()},
}


class RestrictedUnpickler(pickle._Unpickler):
    """Pure-Python ``pickle`` unpickler: ``find_class`` resolves only ``ALLOWED_GLOBALS``, ``BUILD`` is checked."""

    dispatch: ClassVar[dict[int, Any]] = dict(pickle._Unpickler.dispatch)

    def __init__(self, file: BinaryIO, source: str | Path) -> None:
        super().__init__(file, encoding="latin1")  # latin1: Python 2 pickles of numpy arrays
        self.source = str(source)

    def find_class(self, module: str, name: str) -> Any:
        try:
            return ALLOWED_GLOBALS[(module, name)]
        except (KeyError, TypeError):
            raise UnsafePickleError(self.source, f"{module}.{name}") from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(self.source, f"persistent id {pid!r}")

    def load_build(self) -> None:
        """``BUILD``: ``obj.__setstate__(state)`` for arrays and dtypes with a checked state."""
        state, obj = self.stack[-1], self.stack[-2]
        if isinstance(obj, np.dtype):
            _check_dtype_state(obj, state)
        elif isinstance(obj, np.ndarray):
            _check_array_state(state)
        else:
            raise UnsafePickleError(self.source, f"BUILD of a {type(obj).__name__}")
        super().load_build()

    dispatch[pickle.BUILD[0]] = load_build


def _check_dtype_state(dtype: np.dtype, state: Any) -> None:
    """The state numpy writes for ``dtype`` itself, byte order aside (no crafted flags or fields)."""
    canonical = dtype.__reduce__()[2]
    try:
        ok = (
            isinstance(state, tuple)
            and len(state) == len(canonical)
            and state[0] == canonical[0]
            and state[1] in ("<", ">", "|", "=")
            and state[2:] == canonical[2:]
        )
    except Exception:  # comparing crafted contents (e.g. arrays) can raise
        ok = False
    if not ok:
        raise pickle.UnpicklingError(f"dtype {dtype} with a state numpy does not write for it: {state!r:.200}")


def _check_array_state(state: Any) -> None:
    """``(version, shape, dtype, fortran, data)``: ``data`` holds exactly what shape and dtype need."""
    if not isinstance(state, tuple) or len(state) not in (4, 5):
        raise pickle.UnpicklingError("array state is not a 4- or 5-tuple")
    shape, dtype, raw = state[-4], state[-3], state[-1]
    if not isinstance(shape, tuple) or not all(isinstance(d, int) and d >= 0 for d in shape):
        raise pickle.UnpicklingError(f"array shape {shape!r:.100}")
    if not isinstance(dtype, np.dtype):
        raise pickle.UnpicklingError(f"array dtype {type(dtype).__name__}")
    count = math.prod(shape)
    if dtype.hasobject:
        ok = isinstance(raw, list) and len(raw) == count
    else:
        ok = isinstance(raw, bytes | bytearray | str) and len(raw) == count * dtype.itemsize
    if not ok:
        raise pickle.UnpicklingError(f"array data does not match shape {shape} and dtype {dtype}")


def safe_loads(data: bytes, source: str | Path) -> Any:
    """Unpickle ``data`` with the restricted unpickler; ``source`` names it in errors."""
    return safe_load(io.BytesIO(data), source)


def safe_load(fileobj: BinaryIO, source: str | Path) -> Any:
    """Unpickle the (first) object in ``fileobj`` with the restricted unpickler.

    Raises ``UnsafePickleError`` for a refused global and ``PickleDataError`` for
    anything else that stops the load (truncated or corrupt data).
    """
    try:
        return RestrictedUnpickler(fileobj, source).load()
    except UnsafePickleError:
        raise
    except Exception as exc:  # untrusted bytes: any failure of the load is a data error
        raise PickleDataError(source, "<pickle>", f"not a readable pickle ({type(exc).__name__}: {exc})") from exc


def load_npz_objects(path: str | Path) -> dict[str, Any]:
    """Read every member of an ``.npz``; object arrays through the restricted unpickler.

    Returns ``{name: value}`` with ``name`` the member name without ``.npy``; a 0-d
    object array becomes its item (GRAB stores each value as one), other arrays stay
    arrays. Raises ``UnsafePickleError`` / ``PickleDataError``.
    """
    return _read_npz(Path(path), allow_objects=True)


def load_npz_arrays(
    path: str | Path, members: Collection[str] | None = None, max_member_bytes: int = MAX_MEMBER_BYTES
) -> dict[str, np.ndarray]:
    """Read the members of an ``.npz`` that must hold no object arrays (no pickle at all).

    ``members``: only these names (without ``.npy``; absent ones are left out), else all;
    ``max_member_bytes``: larger members raise ``PickleDataError`` before they are read.
    """
    return _read_npz(Path(path), allow_objects=False, members=members, max_member_bytes=max_member_bytes)


def load_npy(path: str | Path) -> np.ndarray:
    """One numeric ``.npy`` file, header and size checked, no pickle."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PickleDataError(path, "<file>", f"cannot be read ({exc})") from exc
    return _read_npy_bytes(data, path, "<array>", allow_objects=False)


def _read_npz(
    path: Path,
    allow_objects: bool,
    members: Collection[str] | None = None,
    max_member_bytes: int = MAX_MEMBER_BYTES,
) -> dict[str, Any]:
    try:
        archive = zipfile.ZipFile(path)
    except Exception as exc:  # zipfile raises many types on corrupt input (BadZipFile, OSError, ValueError, ...)
        raise PickleDataError(path, "<file>", f"is not a readable npz (zip) file ({exc})") from exc
    out: dict[str, Any] = {}
    with archive:
        for info in archive.infolist():
            if info.is_dir():
                continue
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if members is not None and name not in members:
                continue
            if info.file_size > max_member_bytes:
                raise PickleDataError(path, name, f"member of {info.file_size} bytes exceeds {max_member_bytes}")
            try:
                data = archive.read(info)
            except Exception as exc:  # CRC / zlib errors, "encrypted" flags (RuntimeError), bad offsets ...
                raise PickleDataError(path, name, f"cannot be extracted ({type(exc).__name__}: {exc})") from exc
            out[name] = _read_npy_bytes(data, path, name, allow_objects)
    return out


def _read_npy_bytes(data: bytes, path: Path, name: str, allow_objects: bool) -> Any:
    """One ``.npy`` member: header, then raw data or a restricted pickle."""
    stream = io.BytesIO(data)
    try:
        version = npy_format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = npy_format.read_array_header_1_0(stream, max_header_size=MAX_HEADER_BYTES)
        elif version == (2, 0):
            shape, fortran, dtype = npy_format.read_array_header_2_0(stream, max_header_size=MAX_HEADER_BYTES)
        else:
            raise ValueError(f"unsupported .npy format version {version}")
    except Exception as exc:  # numpy raises ValueError / SyntaxError / TypeError on a bad header
        raise PickleDataError(path, name, f"has no valid .npy header ({type(exc).__name__}: {exc})") from exc
    payload = data[stream.tell() :]
    if dtype.hasobject:
        if not allow_objects:
            raise PickleDataError(path, name, "is a pickled object array; this format allows numeric arrays only")
        array = safe_loads(payload, f"{path}:{name}")
        if not isinstance(array, np.ndarray) or array.shape != tuple(shape):
            raise PickleDataError(path, name, f"pickled payload is not the {shape} object array its header announces")
        return array.item() if array.ndim == 0 else array
    expected = math.prod(shape) * dtype.itemsize
    if len(payload) != expected:
        problem = f"holds {len(payload)} data bytes, its header ({shape}, {dtype}) needs {expected}"
        raise PickleDataError(path, name, problem)
    try:
        array = np.frombuffer(payload, dtype=dtype, count=math.prod(shape)).copy()
        return array.reshape(shape, order="F" if fortran else "C")
    except ValueError as exc:  # e.g. zero-size items
        raise PickleDataError(path, name, f"cannot be read as {shape} {dtype} ({exc})") from exc
