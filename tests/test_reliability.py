"""The reliability suite's fast part (bench/reliability.py): fuzzed inputs of every reader, none unhandled.

A few dozen seeded inputs per format, and the inputs that were once unhandled, run in the benchmark's worker
process (a crash or a hang in a C library fails its input, not pytest). The workflow kill-and-resume part is slow.
"""

from __future__ import annotations

import pytest

from bench import reliability

PER_FORMAT = 40
MESH_INPUTS = 10
# Inputs that were unhandled once (python -m bench.reliability --reproduce FORMAT INDEX rebuilds one), kept as
# regression cases: (format, index) -> the bug fixed. They are drawn from the fixtures of tests/adapters/formats.py:
# when those change, the numbers may point at other inputs (still fuzzed inputs that must be handled).
FIXED_INPUTS = {
    ("generic_h5", 16): "libhdf5 looped forever reading a string attribute over a damaged global heap",
    ("generic_h5", 908): "generic shape values beyond float32 were accepted, write_sequence then failed",
    ("grab", 1202): "GRAB betas beyond float32 were accepted, write_sequence then failed",
    ("behave", 129): "np.asarray of ragged frame_times raised a bare ValueError",
    ("sequence", 284): "h5py OSError reading a damaged attribute in read_sequence_id",
    ("mesh", 11): "pymeshlab's OBJ reader corrupted its heap on a face naming vertex V + 1 (segfault)",
    ("mesh", 23): "a cut vertex line made trimesh read 2 coordinates per vertex: numpy reshape ValueError",
    ("mesh", 167): "pymeshlab's PLY reader segfaulted on a header cut right after 'element vertex'",
    ("sequence", 334): "h5py RuntimeError from the attribute-exists check on a damaged attribute",
}


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory) -> tuple[dict, dict]:
    """(results, descriptions) of the first inputs of every format and of the known-bug inputs, in one worker."""
    tasks = [(f, i) for f in reliability.FORMATS for i in range(MESH_INPUTS if f == "mesh" else PER_FORMAT)]
    tasks += [key for key in FIXED_INPUTS if key not in tasks]
    results, begun, _ = reliability.run_tasks(tasks, tmp_path_factory.mktemp("fuzz"))
    return results, begun


def _unhandled(fuzzed: tuple[dict, dict], fmt: str) -> list[str]:
    results, begun = fuzzed
    limit = MESH_INPUTS if fmt == "mesh" else PER_FORMAT
    rows = [(key, row) for key, row in sorted(results.items()) if key[0] == fmt and key[1] < limit]
    return [
        f"#{key[1]} {row['kind']}: {row['t']} at {row['where']}: {row['m'][:120]} | {begun.get(key)}"
        for key, row in rows
        if row["o"] == "unhandled"
    ]


@pytest.mark.parametrize("fmt", reliability.FORMATS)
def test_no_fuzzed_input_is_unhandled(fuzzed, fmt):
    results, _ = fuzzed
    limit = MESH_INPUTS if fmt == "mesh" else PER_FORMAT
    inputs = [row for key, row in results.items() if key[0] == fmt and key[1] < limit and row["o"] != "skipped"]
    assert len(inputs) >= 0.9 * limit  # the writers stored nearly all
    assert {row["o"] for row in inputs} >= {"clear"}  # the mutations reach the readers' checks
    assert _unhandled(fuzzed, fmt) == []


@pytest.mark.parametrize("key", FIXED_INPUTS, ids=[f"{k[0]}-{k[1]}" for k in FIXED_INPUTS])
def test_once_unhandled_input_is_handled(fuzzed, key):
    results, begun = fuzzed
    row = results[key]
    assert row["o"] != "unhandled", f"{row['kind']}: {row['t']} at {row['where']}: {row['m'][:200]} | {begun.get(key)}"


def test_inputs_are_reproducible(tmp_path):
    """Input i of a format is the same every time (its generator is seeded by its number)."""
    import numpy as np

    env = reliability.Env(tmp_path / "env", reliability._model_dir())
    for fmt in ("generic_npz", "grab", "sequence"):
        notes = []
        for run in range(2):
            folder = tmp_path / f"{fmt}_{run}"
            folder.mkdir()
            rng = np.random.default_rng([reliability.SEED, reliability.FORMATS.index(fmt), 5])
            notes.append(reliability.MAKERS[fmt](env, rng, folder).description)
        assert notes[0] == notes[1], fmt


# -- the workflow: killed and resumed runs (slow) ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def fault_runs(tmp_path_factory) -> dict:
    return reliability.faults(quick=True, work=tmp_path_factory.mktemp("faults"))


@pytest.mark.slow
def test_killed_runs_resume_to_the_same_files_and_leave_no_temporary_file(fault_runs):
    """SIGKILL a tiny workflow in two stages, resume with --rerun-incomplete: complete, nothing left behind."""
    assert fault_runs["faults_tried"] == len(reliability.QUICK_STAGES)
    for run in fault_runs["fault_runs"]:
        assert run["killed_while_running"] and not run["survivors"], run
        assert run["rc"] == 0 and run["unlock_rc"] == 0, run
        assert not run["missing"] and not run["extra"], run
        assert all(d["wall_clock_only"] for d in run["differing"].values()), run["differing"]
    assert fault_runs["leftover_tmp_files"] == 0, fault_runs["leftover_tmp_by_run"]
    disk = fault_runs["disk_full"]
    assert disk.get("all_failed_cleanly", True), disk  # "skipped" where no tmpfs can be mounted


@pytest.mark.slow
def test_killed_runs_resume_to_byte_identical_files(fault_runs):
    assert fault_runs["faults_identical_share"] == 1.0, [r["differing"] for r in fault_runs["fault_runs"]]
