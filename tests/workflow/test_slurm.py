"""Real Snakemake with the SLURM profile on a real single-node SLURM started on localhost.

Target: the sensors of one canonical sequence (rules clean_mesh -> ingest -> sensors), three SLURM
jobs that need no network weights. Skipped only when the SLURM/munge binaries are missing or the test
does not run as root (see tests/cluster/slurm.py).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cluster.slurm import LocalSlurm, squeue_jobs
from tests.workflow.run import ROOT, snakemake_env

PROFILE = ROOT / "workflow" / "profiles" / "slurm"
DATASET = "slurmtest"
RULES = ("clean_mesh", "ingest", "sensors")
TIMEOUT_S = 600
SUBMITTED = re.compile(r"has been submitted with SLURM jobid (\d+)")


def write_canonical_dataset(root: Path) -> tuple[str, str]:
    """One canonical sequence (the demo's reach to a box, 20 frames) and its box mesh; returns (sequence, object)."""
    import trimesh

    from grip.body import load_body_model
    from grip.data.sequence import write_sequence
    from grip.demo import BOX_HALF, make_demo_sequence
    from grip.files import sha256_file

    root.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=2 * BOX_HALF).export(root / "box.ply")
    seq, _, _ = make_demo_sequence(load_body_model("anny"), n_frames=20)
    seq.object_mesh = "box.ply"  # relative to the sequence file
    seq.object_mesh_sha256 = sha256_file(root / "box.ply", chars=16)
    write_sequence(seq, root / f"{seq.sequence_id}.h5")
    return seq.sequence_id, seq.object_id


def write_config(workdir: Path, data: Path) -> Path:
    path = workdir / "config.yaml"
    path.write_text(f"dataset: {DATASET}\nsource:\n  adapter: canonical\n  root: {data}\n")
    return path


def run_snakemake(workdir: Path, config: Path, target: str) -> subprocess.CompletedProcess:
    """snakemake --profile workflow/profiles/slurm under ``timeout -k``, the venv's bin first on PATH."""
    cmd = [
        "timeout",
        "-k",
        "10",
        str(TIMEOUT_S),
        sys.executable,
        "-m",
        "snakemake",
        "--profile",
        str(PROFILE),
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--directory",
        str(workdir),
        "--configfile",
        str(config),
        "--slurm-keep-successful-logs",
        target,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, env=snakemake_env(), timeout=TIMEOUT_S + 30, cwd=workdir)


def submitted_job_ids(output: str) -> list[str]:
    """The SLURM job ids Snakemake reported submitting."""
    return SUBMITTED.findall(output)


@pytest.mark.slow  # 200 s: a real single-node SLURM (the dry-run grouping tests stay in the default suite)
def test_workflow_runs_as_slurm_jobs_then_has_nothing_to_do(tmp_path):
    with LocalSlurm() as cluster:
        sequence, obj = write_canonical_dataset(tmp_path / "data")
        config = write_config(tmp_path, tmp_path / "data")
        target = f"results/{DATASET}/sensors/{sequence}"

        first = run_snakemake(tmp_path, config, target)
        log = first.stdout + first.stderr
        assert first.returncode == 0, f"{log[-6000:]}\n{cluster.logs()}"
        sensors = tmp_path / target
        assert sensors.is_dir() and any(sensors.iterdir()), target
        assert (tmp_path / f"results/{DATASET}/meshes/{obj}.ply").is_file()
        assert (tmp_path / f"results/{DATASET}/input/{sequence}.h5").is_file()

        ids = submitted_job_ids(log)
        assert len(ids) == len(RULES), log[-4000:]
        jobs = {job["id"]: job for job in squeue_jobs()}
        for job_id, rule in zip(ids, RULES, strict=True):  # one job at a time, in DAG order
            assert jobs[job_id]["state"] == "COMPLETED", jobs[job_id]
            assert jobs[job_id]["comment"].startswith(f"rule_{rule}_"), jobs[job_id]
            slurm_log = next((tmp_path / ".snakemake" / "slurm_logs" / f"rule_{rule}").rglob(f"{job_id}.log"))
            assert f"Finished jobid: 0 (Rule: {rule})" in slurm_log.read_text(), slurm_log

        second = run_snakemake(tmp_path, config, target)
        again = second.stdout + second.stderr
        assert second.returncode == 0, again[-4000:]
        assert "Nothing to be done" in again, again[-4000:]
        assert not submitted_job_ids(again)
        assert len(squeue_jobs()) == len(RULES)
