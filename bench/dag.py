"""Workflow scale: wall time and peak memory of a dry run (``snakemake -n -q``) over a 10,000-sequence table.

The table is a GRAB-layout folder of N empty files over 50 objects and 10 subjects (the GRAB adapter lists
sequences from their names, so nothing is read while the DAG is built; a synth config would plan its
checkpoint only before it ran). Each per-sequence stage (convert, ingest, sensors, predict_hands,
refine_hands, check_physics, compute_metrics, render_preview, export) is one job per chunk of sequences
(config ``chunk``), plus one clean_mesh per object, failures, report, verify and all. ``--quick``: the
10,000-sequence run only; the full run also 1,000 and 30,000. Reported: ``dry_run_10k_s`` (the wall time of
``snakemake -n -q``; printing the job descriptions adds about as much again), its peak memory, the jobs
planned (a second dry run, ``--quiet rules``, prints their counts) and the time per job.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


OBJECTS = 50  # GRAB has 51 objects
SUBJECTS = 10


def _configs(folder: Path, n_sequences: int) -> Path:
    """A GRAB-layout dataset of ``n_sequences`` empty files (``s<k>/<object>_<action>_<n>.npz``: the GRAB adapter
    lists sequences from the names alone, nothing is read in a dry run) and its config (SMPL-X bodies)."""
    grab = folder / "grab"
    for k in range(n_sequences):
        subject, rest = k % SUBJECTS, k // SUBJECTS
        path = grab / f"s{subject + 1}" / f"object{rest % OBJECTS:02d}_pass_{rest // OBJECTS}.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    (folder / "smplx").mkdir()
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config.update(dataset="scale", source={"adapter": "grab", "root": str(grab)})
    config["body_model"] = {"name": "smplx", "smplx_dir": str(folder / "smplx")}
    config["transfer"] = {"pairs": []}
    (folder / "config.yaml").write_text(yaml.safe_dump(config))
    return folder / "config.yaml"


def dry_run(n_sequences: int) -> dict:
    """One ``snakemake -n -q`` over ``n_sequences``: wall seconds, jobs planned, the dry run's peak memory."""
    import resource

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        config = _configs(folder, n_sequences)
        cmd = [sys.executable, "-m", "snakemake", "-n", "--snakefile", str(ROOT / "Snakefile")]
        cmd += ["--directory", str(folder), "--configfile", str(config)]
        start = time.perf_counter()
        subprocess.run([*cmd, "-q"], capture_output=True, text=True, check=True)
        seconds = time.perf_counter() - start
        peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # the largest child so far: this one
        out = subprocess.run([*cmd, "--quiet", "rules"], capture_output=True, text=True, check=True).stdout
        jobs = int(re.search(r"^total\s+(\d+)$", out, re.M).group(1))
    return {"sequences": n_sequences, "jobs": jobs, "seconds": seconds, "peak_rss_mb": peak_kb / 1024}


def run(quick: bool = False) -> dict:
    """``--quick``: the 10,000-sequence dry run; full: also 1,000 and 30,000 sequences (how it scales)."""
    sizes = (10_000,) if quick else (1_000, 10_000, 30_000)
    runs = {n: dry_run(n) for n in sizes}
    big = runs[10_000]
    result = {
        "sequences": big["sequences"],
        "jobs": big["jobs"],
        "dry_run_10k_s": round(big["seconds"], 2),
        "dry_run_peak_rss_mb": round(big["peak_rss_mb"], 1),
        "ms_per_job": round(1000 * big["seconds"] / big["jobs"], 3),
    }
    for n, r in runs.items():
        if n != 10_000:
            result[f"dry_run_{n // 1000}k_s"] = round(r["seconds"], 2)
    return result
