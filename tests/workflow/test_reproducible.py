"""The same inputs give the same bytes: in another folder, and after a run killed with SIGKILL and resumed.

Result files hold no wall-clock values and no checkout folder (``grip.files``: ``portable_path``, the
clock-free ``write_npz``, sequence and shard files without ``created_utc``), so every file under
``results/`` must be byte-identical between runs of the same inputs. Slow (three tiny workflow runs).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.workflow.run import snakemake, snakemake_command, snakemake_env
from tests.workflow.test_workflow import write_sequence_file, write_tiny_config

pytestmark = pytest.mark.slow


def result_bytes(work: Path) -> dict[str, bytes]:
    """Relative path -> bytes of every file under ``work/results``."""
    results = work / "results"
    return {p.relative_to(results).as_posix(): p.read_bytes() for p in sorted(results.rglob("*")) if p.is_file()}


def assert_same_results(a: Path, b: Path) -> None:
    first, second = result_bytes(a), result_bytes(b)
    assert sorted(first) == sorted(second)
    different = [name for name in first if first[name] != second[name]]
    assert different == [], f"{len(different)} of {len(first)} files differ: {different}"


@pytest.fixture(scope="module")
def reference(tmp_path_factory, anny) -> Path:
    """An uninterrupted run of one sequence (data and tiny weights outside the work folder)."""
    inputs = tmp_path_factory.mktemp("inputs")
    data = inputs / "data"
    data.mkdir()
    write_sequence_file(data, anny, "a", "box_small", 1.0)
    write_tiny_config(inputs, data, anny)
    work = tmp_path_factory.mktemp("reference")
    shutil.copy(inputs / "config.yaml", work / "config.yaml")
    done = snakemake(work)
    assert done.returncode == 0, done.stderr[-4000:]
    return work


def test_another_folder_gives_the_same_bytes(reference, tmp_path):
    other = tmp_path / "elsewhere" / "work"
    other.mkdir(parents=True)
    shutil.copy(reference / "config.yaml", other / "config.yaml")
    done = snakemake(other)
    assert done.returncode == 0, done.stderr[-4000:]
    assert_same_results(reference, other)


@pytest.mark.parametrize("rule", ["sensors", "check_physics"])
def test_a_killed_run_resumed_gives_the_same_bytes(reference, tmp_path, rule):
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(reference / "config.yaml", work / "config.yaml")
    run = subprocess.Popen(
        snakemake_command(work),
        env=snakemake_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches the jobs too
    )
    started = work / "logs" / rule
    deadline = time.monotonic() + 600
    while not (started.exists() and any(started.rglob("*.log"))):
        assert run.poll() is None, f"the run ended before a {rule} job started"
        assert time.monotonic() < deadline, f"no {rule} job started in 600 s"
        time.sleep(0.2)
    time.sleep(1.0)  # into the job's work
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    assert snakemake(work, "--unlock").returncode == 0
    resumed = snakemake(work, "--rerun-incomplete")
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    assert_same_results(reference, work)
