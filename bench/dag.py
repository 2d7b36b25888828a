"""Workflow scale: wall time of a dry run (``snakemake -n -q``) over a generated 10,000-sequence table.

The table comes from a synthetic config with ``sequences: N`` (config/synth/train.yaml's objects): the
workflow reads its plan, so no data file exists or is read while the DAG is built. Each sequence has
8 jobs (ingest, sensors, predict_hands, refine_hands, check_physics, compute_metrics, render_preview,
export), plus one clean_mesh per object, synth, report and all. ``--quick``: 1,000 sequences.
Reported: the wall time of ``snakemake -n -q`` (printing 80,000 job descriptions instead adds about
70 %), the jobs planned (a second dry run, ``--quiet rules``, prints their counts) and the time per job.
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


def _configs(folder: Path, n_sequences: int) -> Path:
    synth = yaml.safe_load((ROOT / "config" / "synth" / "train.yaml").read_text())
    synth["sequences"] = n_sequences
    (folder / "synth.yaml").write_text(yaml.safe_dump(synth))
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config.update(dataset="scale", source={"adapter": "synth", "config": str(folder / "synth.yaml")})
    config["transfer"] = {"pairs": []}
    (folder / "config.yaml").write_text(yaml.safe_dump(config))
    return folder / "config.yaml"


def run(quick: bool = False) -> dict:
    n_sequences = 1000 if quick else 10_000
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        config = _configs(folder, n_sequences)
        cmd = [
            sys.executable,
            "-m",
            "snakemake",
            "-n",
            "--snakefile",
            str(ROOT / "Snakefile"),
            "--directory",
            str(folder),
            "--configfile",
            str(config),
        ]
        start = time.perf_counter()
        subprocess.run([*cmd, "-q"], capture_output=True, text=True, check=True)
        seconds = time.perf_counter() - start
        out = subprocess.run([*cmd, "--quiet", "rules"], capture_output=True, text=True, check=True).stdout
        jobs = int(re.search(r"^total\s+(\d+)$", out, re.M).group(1))
    return {
        "sequences": n_sequences,
        "jobs": jobs,
        "dry_run_s": round(seconds, 2),
        "ms_per_job": round(1000 * seconds / jobs, 3),
    }
