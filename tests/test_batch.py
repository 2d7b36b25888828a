"""grip batch (the workflow's chunk jobs) and the chunk plan: many real commands in one process, each failing alone."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.cli import main
from grip.data.sequence import write_sequence
from grip.demo import make_demo_sequence
from grip.files import is_failure_marker
from grip.workflow.batch import BatchJob, run_batch
from grip.workflow.chunks import plan_chunks


@pytest.fixture(scope="module")
def sequences(tmp_path_factory, anny) -> Path:
    """Two real canonical sequence files, a.h5 and b.h5."""
    folder = tmp_path_factory.mktemp("batch")
    for name in ("a", "b"):
        seq, _, _ = make_demo_sequence(anny, n_frames=12)
        seq.sequence_id = name
        write_sequence(seq, folder / f"{name}.h5")
    return folder


def export_job(folder: Path, out: Path, name: str, inputs: bool = True) -> BatchJob:
    source, target = folder / f"{name}.h5", out / "export" / f"{name}.h5"
    argv = ("export", str(source), "--format", "hdf5", "--out", str(target))
    return BatchJob(name, argv, out / "logs" / f"{name}.log", (target,), inputs=(source,) if inputs else ())


def test_a_failing_command_fails_alone_and_leaves_markers(sequences, tmp_path):
    jobs = [export_job(sequences, tmp_path, "a"), export_job(sequences, tmp_path, "gone", inputs=False)]
    jobs.append(export_job(sequences, tmp_path, "b"))
    result = run_batch(jobs, main, progress=False)
    assert result.failed == ["gone"]
    for name in ("a", "b"):
        out = tmp_path / "export" / f"{name}.h5"
        assert out.stat().st_size > 0 and not is_failure_marker(out)
    assert is_failure_marker(tmp_path / "export" / "gone.h5")
    log = (tmp_path / "logs" / "gone.log").read_text()
    assert "gone.h5" in log and "does not exist" in log  # the command's own error, in that sequence's log
    assert "grip export" in (tmp_path / "logs" / "a.log").read_text()


def test_a_rerun_replaces_what_an_earlier_run_left(tmp_path):
    """Snakemake removes declared outputs before a job; the chunk's undeclared per-sequence outputs go here
    (a shard folder that still holds the last run's shards is refused by grip sensors)."""
    folder, file = tmp_path / "shards", tmp_path / "out.json"
    folder.mkdir()
    (folder / "index.json").write_text("old")
    file.write_text("old")

    def command(argv: list[str]) -> int:
        if folder.exists():
            raise RuntimeError("the old folder is still there")
        folder.mkdir()
        (folder / "new.json").write_text("new")
        file.write_text("new")
        return 0

    result = run_batch([BatchJob("a", ("x",), tmp_path / "a.log", (file,), folders=(folder,))], command)
    assert result.failed == [] and sorted(p.name for p in folder.iterdir()) == ["new.json"]
    assert file.read_text() == "new"


def test_a_job_whose_input_is_a_failure_marker_does_not_run(sequences, tmp_path):
    marker = tmp_path / "in" / "a.h5"
    marker.parent.mkdir()
    marker.touch()
    job = export_job(tmp_path / "in", tmp_path, "a")
    result = run_batch([job], main, progress=False)
    assert result.results[0].skipped and result.failed == ["a"]
    assert is_failure_marker(tmp_path / "export" / "a.h5")
    assert "failure marker" in job.log.read_text()


def test_a_batch_job_writes_the_bytes_of_its_own_process(sequences, tmp_path):
    """The reference: the same command in a process of its own."""
    run_batch([export_job(sequences, tmp_path / "batch", "a"), export_job(sequences, tmp_path / "batch", "b")], main)
    alone = tmp_path / "alone" / "export" / "b.h5"  # the same depth: the file names its mesh relative to itself
    command = [sys.executable, "-m", "grip.cli", "export", str(sequences / "b.h5"), "--format", "hdf5"]
    subprocess.run([*command, "--out", str(alone)], check=True, capture_output=True)
    assert (tmp_path / "batch" / "export" / "b.h5").read_bytes() == alone.read_bytes()


def test_output_of_both_streams_and_file_descriptors_goes_to_the_log_and_an_exception_is_one_failure(tmp_path):
    def command(argv: list[str]) -> int:
        print("python stdout")
        os.write(1, b"fd 1 (C libraries)\n")
        os.write(2, b"fd 2\n")
        if argv[0] == "raise":
            raise RuntimeError("a bug in one sequence")
        (tmp_path / f"{argv[0]}.out").write_text("result")
        return 0

    jobs = [BatchJob(name, (name,), tmp_path / f"{name}.log", (tmp_path / f"{name}.out",)) for name in ("raise", "ok")]
    silent = BatchJob("silent", ("other",), tmp_path / "silent.log", (tmp_path / "silent.out",))  # writes other.out
    result = run_batch([*jobs, silent], command, progress=False)
    assert result.failed == ["raise", "silent"]
    text = (tmp_path / "raise.log").read_text()
    assert all(part in text for part in ("python stdout", "fd 1 (C libraries)", "fd 2", "RuntimeError: a bug"))
    assert result.results[0].error == "error: RuntimeError: a bug in one sequence"
    assert (tmp_path / "ok.out").read_text() == "result"
    assert "did not write" in (tmp_path / "silent.log").read_text() and is_failure_marker(tmp_path / "silent.out")


@pytest.mark.slow  # two fresh processes (18 s); the workflow tests run grip batch through Snakemake
def test_the_cli_reads_jobs_and_ends_with_a_json_summary(sequences, tmp_path):
    jobs = tmp_path / "jobs.txt"
    jobs.write_text("\n".join(export_job(sequences, tmp_path, n).to_json() for n in ("a", "b")) + "\n")
    out = subprocess.run(
        [sys.executable, "-m", "grip.cli", "batch", "--jobs-file", str(jobs)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["jobs"] == 2 and summary["ok"] == 2 and summary["failed"] == []
    bad = subprocess.run([sys.executable, "-m", "grip.cli", "batch", "{not json"], capture_output=True, text=True)
    assert bad.returncode == 2 and "not a JSON object" in bad.stderr


ids = st.text(alphabet="abcdefghij0123456789_/", min_size=1, max_size=8)


@settings(max_examples=60, deadline=None)
@given(
    table=st.dictionaries(ids, st.sampled_from(["mug", "duck", "box"]), min_size=1, max_size=60),
    size=st.integers(1, 12),
)
def test_chunks_partition_the_table_one_object_each(table, size):
    chunks = plan_chunks(table, size)
    members = [s for c in chunks for s in c.members]
    assert sorted(members) == sorted(table)  # every sequence exactly once
    assert all({table[s] for s in c.members} == {c.object_id} for c in chunks)
    assert len({c.index for c in chunks}) == len(chunks) and len({c.name for c in chunks}) == len(chunks)
    for object_id in set(table.values()):
        n = sum(1 for o in table.values() if o == object_id)
        assert len([c for c in chunks if c.object_id == object_id]) <= math.ceil(n / size)


@settings(max_examples=60, deadline=None)
@given(table=st.dictionaries(ids, st.sampled_from(["mug", "duck"]), min_size=1, max_size=40), new=ids)
def test_adding_a_sequence_changes_its_own_chunk_only(table, new):
    size = 8
    objects = dict(table)
    if new in objects:
        return
    n = sum(1 for o in table.values() if o == "mug")
    if math.ceil((n + 1) / size) != math.ceil(n / size):
        return  # the object's chunk count changes: its sequences are spread anew (stated in grip.workflow.chunks)
    before = {c.name: c.members for c in plan_chunks(objects, size)}
    after = {c.name: c.members for c in plan_chunks(objects | {new: "mug"}, size)}
    changed = [name for name in after if before.get(name) != after[name]]
    assert len(changed) == 1 and new in after[changed[0]]


def test_a_chunk_size_below_one_is_refused():
    with pytest.raises(ValueError, match="at least 1"):
        plan_chunks({"a": "mug"}, 0)


def test_the_manifest_names_every_job_and_holds_no_timings():
    """The chunk manifest is a workflow output: equal outcomes give equal bytes whatever the jobs took."""
    from grip.workflow.batch import BatchResult, JobResult

    def outcome(seconds: float) -> BatchResult:
        jobs = [JobResult("a", True, seconds), JobResult("b", False, 2 * seconds, "error: bad pose")]
        return BatchResult([*jobs, JobResult("c", False, 0.0, "an input is a failure marker", skipped=True)])

    fast, slow = outcome(0.1), outcome(7.3)
    assert fast.summary()["seconds"] != slow.summary()["seconds"]
    assert json.dumps(fast.manifest()) == json.dumps(slow.manifest())
    manifest = fast.manifest()
    assert manifest["failed"] == ["b", "c"] and manifest["not_run_after_an_earlier_failure"] == ["c"]
    assert [r["name"] for r in manifest["results"]] == ["a", "b", "c"]
    assert "seconds" not in json.dumps(manifest)


def test_a_rerun_removes_what_a_killed_writer_left(sequences, tmp_path):
    """A process killed mid-write leaves its hidden partial next to the output; the chunk's rerun removes it
    (Snakemake knows only the manifests) and writes the output, and other sequences' partials stay."""
    from grip.files import partial_path

    job = export_job(sequences, tmp_path, "a")
    left = partial_path(job.outputs[0])
    neighbour = partial_path(job.outputs[0].with_name("a.b.h5"))  # another sequence's, maybe being written
    for path in (left, neighbour):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"half a file")
    assert run_batch([job], main, progress=False).failed == []
    assert not left.exists() and neighbour.exists() and job.outputs[0].stat().st_size > 0
