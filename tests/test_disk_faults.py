"""A full disk fails a write cleanly: one ``OSError`` naming the file, no temporary file left, no crash.

libhdf5 writing to a full disk leaves handles it cannot release and h5py then crashes the process
(rc 139). The writers keep libhdf5 away from failing writes (``grip.files.atomic_hdf5`` builds small
files in memory, ``DroppingAfterError`` stands between libhdf5 and a large file). ``/dev/full`` gives a
failing write anywhere; the full-filesystem cases need a tmpfs mount (root here) and are skipped where
mounting is impossible.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from grip.files import DroppingAfterError

ROOT = Path(__file__).resolve().parents[1]


def test_dropping_after_error_lets_libhdf5_close_a_file_on_a_full_device() -> None:
    sink = DroppingAfterError("/dev/full")  # every write: ENOSPC
    with h5py.File(sink, "w") as f:
        for i in range(4):
            f.create_dataset(f"d{i}", data=np.random.default_rng(i).random((64, 64)), chunks=True, compression="gzip")
    sink.close()
    assert sink.error is not None and sink.error.errno == 28
    with pytest.raises(OSError, match=r"No space left on device: '/dev/full'"):
        sink.raise_error()


def test_dropping_after_error_writes_a_readable_file(tmp_path: Path) -> None:
    sink = DroppingAfterError(tmp_path / "a.h5")
    data = np.arange(5000.0).reshape(50, 100)
    with h5py.File(sink, "w") as f:
        f.create_dataset("d", data=data, chunks=True, compression="gzip")
        f.attrs["k"] = "v"
    sink.close()
    sink.raise_error()
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert np.array_equal(f["d"][()], data) and f.attrs["k"] == "v"


def _mounted(folder: Path, options: str):
    """``folder`` with a tmpfs mounted on it; skipped where this user cannot mount."""
    folder.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    return folder


@pytest.fixture
def full_disk(tmp_path: Path):
    """A 64 KiB tmpfs folder (a disk that fills at once); skipped where this user cannot mount."""
    yield _mounted(tmp_path / "tiny", "size=64k")
    subprocess.run(["umount", str(tmp_path / "tiny")], check=True)


@pytest.fixture
def read_only_disk(tmp_path: Path):
    """A read-only tmpfs folder; skipped where this user cannot mount (root ignores file modes: a mount it is)."""
    yield _mounted(tmp_path / "ro", "ro,size=64k")
    subprocess.run(["umount", str(tmp_path / "ro")], check=True)


WRITERS = {
    "sequence": """
        from tests.test_sequence import make_sequence
        from grip.data.sequence import write_sequence
        seq = make_sequence(n_frames=400)
        write_sequence(seq, OUT / "seq.h5")
    """,
    "shards": """
        import numpy as np
        from grip.data.shard_writer import ShardWriter
        rng = np.random.default_rng(0)
        with ShardWriter(OUT / "shards") as writer:
            writer.add("a", {"ambient": rng.random((400, 2, 1024)).astype(np.float32)})
    """,
}


def _write_into(folder: Path, writer: str) -> str:
    """Run ``WRITERS[writer]`` into ``folder`` in a child process; its last stderr line (it must raise)."""
    head = f"import sys\nsys.path.insert(0, {str(ROOT)!r})\nfrom pathlib import Path\nOUT = Path({str(folder)!r})\n"
    script = head + textwrap.dedent(WRITERS[writer])
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 1, (done.returncode, done.stderr[-2000:])  # a Python exception, not a signal
    assert "Can't decrement id ref count" not in done.stderr
    left = [p for p in folder.rglob("*") if p.is_file()]
    assert left == [], left
    return done.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_full_disk_is_one_error_and_leaves_nothing(full_disk: Path, writer: str) -> None:
    last = _write_into(full_disk, writer)
    assert last.startswith("OSError: [Errno 28] No space left on device: ") and str(full_disk) in last


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_read_only_folder_is_one_error_naming_the_target(read_only_disk: Path, writer: str) -> None:
    last = _write_into(read_only_disk, writer)
    assert last.startswith("OSError: [Errno 30] Read-only file system: ") and str(read_only_disk) in last
    assert ".tmp" not in last  # the file asked for, not the temporary name it is written under


def test_a_video_that_does_not_fit_is_an_error_and_leaves_nothing(full_disk: Path) -> None:
    """ffmpeg reports a failed trailer on stderr and exits; imageio does not check its status, so the writer
    checks the file itself (``mp4_problem``) instead of renaming a truncated MP4 into place."""
    from grip.render.scene import RenderError
    from grip.render.video import VideoWriter

    frames = np.random.default_rng(0).integers(0, 256, (30, 96, 128, 3), dtype=np.uint8)  # noise: no compression
    with pytest.raises((RenderError, OSError)) as caught, VideoWriter(full_disk / "a.mp4", (128, 96), 30.0) as writer:
        for frame in frames:
            writer.write(frame)
    assert "a.mp4" in str(caught.value)
    assert [p for p in full_disk.rglob("*") if p.is_file()] == []


def test_mp4_problem_tells_a_finished_video_from_a_cut_one(tmp_path: Path) -> None:
    from grip.render.video import VideoWriter, mp4_problem

    frames = np.random.default_rng(1).integers(0, 256, (5, 32, 32, 3), dtype=np.uint8)
    with VideoWriter(tmp_path / "a.mp4", (32, 32), 10.0) as writer:
        for frame in frames:
            writer.write(frame)
    data = (tmp_path / "a.mp4").read_bytes()
    assert mp4_problem(tmp_path / "a.mp4") is None
    for cut in (len(data) - 1, len(data) // 2, 8):
        (tmp_path / "cut.mp4").write_bytes(data[:cut])
        assert mp4_problem(tmp_path / "cut.mp4") is not None, cut


def test_a_video_into_a_read_only_folder_fails_at_once_naming_it(read_only_disk: Path) -> None:
    """Before any frame is rendered, one OSError naming the video (imageio's own error holds ffmpeg's whole log)."""
    from grip.render.video import VideoWriter

    with pytest.raises(OSError, match=r"\[Errno 30\] Read-only file system: '.*a\.mp4'") as caught:
        VideoWriter(read_only_disk / "a.mp4", (32, 32), 10.0)
    assert ".tmp" not in str(caught.value) and "\n" not in str(caught.value)
