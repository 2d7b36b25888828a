"""The reliability suite's fast part (bench/reliability.py): fuzzed inputs of every reader, none unhandled.

A few dozen seeded inputs per format run in the benchmark's worker process (a crash or a hang in a C library
fails its input, not pytest). Formats with known unhandled inputs are ``xfail(strict=True)`` naming the bugs:
the test turns red once they are fixed, and then the mark goes. The workflow kill-and-resume part is slow.
"""

from __future__ import annotations

import pytest

from bench import reliability

# Slow for now: the strict xfails below name bugs still open (issue 21), and some depend on how libhdf5 and pymeshlab
# fail on a byte-flipped file; once those are fixed, the fast part goes back into the default suite.
pytestmark = pytest.mark.slow

PER_FORMAT = 40
MESH_INPUTS = 10
KNOWN = {  # format -> the unhandled inputs among its first PER_FORMAT today (bugs outside this suite)
    "generic_h5": "grip/data/adapters/generic.py:185 _hdf5_small_value (listed_fields): h5py attrs.get never "
    "returns on a byte-flipped HDF5 file (libhdf5 loops; input generic_h5 #16)",
}
# One input per known bug (python -m bench.reliability --reproduce FORMAT INDEX rebuilds it): (format, index) -> the
# bug. The inputs are drawn from the fixtures of tests/adapters/formats.py: when those change, find them again in
# the fuzz_unhandled_cases of python -m bench reliability. Mesh crashes in pymeshlab are not listed: they are not
# deterministic; test_clean_mesh_survives_a_face_index_one_past_the_last_vertex is.
BUG_INPUTS = {
    ("generic_h5", 16): "generic.py:185 listed_fields hangs in h5py attrs.get (libhdf5) on a byte-flipped file",
    ("generic_h5", 908): "generic.py sequence_from_fields: shape values beyond float32 accepted, write_sequence fails",
    ("grab", 1202): "grab.py _read_betas: betas beyond float32 accepted, write_sequence then fails",
    ("behave", 129): "behave.py:212 _check_frame_times: ValueError from np.asarray of ragged frame_times",
}


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory) -> tuple[dict, dict]:
    """(results, descriptions) of the first inputs of every format and of the known-bug inputs, in one worker."""
    tasks = [(f, i) for f in reliability.FORMATS for i in range(MESH_INPUTS if f == "mesh" else PER_FORMAT)]
    tasks += [key for key in BUG_INPUTS if key not in tasks]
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


@pytest.mark.parametrize(
    "fmt",
    [
        pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=KNOWN[f])) if f in KNOWN else f
        for f in reliability.FORMATS
    ],
)
def test_no_fuzzed_input_is_unhandled(fuzzed, fmt):
    results, _ = fuzzed
    limit = MESH_INPUTS if fmt == "mesh" else PER_FORMAT
    inputs = [row for key, row in results.items() if key[0] == fmt and key[1] < limit and row["o"] != "skipped"]
    assert len(inputs) >= 0.9 * limit  # the writers stored nearly all
    assert {row["o"] for row in inputs} >= {"clear"}  # the mutations reach the readers' checks
    assert _unhandled(fuzzed, fmt) == []


@pytest.mark.parametrize(
    "key",
    [
        pytest.param(k, marks=pytest.mark.xfail(strict=True, reason=bug), id=f"{k[0]}-{k[1]}")
        for k, bug in BUG_INPUTS.items()
    ],
)
def test_known_bug_input_is_handled(fuzzed, key):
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


@pytest.mark.xfail(
    strict=True,
    reason="grip/mesh/clean.py _load: pymeshlab's OBJ reader takes face index V + 1 of a V-vertex file, and the "
    "first filter on that mesh segfaults (exit -11); clean_mesh does not check the indices first",
)
def test_clean_mesh_survives_a_face_index_one_past_the_last_vertex(tmp_path):
    """A corrupt OBJ is a MeshError (or read without the bad face), never a crash of the process."""
    import subprocess
    import sys

    from tests.adapters.formats import BOX_FACES, BOX_VERTICES

    lines = [f"v {x} {y} {z}" for x, y, z in BOX_VERTICES] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in BOX_FACES]
    lines[-1] = f"f 2 8 {len(BOX_VERTICES) + 1}"
    (tmp_path / "box.obj").write_text("\n".join(lines) + "\n")
    code = (
        "import sys\nfrom grip.mesh import MeshError, clean_mesh\n"
        "try:\n    clean_mesh(sys.argv[1], sys.argv[2])\nexcept MeshError as exc:\n    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "box.obj"), str(tmp_path / "out.ply")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, f"exit status {out.returncode} (-11: a segfault)"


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
