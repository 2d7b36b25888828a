"""The workflow's one-stage commands chained, anet -> sensors -> cnet -> rnet (``grip.inference.stages``, what
``grip predict-stage`` runs), against ``Pipeline.predict_sequence`` on a REAL demo sequence.

Each stage file goes through a sequence file (float32 axis-angles) before the next stage reads it, and the
one-shot pipeline keeps its values in memory, so the comparison is exact where both paths run the same
operations on the same values, and bounded where a file sits between them:

* ANet's arms: exact (the stage runs ``Pipeline.denoise``; the file holds their float32 axis-angles).
* CNet's hands: exact against the pipeline run on the ANet stage's file (the same sensors: the shards here
  are stored in float32, and ``sequence_features`` computes both); against the pipeline run on the
  input, as close as the float32 rounding of the denoised arms in that file.
* RNet's hands: exact against the ``Pipeline``'s own stages run on the CNet stage's file; against the
  one-shot run only bounded: the stage reads CNet's hands back from the file as orthonormal rotations
  (Gram-Schmidt applied, float32 axis-angles) where the pipeline passes CNet's raw 6D, whose columns are
  not unit vectors (so RNet's input differs by more than rounding: ~0.04 rad at the output with these
  random weights), and its body 6D from rotation matrices where the pipeline converts the axis-angles.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

from grip.body import load_body_model
from grip.data.sequence import read_sequence, write_sequence
from grip.data.shards import ShardConfig
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.rotations import geodesic_angle, matrix_to_6d, matrix_to_axis_angle, sixd_to_matrix
from grip.inference import Pipeline
from grip.inference.projection import ProjectionConfig
from grip.inference.stages import run_anet, run_cnet, run_rnet
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh
from grip.models import save_model
from grip.sensors.precompute import precompute_shards
from tests.test_inference import N_FRAMES, SENSOR, networks


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """The demo sequence, its box, small random-weight networks saved as model files, and the three stage
    files: a.h5 (ANet's arms), c.h5 (CNet's hands, from a.h5's float32 shards) and r.h5 (RNet's, from c.h5)."""
    root = tmp_path_factory.mktemp("stage_chain")
    body = load_body_model("anny", dtype=torch.float32)  # what the stages load for these model files
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRIP_CACHE_DIR", str(root / "cache"))
        trimesh.creation.box(extents=2 * BOX_HALF).export(root / "box_raw.ply")
        mesh = root / "box.ply"
        clean_mesh(root / "box_raw.ply", mesh)
        seq, _, _ = make_demo_sequence(body, n_frames=N_FRAMES)
        seq.object_mesh = "box.ply"
        source = write_sequence(seq, root / "demo.h5")
        models = networks(body, anet=True)
        files = {kind: save_model(model, root / f"{kind}.safetensors") for kind, model in models.items()}
        stage_a = run_anet(source, mesh, files["anet"], root / "a.h5")
        float32 = ShardConfig(half_precision=())  # the sensors as the pipeline has them in memory
        report = precompute_shards([stage_a], root / "shards", SENSOR, shard_config=float32, body=body, progress=False)
        assert report.done == [seq.sequence_id]
        stage_c = run_cnet(stage_a, root / "shards", files["cnet"], root / "c.h5")
        stage_r = run_rnet(stage_c, mesh, files["rnet"], root / "r.h5")
        stage_p = run_rnet(stage_c, mesh, files["rnet"], root / "p.h5", projection=ProjectionConfig())
        stage_cm = run_cnet(stage_a, root / "shards", files["cnet"], root / "cm.h5", mirror="left")
        stage_rm = run_rnet(stage_cm, mesh, files["rnet"], root / "rm.h5", mirror="left")
        distance = distance_for_mesh(mesh)
    return {
        "body": body,
        "models": models,
        "distance": distance,
        "input": read_sequence(source),
        "a": read_sequence(stage_a),
        "c": read_sequence(stage_c),
        "r": read_sequence(stage_r),
        "p": read_sequence(stage_p),
        "cm": read_sequence(stage_cm),
        "rm": read_sequence(stage_rm),
    }


def written(rotations: torch.Tensor) -> np.ndarray:
    """(T, ..., 3, 3) rotations as a sequence file stores them: float32 axis-angles (``upgraded_sequence``)."""
    return matrix_to_axis_angle(rotations.double()).numpy().astype(np.float32)


def fingers_of(seq, body) -> torch.Tensor:
    """(T, 2, 15, 3, 3) the finger rotations of a sequence (float32)."""
    return body.get_fingers(seq.joint_rotations(body.dtype)).float()


def finger_rotvec(seq, body) -> np.ndarray:
    """(T, 2, 15, 3) the finger axis-angles of a sequence, as stored."""
    return seq.joint_rotvec()[:, body.finger_joint_index().reshape(-1).tolist()].reshape(seq.n_frames, 2, 15, 3)


def test_the_stage_files_equal_the_one_shot_pipeline(chain):
    body, models, distance = chain["body"], chain["models"], chain["distance"]
    # step_threads=None: ANet on the caller's torch threads, as the anet stage runs it
    full = Pipeline(body, models["cnet"], models["rnet"], models["anet"], SENSOR, step_threads=None)
    prediction = full.predict_sequence(chain["input"], distance)
    arms = list(full.spec.arm_joints)

    # anet: the arms are the pipeline's, bit for bit; the root and the object are the input's
    np.testing.assert_array_equal(chain["a"].joint_rotvec()[:, arms], written(prediction.arms))
    for name in ("root_orient", "root_transl", "object_rotation", "object_transl", "shape"):
        np.testing.assert_array_equal(getattr(chain["a"], name), getattr(chain["input"], name), err_msg=name)

    # cnet: exact against the pipeline on the anet stage's file; close to the one-shot run on the input
    hands_only = Pipeline(body, models["cnet"], models["rnet"], sensor_config=SENSOR)
    on_a = hands_only.predict_sequence(chain["a"], distance)
    np.testing.assert_array_equal(finger_rotvec(chain["c"], body), written(on_a.hands_cnet))
    fingers_c = fingers_of(chain["c"], body)
    assert float(geodesic_angle(fingers_c, prediction.hands_cnet).max()) < 1e-3  # radians
    np.testing.assert_array_equal(chain["c"].joint_rotvec()[:, arms], chain["a"].joint_rotvec()[:, arms])

    # rnet: the pipeline's own stages on c.h5's hands, exact; against the one-shot run only bounded (see the
    # module docstring: CNet's raw 6D columns are not unit vectors, so Gram-Schmidt changes RNet's input)
    seq_c = chain["c"]
    rot = seq_c.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot)
    proximity = hands_only.proximity_of(seq_c, distance, hands_only.rig(seq_c.shape), fingers)
    body6d = matrix_to_6d(rot).numpy().astype(np.float32)
    refined = hands_only.refine_hands(body6d, matrix_to_6d(fingers.float()), seq_c.shape, proximity)
    np.testing.assert_array_equal(finger_rotvec(chain["r"], body), written(sixd_to_matrix(refined)))
    np.testing.assert_array_equal(chain["r"].joint_rotvec()[:, arms], chain["a"].joint_rotvec()[:, arms])
    np.testing.assert_allclose(proximity, on_a.proximity_refine, rtol=0, atol=1e-4)  # float32 axis-angles
    fingers_r = fingers_of(chain["r"], body)
    assert float(geodesic_angle(fingers_r, on_a.hands).max()) < 0.1  # radians
    assert float(geodesic_angle(fingers_r, fingers_c).max()) > 1e-2  # RNet did change CNet's hands
    provenance = chain["r"].provenance
    assert {"stage_cnet_sha256", "stage_rnet_sha256", "stage_anet_sha256"} <= set(provenance)


def test_the_rnet_stage_projects_as_the_pipeline_does(chain):
    """With a projection, the rnet stage's hands are the pipeline's ``project_hands`` of RNet's (recomputed
    here from c.h5 as the stage does), as written; its settings and report are in the file's provenance
    (no clock: equal inputs, equal bytes)."""
    body, models, distance, seq_c = chain["body"], chain["models"], chain["distance"], chain["c"]
    projecting = Pipeline(body, None, models["rnet"], sensor_config=SENSOR, projection=ProjectionConfig())
    rot = seq_c.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot)
    proximity = projecting.proximity_of(seq_c, distance, projecting.rig(seq_c.shape), fingers)
    body6d = matrix_to_6d(rot).numpy().astype(np.float32)
    refined = sixd_to_matrix(projecting.refine_hands(body6d, matrix_to_6d(fingers.float()), seq_c.shape, proximity))
    projected, report = projecting.project_hands(seq_c, refined, distance)
    np.testing.assert_array_equal(finger_rotvec(chain["p"], body), written(projected))
    provenance = chain["p"].provenance
    assert json.loads(provenance["stage_rnet_projection"]) == ProjectionConfig().to_json()
    assert json.loads(provenance["stage_rnet_projection_report"]) == report.reproducible()
    assert "seconds" not in provenance["stage_rnet_projection_report"]
    assert "stage_rnet_projection" not in chain["r"].provenance


def test_the_stages_run_the_mirror_pass_as_the_pipeline_does(chain):
    """``--mirror left``: the cnet stage's hands are the mirroring pipeline's CNet hands on a.h5, the rnet
    stage's its RNet refinement of cm.h5's hands; each file records the mode."""
    body, models, distance = chain["body"], chain["models"], chain["distance"]
    mirroring = Pipeline(body, models["cnet"], models["rnet"], sensor_config=SENSOR, mirror="left")
    on_a = mirroring.predict_sequence(chain["a"], distance)
    np.testing.assert_array_equal(finger_rotvec(chain["cm"], body), written(on_a.hands_cnet))
    assert float(geodesic_angle(fingers_of(chain["cm"], body), fingers_of(chain["c"], body))[:, 0].max()) > 1e-2
    seq_c = chain["cm"]
    rot = seq_c.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot)
    proximity = mirroring.proximity_of(seq_c, distance, mirroring.rig(seq_c.shape), fingers)
    refined = mirroring.refine_hands(
        matrix_to_6d(rot).numpy().astype(np.float32), matrix_to_6d(fingers.float()), seq_c.shape, proximity
    )
    np.testing.assert_array_equal(finger_rotvec(chain["rm"], body), written(sixd_to_matrix(refined)))
    assert chain["rm"].provenance["stage_cnet_mirror"] == chain["rm"].provenance["stage_rnet_mirror"] == "left"
    assert chain["r"].provenance["stage_rnet_mirror"] == "none"
