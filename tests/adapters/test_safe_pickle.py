"""Restricted unpickling: malicious pickles are refused before anything runs; legit numpy data round-trips."""

from __future__ import annotations

import builtins
import collections
import io
import os
import pickle
import struct
import subprocess
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.data.safe_pickle import (
    PickleDataError,
    UnsafePickleError,
    load_npz_arrays,
    load_npz_objects,
    safe_load,
    safe_loads,
)
from tests.adapters.formats import grab_record, write_grab_npz


class _Reduce:
    """An object whose unpickling calls ``func(*args)``."""

    def __init__(self, func, *args) -> None:
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _marker_pickles(marker: Path, protocol: int) -> dict[str, bytes]:
    """Pickles that would create ``marker`` (or worse) if they ran."""
    code = f"open({str(marker)!r}, 'w').close()"
    objects = {
        "os.system": _Reduce(os.system, f"touch {marker}"),
        "builtins.eval": _Reduce(builtins.eval, code),
        "builtins.exec": _Reduce(builtins.exec, code),
        "builtins.open": _Reduce(builtins.open, str(marker), "w"),
        "subprocess.Popen": _Reduce(subprocess.Popen, ["touch", str(marker)]),
        "pathlib.Path.touch": _Reduce(Path.touch, marker),
        "nested in a dict": {"body": {"params": [np.zeros(3), _Reduce(os.system, f"touch {marker}")]}},
    }
    return {label: pickle.dumps(obj, protocol=protocol) for label, obj in objects.items()}


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_malicious_pickles_are_refused_and_never_run(tmp_path, protocol):
    marker = tmp_path / "pwned"
    for label, data in _marker_pickles(marker, protocol).items():
        with pytest.raises(UnsafePickleError) as err:
            safe_loads(data, "evil.pkl")
        assert "evil.pkl" in str(err.value), label
        assert err.value.global_name and err.value.global_name in str(err.value), label
        assert not marker.exists(), label


def test_refused_global_is_named():
    with pytest.raises(UnsafePickleError, match=r"posix\.system|nt\.system") as err:
        safe_loads(pickle.dumps(_Reduce(os.system, "true")), "x.pkl")
    assert err.value.source == "x.pkl"
    with pytest.raises(UnsafePickleError, match=r"builtins\.getattr"):
        safe_loads(pickle.dumps(_Reduce(getattr, "text", "upper")), "x.pkl")


def test_every_protocol_of_a_malicious_reduce_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        data = pickle.dumps(_Reduce(os.system, f"touch {marker}"), protocol=protocol)
        with pytest.raises(UnsafePickleError):
            safe_loads(data, "evil.pkl")
    assert not marker.exists()


def test_allowed_callables_cannot_be_abused():
    # _codecs.encode with another codec, _reconstruct of a huge or non-ndarray array
    codec = b"\x80\x02c_codecs\nencode\nX\x03\x00\x00\x00abcX\x06\x00\x00\x00rot_13\x86R."
    with pytest.raises(PickleDataError, match="latin-1"):
        safe_loads(codec, "codec.pkl")
    huge = b"\x80\x02cnumpy._core.multiarray\n_reconstruct\ncnumpy\nndarray\nJ\x00\x00\x00\x40\x85C\x01b\x87R."
    with pytest.raises(PickleDataError, match="empty array"):
        safe_loads(huge, "huge.pkl")
    with pytest.raises(PickleDataError, match="not callable"):  # ndarray((2**30,), object) would fill 8 GB
        safe_loads(b"\x80\x02cnumpy\nndarray\nJ\x00\x00\x00\x40\x85X\x01\x00\x00\x00O\x86R.", "nd.pkl")
    with pytest.raises(UnsafePickleError, match=r"numpy\.memmap"):
        safe_loads(b"\x80\x02cnumpy\nmemmap\n.", "memmap.pkl")
    with pytest.raises(PickleDataError, match="bytes"):
        safe_loads(b"\x80\x02c__builtin__\nbytes\nJ\x00\x00\x00\x40\x85R.", "bytes.pkl")  # bytes(2**30)
    with pytest.raises(UnsafePickleError, match="persistent"):
        safe_loads(b"\x80\x02X\x01\x00\x00\x00aQ.", "pid.pkl")


def test_huge_memo_index_allocates_nothing():
    data = b"\x80\x02]r" + struct.pack("<I", 0xFFFFFFF0) + b"."  # LONG_BINPUT 4e9: CPython's C memo would size to it
    tracemalloc.start()
    try:
        assert safe_loads(data, "memo.pkl") == []
        assert tracemalloc.get_traced_memory()[1] < 1 << 20
    finally:
        tracemalloc.stop()


def _dtype_pickle(flags: int) -> bytes:
    """``numpy.dtype('f8')`` with a BUILD state whose flags are ``flags`` (numpy writes 0)."""
    state = f"(K\x03X\x01\x00\x00\x00<NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK{chr(flags)}t".encode("latin-1")
    return b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00f8\x89\x88\x87R" + state + b"b."


def test_crafted_states_are_refused():
    assert safe_loads(_dtype_pickle(0), "dtype.pkl") == np.dtype("f8")
    with pytest.raises(PickleDataError, match="state numpy does not write"):
        safe_loads(_dtype_pickle(63), "dtype.pkl")  # flags claiming object pointers in float data
    head, _, tail = pickle.dumps(np.empty(0, dtype=object), protocol=2).rpartition(b"K\x00\x85")  # state shape
    big = head + b"J\x00\xca\x9a\x3b\x85" + tail
    with pytest.raises(PickleDataError, match="does not match shape"):
        safe_loads(big, "array.pkl")  # 1e9 objects announced, none carried
    with pytest.raises(UnsafePickleError, match="BUILD of a set"):
        safe_loads(b"\x80\x02c__builtin__\nset\n)R}b.", "build.pkl")


