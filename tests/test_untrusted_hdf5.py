"""HDF5 files from strangers read nothing outside themselves: external links, virtual datasets and external
raw storage are refused by every reader, naming the file and the object; soft links inside the file pass."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from grip.data.adapters import AdapterError, GenericAdapter
from grip.data.adapters.mogaze import _read_dataset
from grip.data.sequence import SequenceFormatError, read_sequence, write_sequence
from grip.data.shard_reader import open_hdf5
from grip.data.untrusted_hdf5 import open_untrusted
from tests.adapters.formats import generic_fields, write_box_ply, write_generic
from tests.test_sequence import make_sequence

SECRET = b"secret bytes outside the dataset\n"


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder outside the dataset: an HDF5 file with a dataset and a plain file of secret bytes."""
    folder = tmp_path / "outside"
    folder.mkdir()
    with h5py.File(folder / "other.h5", "w") as f:
        f["x"] = np.arange(6.0)
    (folder / "secret.txt").write_bytes(SECRET)
    return folder


def _replace(group: h5py.Group, name: str, kind: str, outside: Path) -> None:
    """Replace ``group[name]`` by a dataset or link of ``kind`` that reads from ``outside``."""
    shape = group[name].shape if name in group else (6,)
    if name in group:
        del group[name]
    if kind == "external_link":
        group[name] = h5py.ExternalLink(str(outside / "other.h5"), "x")
    elif kind == "virtual":
        layout = h5py.VirtualLayout(shape=(6,), dtype="f8")
        layout[:] = h5py.VirtualSource(str(outside / "other.h5"), "x", shape=(6,))
        group.create_virtual_dataset(name, layout)
    else:
        n = int(np.prod(shape))
        group.create_dataset(name, shape=(n,), dtype="u1", external=[(str(outside / "secret.txt"), 0, n)])


KINDS = ["external_link", "virtual", "external_storage"]


@pytest.mark.parametrize("kind", KINDS)
def test_a_canonical_sequence_that_reads_another_file_is_refused(tmp_path, outside, kind):
    path = write_sequence(make_sequence(), tmp_path / "seq.h5")
    with h5py.File(path, "a") as f:
        _replace(f["body"], "shape", kind, outside)
    with pytest.raises(SequenceFormatError) as caught:
        read_sequence(path)
    assert caught.value.path == str(path) and caught.value.field == "body/shape"
    assert "may not read other files" in str(caught.value)


@pytest.mark.parametrize("kind", KINDS)
def test_a_generic_file_that_reads_another_file_is_refused(tmp_path, outside, kind):
    write_box_ply(tmp_path / "box.ply")
    path = write_generic(tmp_path / "seq.h5", generic_fields(n_frames=8))
    with h5py.File(path, "a") as f:
        _replace(f, "shape", kind, outside)
    with pytest.raises(AdapterError) as caught:
        GenericAdapter().read(path)
    assert caught.value.field == "shape" and str(path) in str(caught.value)


def test_an_external_link_to_a_file_that_is_not_hdf5_names_file_and_field(tmp_path, outside):
    path = write_sequence(make_sequence(), tmp_path / "seq.h5")
    with h5py.File(path, "a") as f:
        del f["object/transl"]
        f["object/transl"] = h5py.ExternalLink(str(outside / "secret.txt"), "x")
    with pytest.raises(SequenceFormatError, match=r"seq\.h5: field 'object/transl': is an external link"):
        read_sequence(path)


@pytest.mark.parametrize("kind", KINDS)
def test_mogaze_and_shard_readers_refuse_outside_data(tmp_path, outside, kind):
    path = tmp_path / "human.hdf5"
    with h5py.File(path, "w") as f:
        f["data"] = np.zeros((4, 3))
        _replace(f, "data", kind, outside)
    with pytest.raises(AdapterError, match="may not read other files"):
        _read_dataset(path, "data")
    shard = tmp_path / "shard-00000.h5"
    with h5py.File(shard, "w") as f:
        f.attrs.update({"schema": "grip.shard", "schema_version": 1, "complete": True})
        f.create_group("sequences").create_group("a")["ambient"] = np.zeros(6)
        _replace(f["sequences/a"], "ambient", kind, outside)
    with pytest.raises(ValueError, match=r"sequences/a/ambient.*may not read other files"):
        open_hdf5(shard)


def test_soft_links_inside_the_file_and_plain_files_pass(tmp_path):
    path = write_sequence(make_sequence(), tmp_path / "seq.h5")
    with h5py.File(path, "a") as f:
        f["alias"] = h5py.SoftLink("/body/shape")
        f["dangling"] = h5py.SoftLink("/nowhere")
    assert read_sequence(path).n_frames == 12
    with open_untrusted(path, SequenceFormatError) as f:
        assert np.array_equal(f["alias"][()], f["body/shape"][()])


def test_not_hdf5_is_one_error(tmp_path):
    path = tmp_path / "x.h5"
    path.write_bytes(b"not an hdf5 file")
    with pytest.raises(SequenceFormatError, match=r"x\.h5: field '<file>': is not a readable HDF5 file"):
        open_untrusted(path, SequenceFormatError)


def _strings_file(path: Path) -> Path:
    """An HDF5 file with string attributes and a long string dataset: two global heap collections."""
    with h5py.File(path, "w") as f:
        f.attrs["body_model"] = "anny"
        f.attrs["gender"] = "neutral"
        f.create_dataset("names", data=["x" * 5000, "y"], dtype=h5py.string_dtype())
    return path


def _collections(raw: bytes) -> list[int]:
    starts, at = [], raw.find(b"GCOL")
    while at >= 0:
        starts.append(at)
        at = raw.find(b"GCOL", at + 1)
    return starts


def test_valid_global_heaps_pass_and_read_back(tmp_path):
    path = _strings_file(tmp_path / "ok.h5")
    assert len(_collections(path.read_bytes())) == 2
    with open_untrusted(path, AdapterError) as f:
        assert f.attrs["gender"] == "neutral" and f["names"][0].decode() == "x" * 5000


def _free_space_entry(raw: bytes, start: int) -> int:
    """Byte offset of the free-space entry (index 0) of the collection at ``start`` (the spec's walk)."""
    at = start + 16
    while int.from_bytes(raw[at : at + 2], "little") != 0:
        at += 16 + (int.from_bytes(raw[at + 8 : at + 16], "little") + 7) // 8 * 8
    return at


@pytest.mark.parametrize("damage", ["zero_free_space", "object_past_the_end", "collection_past_the_file"])
def test_a_damaged_global_heap_is_refused_before_libhdf5_reads_it(tmp_path, damage):
    """A zero-size free-space entry makes libhdf5 2.0 loop forever on the first string read: the file is
    refused at open, naming it, instead of hanging the reader."""
    path = _strings_file(tmp_path / "bad.h5")
    raw = bytearray(path.read_bytes())
    start = _collections(bytes(raw))[0]
    free = _free_space_entry(bytes(raw), start)
    if damage == "zero_free_space":
        raw[free + 8 : free + 16] = (0).to_bytes(8, "little")
    elif damage == "object_past_the_end":
        raw[start + 16 + 8 : start + 16 + 16] = (1 << 20).to_bytes(8, "little")  # the first object's size
    else:
        raw[start + 8 : start + 16] = (len(raw) * 2).to_bytes(8, "little")
    path.write_bytes(bytes(raw))
    with pytest.raises(AdapterError) as caught:
        open_untrusted(path, AdapterError).close()
    assert caught.value.path == str(path) and "global heap collection" in str(caught.value)
