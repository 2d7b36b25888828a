"""Real Snakemake on SMPL-X datasets in their own formats: GRAB, InterCap and BEHAVE FORMAT FIXTURES.

The files have each dataset's exact layout with synthetic values (``tests/adapters/formats.py``; the
datasets are licensed and absent); the body model is the project's SMPL-X FORMAT FIXTURE, handed to the
workflow only through ``body_model.smplx_dir`` (no ``GRIP_SMPLX_DIR``). Ids nest as in the real datasets
(``s1/mug_drink_1``, ``01/01/Seg_0``). Tiny random SMPL-X networks: what is tested is that every stage runs
on the dataset's ids and body model and that the export reads back with the dataset's adapter.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from grip.body import load_body_model
from grip.data.adapters import get_adapter
from grip.data.sequence import read_sequence
from tests.adapters.formats import (
    add_fullpose,
    grab_record,
    hand_basis,
    intercap_frames,
    smplx_with_random_hand_pca,
    write_grab_tree,
    write_intercap_segment,
)
from tests.adapters.test_behave import behave_content, write_behave
from tests.workflow.run import ROOT, job_stats, snakemake, snakemake_env
from tests.workflow.test_workflow import write_weights

pytestmark = pytest.mark.slow  # three real runs of the whole DAG: about 2 min each here

SUFFIX = {"grab": ".npz", "intercap": "", "behave": ".h5"}  # export/<id><suffix>: each format's own kind of file
FINAL = (("hands", ".h5"), ("physics", ".json"), ("metrics", ".json"), ("previews", ".mp4"), ("previews", ".png"))


@pytest.fixture(scope="module")
def models(smplx_dir, tmp_path_factory) -> Path:
    """SMPLX_{NEUTRAL,MALE,FEMALE}.npz: the format fixture, with a random hand PCA basis (the datasets' PCA
    hand poses need one), in a folder whose name has a space."""
    folder = tmp_path_factory.mktemp("smplx models")
    for gender in ("neutral", "male", "female"):
        smplx_with_random_hand_pca(Path(smplx_dir), folder, gender)
    return folder


def write_grab(root: Path, models: Path) -> list[str]:
    for k, (subject, obj) in enumerate((("s1", "mug"), ("s2", "mug"))):
        record = grab_record(n_frames=40, seed=k, obj=obj, sbj=subject)
        add_fullpose(record, *hand_basis(models))
        write_grab_tree(root, record, name=f"{obj}_drink_1", betas=np.zeros((1, 10)))
    return ["s1/mug_drink_1", "s2/mug_drink_1"]


def write_intercap(root: Path, models: Path) -> list[str]:
    frames, objects = intercap_frames(n_frames=12)
    write_intercap_segment(root, frames, objects, subject="01", number="01", segment=0)
    return ["01/01/Seg_0"]


def write_behave_dataset(root: Path, models: Path) -> list[str]:
    write_behave(root, behave_content(n_frames=12))
    return ["Date01_Sub02_boxsmall_hand"]


DATASETS = {
    "grab": (write_grab, "grab", {}),
    "intercap": (write_intercap, "intercap", {}),
    "behave": (write_behave_dataset, "hdf5", {"smplh_as_smplx": True}),
}


def write_config(
    work: Path, adapter: str, root: Path, models: Path, export: str, options: dict, shipped: bool = False
) -> None:
    """The tiny test config on the dataset; tiny random SMPL-X weights, or (``shipped``) the shipped Anny weights,
    which make the workflow retarget."""
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config |= yaml.safe_load((ROOT / ".test" / "config" / "config.yaml").read_text())
    body = load_body_model("smplx", model_dir=models, gender="neutral")
    config |= {
        "dataset": adapter,
        "source": {"adapter": adapter, "root": str(root), **({"options": options} if options else {})},
        "body_model": {"name": "smplx", "smplx_dir": str(models), "gender": "neutral"},
        "export": {"format": export},
        "arms": {"denoise": False},
    }
    if not shipped:
        config["weights"] = write_weights(work / "weights", body, seed=0)
    (work / "config.yaml").write_text(yaml.safe_dump(config))


@pytest.fixture(scope="module", params=sorted(DATASETS))
def upgraded(request, models, tmp_path_factory, monkeypatch_module):
    """One finished run per dataset format: (work folder, adapter, ids)."""
    adapter = request.param
    writer, export, options = DATASETS[adapter]
    work = tmp_path_factory.mktemp(f"{adapter}_run")
    root = work / "data"
    ids = writer(root, models)
    write_config(work, adapter, root, models, export, options)
    out = snakemake(work)
    assert out.returncode == 0, out.stderr[-4000:]
    return work, adapter, ids


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as patch:
        patch.delenv("GRIP_SMPLX_DIR", raising=False)  # the model folder reaches the rules from the config only
        yield patch


def test_every_stage_runs_on_the_datasets_ids_and_body_model(upgraded):
    work, adapter, ids = upgraded
    assert "GRIP_SMPLX_DIR" not in snakemake_env()
    results = work / "results" / adapter
    for sequence in ids:
        for stage, suffix in FINAL:
            assert (results / stage / f"{sequence}{suffix}").stat().st_size > 0, (stage, sequence)
        hands = read_sequence(results / "hands" / f"{sequence}.h5")
        assert hands.sequence_id == sequence and hands.body_model.startswith("smplx")
        assert json.loads((results / "metrics" / f"{sequence}.json").read_text())["sequence"] == sequence
    assert json.loads((results / "report" / "failures.json").read_text()) == {}
    summary = (results / "report" / "summary.html").read_text()
    assert all(f"previews/{sequence}.mp4" in summary for sequence in ids)


def test_the_export_reads_back_with_the_datasets_adapter(upgraded, models):
    """Each export, put where the dataset keeps its files (GRAB: next to the source as ``<name>_grip.npz``;
    InterCap: a ``Res_grip`` tree), reads back with the dataset's adapter, the upgraded fingers included."""
    work, adapter, ids = upgraded
    export_dir, root = work / "results" / adapter / "export", work / "data"
    for sequence in ids:
        hands = read_sequence(work / "results" / adapter / "hands" / f"{sequence}.h5")
        out = export_dir / f"{sequence}{SUFFIX[adapter]}"
        if adapter == "behave":  # no BEHAVE writer: canonical files
            back = read_sequence(out)
        elif adapter == "grab":
            placed = root / "grab" / f"{sequence}_grip.npz"
            shutil.copy(out, placed)
            back = get_adapter("grab", smplx_dir=models, input_hands="keep").read(placed)
        else:
            placed = root / "Res_grip" / sequence
            shutil.copytree(out, placed)
            back = get_adapter("intercap", smplx_dir=models, input_hands="keep").read(placed)
        assert back.n_frames == hands.n_frames
        np.testing.assert_allclose(back.pose[:, 24:54], hands.pose[:, 24:54], atol=1e-5)  # the upgraded fingers