@pytest.mark.parametrize("data", [b"", b"\x80\x02", b"\x80\x02]q\x00(K\x01K\x02", b"not a pickle at all", b"\xff" * 40])
def test_corrupt_pickles_raise_a_data_error(data):
    with pytest.raises(PickleDataError, match=r"corrupt\.pkl"):
        safe_loads(data, "corrupt.pkl")


def _legit_values():
    return {
        "float64": np.linspace(-1, 1, 12).reshape(4, 3),
        "float32": np.arange(6, dtype=np.float32).reshape(2, 3),
        "int": np.arange(5, dtype=np.int64),
        "fortran": np.asfortranarray(np.arange(6.0).reshape(2, 3)),
        "bool": np.array([True, False]),
        "str": "tools/object_meshes/contact_meshes/mug.ply",
        "np_str": np.str_("male"),
        "scalar": np.float32(1.5),
        "int_scalar": np.int64(120),
        "nested": {"params": {"transl": np.zeros((3, 3)), "list": [1, 2.5, "x"], "tuple": (1, None)}},
        "ordered": collections.OrderedDict(a=np.ones(2)),
        "set": {1, 2},
        "bytes": b"\x00\x01",
        "complex": 1 + 2j,
        "empty": np.zeros((0, 3)),
        "object_array": np.array([np.zeros(2), "a"], dtype=object),
    }


def _assert_equal(a, b) -> None:
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        if a.dtype == object:
            for x, y in zip(a.ravel(), b.ravel(), strict=True):
                _assert_equal(x, y)
        else:
            assert np.array_equal(a, b)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for key in a:
            _assert_equal(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_equal(x, y)
    else:
        assert a == b


@pytest.mark.parametrize("protocol", range(2, pickle.HIGHEST_PROTOCOL + 1))
def test_legit_numpy_containers_round_trip(protocol):
    values = _legit_values()
    back = safe_loads(pickle.dumps(values, protocol=protocol), "ok.pkl")
    _assert_equal(values, back)
    with io.BytesIO(pickle.dumps(values, protocol=protocol)) as fh:
        _assert_equal(values, safe_load(fh, "ok.pkl"))


def test_grab_style_npz_round_trips(tmp_path):
    record = grab_record(n_frames=5)
    path = write_grab_npz(tmp_path / "s1" / "mug_drink_1.npz", record)
    back = load_npz_objects(path)
    _assert_equal(record, back)
    plain = load_npz_objects(write_grab_npz(tmp_path / "plain.npz", record, object_scalars=False))
    assert plain["gender"].item() == "male" and plain["framerate"].item() == 120.0
    _assert_equal(record["body"], plain["body"])


def test_malicious_npz_member_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    evil = np.empty((), dtype=object)
    evil[()] = {"params": _Reduce(os.system, f"touch {marker}")}
    np.savez(tmp_path / "evil.npz", body=evil, framerate=np.array(120.0))
    with pytest.raises(UnsafePickleError, match=r"evil\.npz:body"):
        load_npz_objects(tmp_path / "evil.npz")
    with pytest.raises(PickleDataError, match="numeric arrays only"):
        load_npz_arrays(tmp_path / "evil.npz")
    assert not marker.exists()


def test_numeric_npz_reads_without_pickle(tmp_path):
    arrays = {"a": np.arange(12.0).reshape(3, 4), "s": np.array("smplx"), "f": np.asfortranarray(np.eye(3)[:, :2])}
    np.savez_compressed(tmp_path / "n.npz", **arrays)
    back = load_npz_arrays(tmp_path / "n.npz")
    assert set(back) == set(arrays)
    for key in arrays:
        assert np.array_equal(back[key], arrays[key]) and back[key].dtype == arrays[key].dtype


def test_npz_header_that_lies_about_its_size(tmp_path):
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.zeros(4))
    data = buffer.getvalue().replace(b"(4,)", b"(8,)")  # header announces 8 floats, the data holds 4
    with zipfile.ZipFile(tmp_path / "lie.npz", "w") as z:
        z.writestr("a.npy", data)
    with pytest.raises(PickleDataError, match=r"lie\.npz: a: holds 32 data bytes"):
        load_npz_arrays(tmp_path / "lie.npz")


@pytest.mark.parametrize("cut", [0, 10, 100, -20])
def test_truncated_npz(tmp_path, cut):
    path = write_grab_npz(tmp_path / "t.npz", grab_record(n_frames=3))
    data = path.read_bytes()
    path.write_bytes(data[:cut])
    with pytest.raises(PickleDataError, match=r"t\.npz"):
        load_npz_objects(path)


@settings(max_examples=200, deadline=None)
@given(
    st.recursive(
        st.one_of(
            st.none(),
            st.booleans(),
            st.integers(-(2**70), 2**70),
            st.floats(allow_nan=False),
            st.text(max_size=8),
            st.binary(max_size=8),
            st.lists(st.floats(allow_nan=False), max_size=6).map(np.array),
        ),
        lambda children: st.one_of(
            st.lists(children, max_size=4),
            st.dictionaries(st.text(max_size=4), children, max_size=4),
            st.tuples(children, children),
        ),
        max_leaves=12,
    ),
    st.integers(0, pickle.HIGHEST_PROTOCOL),
)
def test_safe_loads_matches_pickle_on_plain_data(value, protocol):
    data = pickle.dumps(value, protocol=protocol)
    _assert_equal(pickle.loads(data), safe_loads(data, "hyp.pkl"))
