"""Real Snakemake on a tiny canonical dataset: the whole DAG, incremental re-runs, failure isolation.

Two sequences of two objects (boxes of different sizes), tiny real networks (random weights:
what is tested is the DAG, not the hands), small previews. One run builds everything; the
scenarios then change one thing each and read which jobs Snakemake plans.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import trimesh
import yaml

from grip.data.sequence import write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.models import CNet, RNet, save_model
from grip.models.config import CNetConfig, InputSpec, RNetConfig
from grip.sensors import SensorConfig
from tests.workflow.run import ROOT, job_stats, snakemake, snakemake_command, snakemake_env

OUTPUTS = (
    *(("input", ".h5"), ("cnet", ".h5"), ("hands", ".h5"), ("physics", ".json"), ("metrics", ".json")),
    *(("previews", ".mp4"), ("previews", ".png"), ("export", ".h5")),
)
NESTED = "s2/b"  # the second sequence's id
PER_SEQUENCE = (
    *("ingest", "sensors", "predict_hands", "refine_hands", "check_physics", "compute_metrics", "render_preview"),
    "export",
)


def planned(workdir: Path, *targets: str) -> dict[str, int]:
    """rule -> number of jobs a dry run (of ``targets``, default: all) plans ({} when there is nothing to do)."""
    out = snakemake(workdir, "--dry-run", *targets)
    assert out.returncode == 0, out.stderr[-3000:]
    return job_stats(out.stdout + out.stderr)


def write_weights(folder: Path, body, seed: int) -> dict[str, str]:
    import torch

    torch.manual_seed(seed)
    spec = InputSpec.from_body(body, SensorConfig(hand_input="mean", n_future=10))
    cnet = CNet(CNetConfig(encoder_widths=(32,), latent=16, decoder_width=32, decoder_blocks=1), spec)
    rnet = RNet(RNetConfig(width=32, blocks=1), spec)
    folder.mkdir(parents=True, exist_ok=True)
    return {
        "cnet": str(save_model(cnet, folder / "cnet.safetensors")),
        "rnet": str(save_model(rnet, folder / "rnet.safetensors")),
    }


def write_sequence_file(data: Path, body, name: str, object_id: str, scale: float, n_frames: int = 24) -> None:
    """data/<name>.h5 (a name with '/' nests, as GRAB's ids do) and its box next to it."""
    seq, _, _ = make_demo_sequence(body, n_frames=n_frames)
    seq.sequence_id, seq.object_id = name, object_id
    path = data / f"{name}.h5"
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=2 * BOX_HALF * scale).export(path.parent / f"{object_id}.ply")
    seq.object_mesh = f"{object_id}.ply"
    write_sequence(seq, path)


def write_tiny_config(work: Path, data: Path, anny) -> None:
    """work/config.yaml: the tiny test config (.test/config/config.yaml over config/config.yaml, as Snakemake
    merges them) on the canonical files in ``data``, with tiny random weights."""
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config |= yaml.safe_load((ROOT / ".test" / "config" / "config.yaml").read_text())
    weights = write_weights(work / "weights", anny, seed=0)
    config |= {"dataset": "wt", "source": {"adapter": "canonical", "root": str(data)}, "weights": weights}
    (work / "config.yaml").write_text(yaml.safe_dump(config))


@pytest.fixture(scope="module")
def project(tmp_path_factory, anny):
    """A finished first run of the whole DAG."""
    work = tmp_path_factory.mktemp("workflow")
    data = work / "data"
    data.mkdir()
    write_sequence_file(data, anny, "a", "box_small", 1.0)
    write_sequence_file(data, anny, NESTED, "box_large", 1.2)  # an id with '/', as in GRAB and InterCap
    write_tiny_config(work, data, anny)
    first = snakemake(work)
    assert first.returncode == 0, first.stderr[-4000:]
    return work


