"""The synth checkpoint: what runs after `grip synth` is the sequences it really wrote, not its plan.

The generator is not run (minutes): the checkpoint's output folder is pre-populated the way `grip synth`
leaves it when a job finds no grasp (tests/workflow/synth_folder.py), newer than its config, so Snakemake
takes it as done; real Snakemake then plans and runs the stages after it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from grip.data.adapters.base import AdapterError
from grip.workflow.dataset import synth_failures, written_synth_entries
from tests.workflow.run import ROOT, job_stats, snakemake
from tests.workflow.synth_folder import write_synth_folder

DATASET = "st"
SYNTH = {"name": "st", "seed": 7, "sequences": 3, "subjects": 2, "objects": ["box_large", "duck", "random_001"]}
ERROR = "no grasp passed the gates in 6 attempts"


def write_config(work: Path, dataset: str, synth_config: Path) -> None:
    """work/config.yaml: the shipped config/config.yaml with a synth source (whatever the demo's adapter)."""
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config.update(dataset=dataset, source={"adapter": "synth", "config": str(synth_config)}, transfer={"pairs": []})
    (work / "config.yaml").write_text(yaml.safe_dump(config))


def test_written_entries_are_the_cards_ok_jobs_with_a_file_and_the_rest_are_synth_failures(tmp_path):
    folder = tmp_path / "results" / "d" / "synth"
    (folder / "sequences" / "train").mkdir(parents=True)
    (folder / "sequences" / "train" / "a.h5").write_bytes(b"")
    results = [
        {"sequence_id": "a", "object_id": "mug", "split": "train", "ok": True},
        {"sequence_id": "b", "object_id": "mug", "split": "train", "ok": False, "error": "no grasp"},
        {"sequence_id": "c", "object_id": "duck", "split": "test", "ok": True},  # ok in the card, but no file
    ]
    card = {"failed_sequences": {"b": "no grasp"}, "sequences_list": results}
    (folder / "card.json").write_text(json.dumps(card))
    entries = written_synth_entries(folder)
    assert [(e.sequence_id, e.object_id, e.split) for e in entries] == [("a", "mug", "train")]
    assert entries[0].source == f"{folder}/sequences/train/a.h5"
    failures = synth_failures("d", "results/d/synth", ["a", "b", "c"], root=tmp_path)
    log = str(tmp_path / "logs" / "synth" / "d.log")
    assert failures == {
        "b": {"stage": "synth", "log": log, "error": "no grasp"},
        "c": {"stage": "synth", "log": log, "error": "synth wrote no file for it"},
    }

    (folder / "card.json").unlink()  # synth did not finish: nothing written, every planned id failed with its log
    (tmp_path / "logs" / "synth").mkdir(parents=True)
    (tmp_path / "logs" / "synth" / "d.log").write_text("starting\nMemoryError: out of memory\nbye\n")
    assert written_synth_entries(folder) == []
    assert {s: f["error"] for s, f in synth_failures("d", "results/d/synth", ["a"], root=tmp_path).items()} == {
        "a": "MemoryError: out of memory"
    }

    results[0]["split"] = "../../elsewhere"  # a card cannot lead outside the folder
    (folder / "card.json").write_text(json.dumps(card))
    with pytest.raises(AdapterError):
        written_synth_entries(folder)


def test_before_synth_ran_a_dry_run_plans_the_checkpoint_only(tmp_path):
    write_config(tmp_path, DATASET, ROOT / "config" / "synth" / "demo.yaml")
    dry = snakemake(tmp_path, "--dry-run")
    text = dry.stdout + dry.stderr
    assert dry.returncode == 0, text[-3000:]
    assert job_stats(text) == {"synth": 1, "all": 1}  # the rest is planned from what synth writes
    assert "DAG of jobs will be updated after completion" in text


@pytest.fixture(scope="module")
def project(tmp_path_factory, anny):
    """A synth dataset of 3 planned sequences of 3 objects: one written, one synth failed (in its card, no
    file), one written but corrupt (its stages fail); the synth folder finished before the workflow runs.
    Returns the work folder and the three jobs."""
    from grip.synth.config import load_config, plan

    work = tmp_path_factory.mktemp("synth_checkpoint")
    (work / "synth.yaml").write_text(yaml.safe_dump(SYNTH))
    written, failed, corrupt = plan(load_config(work / "synth.yaml"))
    assert len({written.object_id, failed.object_id, corrupt.object_id}) == 3
    write_config(work, DATASET, work / "synth.yaml")
    synth = work / "results" / DATASET / "synth"
    write_synth_folder(synth, work / "synth.yaml", anny, failed={failed.sequence_id: ERROR})
    (synth / "sequences" / corrupt.split / f"{corrupt.sequence_id}.h5").write_bytes(b"\x89HDF\r\n\x1a\n truncated")
    return work, written, failed, corrupt


def test_the_plan_after_a_finished_synth_is_the_sequences_it_wrote(project):
    work, written, failed, corrupt = project
    dry = snakemake(work, "--dry-run", "--printshellcmds")
    text = dry.stdout + dry.stderr
    assert dry.returncode == 0, text[-3000:]
    planned = job_stats(text)
    assert "synth" not in planned, planned  # the pre-populated checkpoint output counts as done: not rerun
    for rule in (
        "ingest",
        "sensors",
        "predict_hands",
        "refine_hands",
        "check_physics",
        "compute_metrics",
        "render_preview",
        "export",
    ):
        assert planned[rule] == 2, (rule, planned)
    assert planned["clean_mesh"] == 2 and planned["report"] == 1, planned
    assert written.sequence_id in text and corrupt.sequence_id in text
    assert failed.sequence_id not in text and f"meshes/{failed.object_id}." not in text  # nowhere in the plan
    assert f"--failures results/{DATASET}/synth/card.json" in text  # the report lists synth's failures


@pytest.mark.slow
def test_the_written_sequences_run_and_failures_json_names_the_one_synth_did_not_write(project):
    work, written, failed, corrupt = project
    synth = work / "results" / DATASET / "synth"
    card_time = (synth / "card.json").stat().st_mtime_ns
    # the cheap stages for real (`--until ingest` plans nothing across a checkpoint: snakemake issue #2824)
    # (the input files are undeclared outputs of their chunk's ingest job: its manifest is the target)
    targets = [f"results/{DATASET}/chunks/ingest/{job.object_id}.0.json" for job in (written, corrupt)]
    run = snakemake(work, "--keep-going", *targets)
    assert run.returncode != 0  # the corrupt sequence's mesh cannot be cleaned
    results = work / "results" / DATASET
    assert sorted(p.name for p in (results / "input").iterdir()) == [f"{written.sequence_id}.h5"]
    assert sorted(p.name for p in (results / "meshes").glob("*.ply")) == [f"{written.object_id}.ply"]
    assert not (work / "logs" / "synth").exists() and (synth / "card.json").stat().st_mtime_ns == card_time
    failures = json.loads((results / "report" / "failures.json").read_text())
    assert failures[failed.sequence_id] == {"stage": "synth", "log": f"logs/synth/{DATASET}.log", "error": ERROR}
    assert failures[corrupt.sequence_id]["stage"] == "clean_mesh"
    assert failed.sequence_id in (results / "report" / "summary.html").read_text()
