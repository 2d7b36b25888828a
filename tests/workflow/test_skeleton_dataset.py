"""Real Snakemake on skeleton mocap: joint positions in millimetres, y up, and one take as BVH (centimetres).

The joints are SMPL-H's 52 of a body the tests pose (the SMPL-X FORMAT FIXTURE); the workflow fits Anny to
them (the ``skeleton`` adapter, joint map ``smplh52``) and upgrades them with the shipped weights.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from grip.data.adapters.units import up_axis_rotation
from grip.data.joint_maps import load_joint_map
from grip.data.sequence import read_sequence
from grip.demo import make_demo_sequence
from grip.retarget.body import posed_joints, smplx_like
from grip.retarget.maps import SMPLX_JOINTS
from tests.adapters.formats import generic_fields, write_box_ply, write_generic
from tests.adapters.test_skeleton import SCENE
from tests.workflow.run import ROOT, snakemake

pytestmark = pytest.mark.slow  # one real run of the whole DAG: about 3 min here

ORDER = load_joint_map("smplh52").order


@pytest.fixture(scope="module")
def upgraded(smplx_body, anny, tmp_path_factory):
    work = tmp_path_factory.mktemp("skeleton_run")
    data = work / "data"
    seq = smplx_like(make_demo_sequence(anny, n_frames=30)[0], anny, smplx_body)
    joints = posed_joints(smplx_body, seq)[:, [SMPLX_JOINTS.index(n) for n in ORDER]]
    stored = np.einsum("ij,tkj->tki", up_axis_rotation("y").T, joints) * 1000.0  # mm, y up
    scene = {k: v for k, v in generic_fields(n_frames=30, optional=False).items() if k in SCENE}
    scene["object_transl"] = np.einsum("ij,tj->ti", up_axis_rotation("y").T, seq.object_transl) * 1000.0
    write_box_ply(data / "p1" / "box.ply")
    write_generic(data / "p1" / "take_1.npz", {**scene, "joints": stored, "joint_names": np.array(ORDER)})
    config = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    config |= yaml.safe_load((ROOT / ".test" / "config" / "config.yaml").read_text())
    config |= {
        "dataset": "skel",
        "source": {"adapter": "skeleton", "root": str(data), "units": "mm", "up_axis": "y"},
        "export": {"format": "hdf5"},
    }
    config["source"]["options"] = {"joint_map": "smplh52"}
    (work / "config.yaml").write_text(yaml.safe_dump(config))
    out = snakemake(work)
    assert out.returncode == 0, out.stderr[-4000:]
    return work


def test_a_skeleton_capture_is_fitted_and_upgraded_through_every_stage(upgraded):
    results = upgraded / "results" / "skel"
    assert json.loads((results / "report" / "failures.json").read_text()) == {}
    raw = read_sequence(results / "raw" / "p1" / "take_1.h5")
    assert raw.body_model == "anny" and raw.provenance["joint_map"] == "smplh52"
    errors = json.loads(raw.provenance["fit_joint_error_mm"])
    assert errors["left_wrist"] < 5.0 and errors["right_wrist"] < 5.0, errors
    for stage, suffix in (("hands", ".h5"), ("physics", ".json"), ("metrics", ".json"), ("export", ".h5")):
        assert (results / stage / "p1" / f"take_1{suffix}").stat().st_size > 0, stage
    metrics = json.loads((results / "metrics" / "p1" / "take_1.json").read_text())
    assert metrics["body_fit"]["joint_map"] == "smplh52" and metrics["body_fit"]["joint_error_mm"] == errors
    assert "## Body fit at ingestion" in (results / "report" / "summary.md").read_text()