def test_the_whole_dag_runs_and_a_second_run_has_nothing_to_do(project):
    results = project / "results" / "wt"
    for name in ("a", NESTED):
        for stage, suffix in OUTPUTS:
            assert (results / stage / f"{name}{suffix}").is_file(), (stage, name)
        assert (project / "logs" / "predict_hands" / "wt" / f"{name}.log").is_file()
    for name in ("summary.html", "summary.md", "metrics.png", "physics.png", "heatmaps.png"):
        assert (results / "report" / name).is_file(), name
    assert (project / "benchmarks" / "chunks" / "refine_hands" / "wt" / "box_small.0.tsv").is_file()
    assert json.loads((results / "report" / "failures.json").read_text()) == {}
    assert json.loads((results / "report" / "upgraded.json").read_text())["failed"] == 0
    assert f"previews/{NESTED}.mp4" in (results / "report" / "summary.html").read_text()
    assert planned(project) == {}


def test_new_cnet_weights_rerun_the_hands_and_what_follows_only(project, anny):
    """The plan after a model update (the weights are put back after it; the slow variant runs it)."""
    config = yaml.safe_load((project / "config.yaml").read_text())
    weights = Path(config["weights"]["cnet"])
    kept, stat = weights.read_bytes(), weights.stat()
    shutil.copy(write_weights(project / "weights_new", anny, seed=1)["cnet"], weights)
    try:
        jobs = planned(project)
    finally:  # the same bytes and times: nothing to rerun for the next tests
        weights.write_bytes(kept)
        os.utime(weights, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    for rule in ("predict_hands", "refine_hands", "check_physics", "compute_metrics", "render_preview", "export"):
        assert jobs.get(rule) == 2, jobs
    assert not {"ingest", "clean_mesh", "sensors"} & set(jobs), jobs


@pytest.mark.slow
def test_new_cnet_weights_rerun_then_nothing_is_left_to_do(project, anny):
    config = yaml.safe_load((project / "config.yaml").read_text())
    shutil.copy(write_weights(project / "weights_new", anny, seed=1)["cnet"], config["weights"]["cnet"])
    assert planned(project).get("predict_hands") == 2
    assert snakemake(project).returncode == 0
    assert planned(project) == {}


@pytest.mark.slow
def test_a_mesh_setting_reruns_that_object_and_its_sequences_only(project):
    config = yaml.safe_load((project / "config.yaml").read_text())
    config["meshes"]["objects"] = {"box_large": {"scale": 0.9}}
    (project / "config.yaml").write_text(yaml.safe_dump(config))
    jobs = planned(project)
    assert jobs.get("clean_mesh") == 1, jobs
    for rule in PER_SEQUENCE:
        assert jobs.get(rule) == 1, (rule, jobs)  # sequence b only
    assert snakemake(project).returncode == 0


@pytest.mark.slow
def test_adding_a_sequence_runs_only_its_chunk(project, anny):
    """c joins a's chunk (same object): that chunk reruns, in one process per stage; b's chunk does not."""
    write_sequence_file(project / "data", anny, "c", "box_small", 1.0, n_frames=20)
    jobs = planned(project)
    assert "clean_mesh" not in jobs  # its object is cleaned already
    for rule in PER_SEQUENCE:
        assert jobs.get(rule) == 1, (rule, jobs)
    assert jobs.get("report") == 1
    assert snakemake(project).returncode == 0
    chunk_log = (project / "logs" / "chunks" / "check_physics" / "wt" / "box_small.0.log").read_text()
    assert "] a: ok" in chunk_log and "] c: ok" in chunk_log and '"jobs": 2' in chunk_log
    assert (project / "logs" / "check_physics" / "wt" / "c.log").is_file()


def test_a_corrupt_input_fails_alone_and_the_report_lists_it(project):
    (project / "data" / "d.h5").write_bytes(b"\x89HDF\r\n\x1a\n but truncated")
    out = snakemake(project, "--keep-going")
    assert out.returncode != 0
    results = project / "results" / "wt"
    assert not (results / "hands" / "d.h5").exists()
    data = project / "data"
    names = [p.relative_to(data).with_suffix("").as_posix() for p in sorted(data.rglob("*.h5"))]  # a, s2/b (+ c)
    for name in (n for n in names if n != "d"):
        assert (results / "hands" / f"{name}.h5").is_file()
    failures = json.loads((results / "report" / "failures.json").read_text())
    assert list(failures) == ["d"] and failures["d"]["stage"] == "clean_mesh"
    assert "d.h5" in failures["d"]["error"]
    assert "d.h5" in (project / failures["d"]["log"]).read_text()
    assert "d" in (results / "report" / "summary.html").read_text()
    (project / "data" / "d.h5").unlink()


@pytest.mark.slow
def test_a_sequence_that_fails_in_its_chunk_fails_alone(project, anny):
    """e (NaN poses) shares a's chunk: it fails at ingest, a's results are still written and its chain goes on;
    failures.json names e's first failed stage, the run's exit status says it failed, the report lists e."""
    import h5py
    import numpy as np

    write_sequence_file(project / "data", anny, "e", "box_small", 1.0)
    with h5py.File(project / "data" / "e.h5", "r+") as f:
        f["body/root_transl"][3] = np.nan
    out = snakemake(project)
    assert out.returncode != 0
    results = project / "results" / "wt"
    assert (results / "hands" / "a.h5").stat().st_size > 0 and (results / "previews" / "a.mp4").stat().st_size > 0
    assert (results / "hands" / "e.h5").stat().st_size == 0  # a failure marker: no reader takes it for a result
    failures = json.loads((results / "report" / "failures.json").read_text())
    assert list(failures) == ["e"] and failures["e"]["stage"] == "ingest" and "non-finite" in failures["e"]["error"]
    assert "e" in (results / "report" / "summary.html").read_text()
    assert "1 of" in out.stderr and "e (ingest)" in out.stderr
    (project / "data" / "e.h5").unlink()
    assert snakemake(project).returncode == 0  # without e: its chunk reruns, nothing fails


@pytest.mark.slow
def test_a_killed_run_finished_with_rerun_incomplete_equals_an_uninterrupted_one(tmp_path_factory, anny):
    """SIGKILL the whole Snakemake process group mid-run, then --unlock and --rerun-incomplete: same outputs."""
    import signal
    import time

    import numpy as np

    from grip.data.sequence import read_sequence

    runs = {}
    for name in ("killed", "clean"):
        work = tmp_path_factory.mktemp(name)
        data = work / "data"
        data.mkdir()
        write_sequence_file(data, anny, "a", "box_small", 1.0)
        write_sequence_file(data, anny, "b", "box_large", 1.2)
        write_tiny_config(work, data, anny)
        runs[name] = work
    proc = subprocess.Popen(
        snakemake_command(runs["killed"]),
        env=snakemake_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    target = runs["killed"] / "results" / "wt" / "cnet" / "a.h5"
    deadline = time.time() + 600
    while not target.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (runs["killed"] / "results" / "wt" / "report" / "summary.html").exists()  # it really stopped early
    assert snakemake(runs["killed"], "--unlock").returncode == 0  # a killed Snakemake leaves its lock behind
    resumed = snakemake(runs["killed"], "--rerun-incomplete")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert snakemake(runs["clean"]).returncode == 0
    for seq in ("a", "b"):
        got = read_sequence(runs["killed"] / "results" / "wt" / "hands" / f"{seq}.h5")
        want = read_sequence(runs["clean"] / "results" / "wt" / "hands" / f"{seq}.h5")
        assert np.array_equal(got.pose, want.pose) and np.array_equal(got.object_transl, want.object_transl)
        metrics = [json.loads((w / "results" / "wt" / "metrics" / f"{seq}.json").read_text()) for w in runs.values()]
        for m in metrics:
            m.pop("seconds", None)
        assert json.dumps(metrics[0]["hands"], sort_keys=True) == json.dumps(metrics[1]["hands"], sort_keys=True)
