"""The embedded demo config: its DAG plans every stage; lint and snakefmt; config validation; the real run (slow)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.workflow.run import ROOT, job_stats, shell_commands, snakemake
from tests.workflow.synth_folder import write_synth_folder

STAGES = (
    "synth",
    "clean_mesh",
    "ingest",
    "sensors",
    "predict_hands",
    "refine_hands",
    "check_physics",
    "compute_metrics",
    "render_preview",
    "export",
    "report",
)


def run_demo(workdir: Path, *args: str, configfile: Path = ROOT / "config" / "config.yaml", timeout: int = 900):
    """Snakemake on the shipped config (or ``configfile``) in ``workdir``."""
    return snakemake(workdir, *args, configfile=configfile, timeout=timeout)


@pytest.fixture(scope="module")
def demo_work(tmp_path_factory, request):
    """A work folder for the demo config. For a synth demo, its synth checkpoint has finished there (all six
    planned sequences written, without the generator: tests/workflow/synth_folder.py), so a dry run plans the
    stages after it (before synth it plans the checkpoint only: tests/workflow/test_synth_checkpoint.py)."""
    work = tmp_path_factory.mktemp("demo")
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    if config["source"]["adapter"] == "synth":
        synth_config = ROOT / config["source"]["config"]
        folder = work / "results" / config["dataset"] / "synth"
        write_synth_folder(folder, synth_config, request.getfixturevalue("anny"))
    return work


def test_the_demo_plans_every_stage_for_its_six_sequences(demo_work):
    out = run_demo(demo_work, "--dry-run")
    assert out.returncode == 0, out.stderr[-3000:]
    jobs = job_stats(out.stdout + out.stderr)
    assert "synth" not in jobs and jobs["report"] == 1 and jobs["clean_mesh"] == 6
    for rule in STAGES[2:-1]:
        assert jobs[rule] == 6, (rule, jobs)
    assert "denoise_arms" not in jobs  # the demo's arms are clean


def test_previews_are_planned_for_the_sample_and_the_named_sequences_only(demo_work, tmp_path):
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config["preview"] |= {"sample": 0, "sequences": ["duck_s01_00002"]}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    out = run_demo(demo_work, "--dry-run", configfile=tmp_path / "config.yaml")
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout + out.stderr
    assert job_stats(text)["render_preview"] == 1 and job_stats(text)["check_physics"] == 6
    assert "previews/duck_s01_00002.mp4" in text and "previews/box_large_s00_00000.mp4" not in text


def test_the_input_hands_physics_sample_reaches_every_physics_command_when_set(demo_work, tmp_path):
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    texts = {}
    for name, physics in (("default", {}), ("sampled", {"input_max_frames": 4, "input_max_supported": 1})):
        config["physics"] |= physics
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(config))
        out = run_demo(demo_work, "--dry-run", "--printshellcmds", configfile=tmp_path / f"{name}.yaml")
        assert out.returncode == 0, out.stderr[-3000:]
        texts[name] = [words for stage, words in shell_commands(out.stdout + out.stderr) if stage == "check_physics"]
    assert len(texts["default"]) == len(texts["sampled"]) == 6
    assert not any("--input-max-frames" in words or "--input-max-supported" in words for words in texts["default"])
    for words in texts["sampled"]:
        assert words[words.index("--input-max-frames") + 1] == "4"
        assert words[words.index("--input-max-supported") + 1] == "1"


def test_the_slurm_profile_submits_one_job_per_chunk_and_stage(demo_work):
    """No group jobs: each chunk job is one SLURM job, asking for its rule's runtime per sequence."""
    out = run_demo(demo_work, "--dry-run", "--profile", str(ROOT / "workflow" / "profiles" / "slurm"))
    assert out.returncode == 0, out.stderr[-3000:]
    text = out.stdout + out.stderr
    assert "Group job" not in text
    jobs = job_stats(text)
    for rule in STAGES[2:-1]:
        assert jobs[rule] == 6, (rule, jobs)  # six objects of one sequence each: six chunks
    physics = re.findall(r"rule check_physics_\w+:.*?resources: ([^\n]*)", text, re.S)
    assert len(physics) == 6 and all("runtime=30" in r for r in physics), physics


def test_lint_is_clean():
    out = subprocess.run(
        [sys.executable, "-m", "snakemake", "--lint", "--snakefile", str(ROOT / "Snakefile")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0 and "Congratulations" in out.stdout + out.stderr, out.stdout + out.stderr


def test_snakefmt_leaves_the_workflow_unchanged():
    """The workflow is formatted (snakefmt, pinned in envs/requirements.txt): Snakefile and workflow/."""
    snakefmt = Path(sys.executable).parent / "snakefmt"
    cmd = [str(snakefmt), "--check", "Snakefile", "workflow"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, (out.stdout + out.stderr)[-3000:]


def test_invalid_config_is_rejected(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("dataset: ../escape\n")
    out = run_demo(tmp_path, "--dry-run", configfile=bad, timeout=300)
    assert out.returncode != 0 and "dataset" in out.stdout + out.stderr


@pytest.mark.slow
def test_the_demo_runs_end_to_end_and_its_report_has_the_previews(tmp_path):
    first = run_demo(tmp_path, timeout=1800)
    assert first.returncode == 0, first.stderr[-4000:]
    results = tmp_path / "results" / "demo"
    assert len(list((results / "hands").glob("*.h5"))) == 6
    assert len(list((results / "previews").glob("*.mp4"))) == 6
    assert "Nothing to be done" in (lambda o: o.stdout + o.stderr)(run_demo(tmp_path, "--dry-run"))
    report = run_demo(tmp_path, "--report", str(tmp_path / "report.html"))
    assert report.returncode == 0, report.stderr[-2000:]
    html = (tmp_path / "report.html").read_text(errors="replace")
    for item in ("Previews", "Summary", "Meshes", ".mp4", "heatmaps.png"):
        assert item in html, item