@pytest.fixture(scope="module", params=["grab", "intercap"])
def retargeted(request, models, tmp_path_factory, monkeypatch_module):
    """A GRAB- or InterCap-format dataset upgraded with the shipped Anny weights: retarget_body and
    retarget_hands run. (work folder, adapter, ids, the dry run's jobs per stage)."""
    adapter = request.param
    writer, export, options = DATASETS[adapter]
    work = tmp_path_factory.mktemp(f"{adapter}_retarget")
    ids = writer(work / "data", models)
    write_config(work, adapter, work / "data", models, export, options, shipped=True)
    plan = snakemake(work, "--dry-run")
    assert plan.returncode == 0, plan.stderr[-3000:]
    out = snakemake(work)
    assert out.returncode == 0, out.stderr[-4000:]
    return work, adapter, ids, job_stats(plan.stdout + plan.stderr)


def test_the_shipped_anny_weights_upgrade_an_smplx_dataset_through_retargeting(retargeted, models):
    work, adapter, ids, planned = retargeted
    assert planned.get("retarget_body") == 1 and planned.get("retarget_hands") == 1, planned
    results = work / "results" / adapter
    assert json.loads((results / "report" / "failures.json").read_text()) == {}
    summary = (results / "report" / "summary.md").read_text()
    assert "## Retargeting" in summary and all(f"| {sequence} |" in summary for sequence in ids)
    for sequence in ids:
        assert read_sequence(results / "anny" / f"{sequence}.h5").body_model == "anny"
        hands = read_sequence(results / "hands" / f"{sequence}.h5")
        given = read_sequence(results / "input" / f"{sequence}.h5")
        assert hands.body_model == "smplx" and hands.gender == given.gender
        assert np.array_equal(hands.root_transl, given.root_transl)  # the dataset's own body, fingers new
        assert np.abs(hands.pose[:, 24:54] - given.pose[:, 24:54]).max() > 0.05
        report = json.loads((results / "retarget" / f"{sequence}.json").read_text())
        assert report["body_fit"]["wrist_position_max_mm"] < 5.0 and report["hand_map"]["fingertip_error_mm"]
        for stage, suffix in FINAL:
            assert (results / stage / f"{sequence}{suffix}").stat().st_size > 0, (stage, sequence)
        if adapter == "grab":
            placed = work / "data" / "grab" / f"{sequence}_grip.npz"
            shutil.copy(results / "export" / f"{sequence}.npz", placed)
        else:
            placed = work / "data" / "Res_grip" / sequence
            shutil.copytree(results / "export" / sequence, placed)
        back = get_adapter(adapter, smplx_dir=models, input_hands="keep").read(placed)
        np.testing.assert_allclose(back.pose[:, 24:54], hands.pose[:, 24:54], atol=1e-5)
