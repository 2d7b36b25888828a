"""``grip report`` on a results folder written by ``grip metrics`` and ``grip check-physics`` on tiny sequences."""

from __future__ import annotations

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY)

# isort: split
import dataclasses
import json
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from grip.data.sequence import write_sequence
from grip.evaluate.report import PLOTS, read_failures
from tests.test_evaluate import palm_sequence, run_cli, scene, with_right_offset

__all__ = ["scene"]  # the fixture


def test_report_gathers_results_plots_them_and_lists_failures(scene, anny, tmp_path):
    results = tmp_path / "results" / "toy"
    seq = palm_sequence(anny, 60)
    sequences = {
        "gt": seq,
        "offset": with_right_offset(anny, seq, 0.4),
        "lonely": dataclasses.replace(seq, sequence_id="lonely"),
    }
    for name, sequence in sequences.items():
        path = write_sequence(sequence, tmp_path / f"{name}.h5")
        # the offset sequence is an upgrade of the ground truth's file: its input hands are measured beside it
        inputs = ["--input-hands", tmp_path / "gt.h5"] if name == "offset" else []
        run_cli("metrics", path, "--mesh", scene / "box.ply", "--out", results / "metrics" / f"{name}.json", *inputs)
        if name != "lonely":  # its physics output is missing: a failure the report must list
            run_cli(
                "check-physics",
                path,
                "--mesh",
                scene / "box.ply",
                "--out",
                results / "physics" / f"{name}.json",
                "--max-frames",
                "2",
                "--no-gravity-world",
                *inputs,
            )
    failures = tmp_path / "failed.json"
    failures.write_text(json.dumps({"broken_take": "object/mesh: mesh file x.ply does not exist"}))
    log = tmp_path / "sensors.log"
    log.write_text("sensors: 3 sequences\nFAIL  take7.h5: field 'body/pose': has 2 frames\ndone\n")
    curve = tmp_path / "cnet_curves.png"
    plt.imsave(curve, np.linspace(0, 1, 64).reshape(8, 8))
    out = tmp_path / "report"
    run_cli(
        "report", "--results", results, "--dataset", "toy", "--out", out, "--failures", failures, log, "--curves", curve
    )

    for name in ("summary.md", "summary.html", *PLOTS, "curve_cnet_curves.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    page = (out / "summary.html").read_text()
    images = re.findall(r"<img src='([^']+)'", page)
    assert sorted(images) == sorted([*PLOTS, "curve_cnet_curves.png"])
    assert len(re.findall("<figcaption>", page)) == len(images)  # every plot has its caption
    markdown = (out / "summary.md").read_text()
    for text in ("broken_take", "mesh file x.ply does not exist", "take7.h5", "lonely", "physics output missing"):
        assert text in markdown and text in page
    assert "| sequences | 3 |" in markdown and "| with physics | 2 |" in markdown
    # The report leads with the quality table: all sequences' generated hands, the one input-hand set beside.
    assert markdown.split("## ")[1].startswith("Quality without ground truth")
    rows = {tuple(cell.strip() for cell in line.split("|")[1:4]) for line in markdown.splitlines()}
    assert ("all", "generated", "3") in rows and ("all", "input", "1") in rows
    offset, gt_metrics = (json.loads((results / "metrics" / f"{n}.json").read_text()) for n in ("offset", "gt"))
    assert offset["input_hands"]["hands"]["right"] == {
        k: v for k, v in gt_metrics["hands"]["right"].items() if k in offset["input_hands"]["hands"]["right"]
    }
    physics = json.loads((results / "physics" / "offset.json").read_text())
    gt_physics = json.loads((results / "physics" / "gt.json").read_text())
    assert physics["input_hands"]["frames_checked"] == gt_physics["frames_checked"]
    assert physics["input_hands"]["failing_frames"] == gt_physics["failing_frames"]
    assert "Worst sequences" in markdown
    assert "| frames | 180 |" in markdown
    # Heatmap similarity of the pooled maps (two exact sequences, one with an offset finger): right hand correlated.
    pearson = re.search(r"\| Pearson, pooled maps \| ([0-9.]+) \|", markdown)
    assert pearson and 0.5 < float(pearson.group(1)) <= 1.0
    gt = np.load(results / "metrics" / "gt.npz")
    assert gt["heatmap"].shape == (2, len(anny.hands[1].surface_vertices))


def test_failure_files_json_mappings_and_logs(tmp_path):
    card = tmp_path / "card.json"
    card.write_text(json.dumps({"sequences": 4, "failed_sequences": {"s3": "grasp gate failed"}}))
    printed = tmp_path / "sensors.json"
    printed.write_text(json.dumps({"shards": [], "done": 2, "failed": {"a.h5": "not a readable HDF5 file"}}))
    log = tmp_path / "render.log"
    log.write_text("frame 1\ngrip render: error: no mesh\nTraceback (most recent call last):\n")
    clean = tmp_path / "ok.log"
    clean.write_text("all good\n")
    assert read_failures([card, printed, log, clean]) == {
        "s3": "grasp gate failed",
        "a.h5": "not a readable HDF5 file",
        "render": "grip render: error: no mesh",
        "render (2)": "Traceback (most recent call last):",
    }


def test_an_empty_results_folder_still_gives_every_declared_file(tmp_path):
    from grip.evaluate.report import write_report

    written = write_report(tmp_path / "nothing", "empty", tmp_path / "report")
    assert [p.name for p in written] == ["summary.md", "summary.html", *PLOTS]
    assert all(p.is_file() and p.stat().st_size > 0 for p in written)
    assert "| sequences | 0 |" in (tmp_path / "report" / "summary.md").read_text()
