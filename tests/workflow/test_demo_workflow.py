"""Real Snakemake on the embedded config, in a scratch working directory."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _snakemake(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    cmd = [
        sys.executable,
        "-m",
        "snakemake",
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--directory",
        str(workdir),
        "--configfile",
        str(ROOT / "config" / "config.yaml"),
        "--cores",
        "1",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)


def test_demo_workflow_runs_then_has_nothing_to_do(tmp_path):
    first = _snakemake(tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    for name in ("summary.json", "demo.png", "sequence.h5"):
        assert (tmp_path / "results" / "demo" / "demo" / name).is_file()
    assert (tmp_path / "logs" / "demo" / "demo.log").is_file()
    assert (tmp_path / "benchmarks" / "demo" / "demo.tsv").is_file()
    for name in ("meshes/box.ply", "meshes/box.json", "sensors/index.json", "previews/demo_reach_box.mp4",
                 "previews/demo_reach_box.png"):  # fmt: skip
        assert (tmp_path / "results" / "demo" / name).is_file(), name
    second = _snakemake(tmp_path, "--dry-run")
    assert second.returncode == 0
    assert "Nothing to be done" in second.stdout + second.stderr
    report = _snakemake(tmp_path, "--report", str(tmp_path / "report.html"))
    assert report.returncode == 0, report.stderr[-2000:]
    html = (tmp_path / "report.html").read_text(errors="replace")
    for item in ("demo_reach_box.mp4", "demo_reach_box.png", "box.json", "demo.png", "Previews", "Meshes"):
        assert item in html, item


def test_lint_is_clean():
    out = subprocess.run(
        [sys.executable, "-m", "snakemake", "--lint", "--snakefile", str(ROOT / "Snakefile")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0 and "Congratulations" in out.stdout + out.stderr, out.stdout + out.stderr


def test_invalid_config_is_rejected(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("dataset: ../escape\n")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "--snakefile",
            str(ROOT / "Snakefile"),
            "--directory",
            str(tmp_path),
            "--configfile",
            str(bad),
            "--cores",
            "1",
            "--dry-run",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode != 0 and "dataset" in out.stdout + out.stderr
