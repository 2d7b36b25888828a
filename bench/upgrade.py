"""The real job: a dataset upgraded end to end by the workflow (ingest to report), timed per stage.

The dataset is the shipped demo (``data/demo``, generic format) re-identified: each demo sequence copied under
new ids (``<id>_r<k>``), so N sequences of the demo's objects, lengths and motion with no generation step. The
workflow runs on it with the default profile (``workflow/profiles/default``: 2 cores, keep going) in a fresh
work folder, the default config but for the dataset and ``bench`` overrides below.

Reported (last line JSON): ``frames_per_s`` (frames of the dataset over the run's wall time), ``wall_s``,
``seconds_per_stage`` (job seconds per stage, from the chunk jobs' benchmark files), ``job_startup_s`` (median
over chunk jobs of two or more sequences: the job's wall time not spent in its sequences' commands, plus the
first command's excess over the others' median: imports, body model, networks, the object's structures),
``peak_rss_mb`` (the largest job), ``jobs`` (Snakemake jobs run), and ``extrapolated_400k_frames_min`` (linear in
frames: check that per-sequence cost is flat by running two sizes). ``--quick``: 12 sequences of three demo
objects (4 per object, one chunk each) with at most 6 carried and 2 supported frames checked per sequence.
``GRIP_BENCH_UPGRADE_N``: the size of a full run (default 60, all six objects); ``GRIP_BENCH_KEEP``: a folder
(new or empty) to copy the work folder to (inputs, results, logs, benchmark files) for profiling a stage.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "data" / "demo"
QUICK_OBJECTS = ("random_001", "random_009", "toy_cylinder")
STAGES = (
    *("convert", "ingest", "sensors", "predict_hands", "refine_hands"),
    *("check_physics", "compute_metrics", "render_preview", "export"),
)


def write_dataset(folder: Path, n: int, objects: tuple[str, ...] | None = None) -> int:
    """``n`` re-identified demo sequences (round robin over the demo's, or those of ``objects``) in ``folder``;
    returns their frames."""
    sources = sorted(p for p in DEMO.glob("*.npz") if objects is None or p.stem.rsplit("_s", 1)[0] in objects)
    shutil.copytree(DEMO / "meshes", folder / "meshes")
    frames = 0
    for k in range(n):
        source = sources[k % len(sources)]
        shutil.copy(source, folder / f"{source.stem}_r{k // len(sources):03d}.npz")
        with np.load(source, allow_pickle=False) as data:
            frames += int(data["root_transl"].shape[0] * 30 / float(data["fps"]))
    return frames


def write_config(work: Path, data: Path, quick: bool) -> Path:
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config["dataset"] = "bench"
    config["source"] = config["source"] | {"adapter": "generic", "root": str(data)}
    config["transfer"] = {"pairs": []}
    if quick:
        config["physics"] |= {"max_frames": 6, "max_supported": 2}
    path = work / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def chunk_timings(work: Path) -> tuple[dict[str, float], list[float], float]:
    """(job seconds per stage, per-chunk-job start-up seconds, the largest job's peak RSS in MB)."""
    per_stage: dict[str, float] = {}
    startups: list[float] = []
    peak = 0.0
    for tsv in sorted((work / "benchmarks" / "chunks").glob("*/*/*.tsv")):
        stage = tsv.parts[-3]
        with open(tsv) as f:
            row = next(csv.DictReader(f, delimiter="\t"))
        wall = float(row["s"])
        per_stage[stage] = per_stage.get(stage, 0.0) + wall
        peak = max(peak, float(row["max_rss"]) if row["max_rss"] not in ("", "NA", "-") else 0.0)
        log = work / "logs" / "chunks" / stage / tsv.parts[-2] / f"{tsv.stem}.log"
        seconds = [float(m) for m in re.findall(r"^\[\d+/\d+\] .*? in ([\d.]+) s", log.read_text(), re.M)]
        if len(seconds) >= 2:
            startups.append(wall - sum(seconds) + seconds[0] - statistics.median(seconds[1:]))
    return per_stage, startups, peak


def run(quick: bool = False) -> dict:
    n = 12 if quick else int(os.environ.get("GRIP_BENCH_UPGRADE_N", "60"))
    with tempfile.TemporaryDirectory(prefix="grip_bench_upgrade_") as tmp:
        work = Path(tmp)
        data = work / "data"
        data.mkdir()
        frames = write_dataset(data, n, QUICK_OBJECTS if quick else None)
        config = write_config(work, data, quick)
        config_text = config.read_text()
        command = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "--directory", str(work)]
        command += ["--configfile", str(config), "--profile", str(ROOT / "workflow" / "profiles" / "default")]
        env = os.environ | {"PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
        start = time.perf_counter()
        out = subprocess.run(command, capture_output=True, text=True, env=env, cwd=work)
        wall = time.perf_counter() - start
        if out.returncode != 0:
            raise RuntimeError(f"the workflow failed (exit {out.returncode}):\n{out.stderr[-4000:]}")
        per_stage, startups, peak = chunk_timings(work)
        jobs = len(re.findall(r"^Finished jobid", out.stderr, re.M))
        verified = json.loads((work / "results" / "bench" / "report" / "upgraded.json").read_text())
        if os.environ.get("GRIP_BENCH_KEEP"):
            shutil.copytree(work, os.environ["GRIP_BENCH_KEEP"], symlinks=True, dirs_exist_ok=True)
    return {
        "sequences": n,
        "frames": frames,
        "wall_s": round(wall, 1),
        "frames_per_s": round(frames / wall, 2),
        "seconds_per_sequence": round(wall / n, 2),
        "seconds_per_stage": {stage: round(per_stage.get(stage, 0.0), 1) for stage in STAGES},
        "job_startup_s": round(statistics.median(startups), 2) if startups else None,
        "peak_rss_mb": round(peak, 1),
        "jobs": jobs,
        "failed": verified["failed"],
        "physics_max_frames": yaml.safe_load(config_text)["physics"]["max_frames"],
        "extrapolated_400k_frames_min": round(wall / frames * 400_000 / 60, 1),
    }
