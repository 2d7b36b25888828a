"""Evaluation on real tiny sequences: ``grip check-physics``, ``grip metrics`` and the tables.

The scene is the demo's reach-and-grasp with the box moved to touch the right palm and re-expressed so that
its own -z points into the palm (a 6 x 12 x 6 cm box posed by R P): with gravity along the object's -z the
palm supports it, with world gravity (along the palm) nothing does.
"""

from __future__ import annotations

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY)

# isort: split
import dataclasses
import json
from pathlib import Path

import manifold3d
import numpy as np
import pytest
import torch
import trimesh

from grip.cli import main
from grip.data.input_hands import with_input_hands
from grip.data.posing import HandPosing
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.evaluate.baselines import NearestNeighbour, ground_truth, template_hands
from grip.evaluate.tables import EvalItem, EvaluationConfig, run_evaluation
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.physics import free_fall_displacement
from grip.physics.frames import select_frames
from grip.sensors import SensorConfig
from grip.sensors.precompute import precompute_shards

PERMUTATION = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # object z = the box's old x (volar)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A folder with the cleaned box (``box.ply``) and a private cache for distance grids and V-HACD."""
    from grip.paths import configure_model_caches

    configure_model_caches()  # keep warp's kernel cache where it is; only grip's caches go to the test folder
    folder = tmp_path_factory.mktemp("evaluate")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRIP_CACHE_DIR", str(folder / "cache"))
        trimesh.creation.box(extents=2 * PERMUTATION.T @ BOX_HALF).export(folder / "box_raw.ply")
        clean_mesh(folder / "box_raw.ply", folder / "box.ply")
        yield folder


def palm_sequence(body, n_frames: int, lifted: bool = False) -> Sequence:
    """The demo sequence (input hands = ground truth) with the box touching the right hand's last-frame palm.

    The box stays where the palm touches it, so that frame is a supported one (touched where the box rests);
    ``lifted``: the box rests 5 cm lower on every frame before the last, so that frame is a carried one."""
    seq, _, _ = make_demo_sequence(body, n_frames=n_frames)
    seq = with_input_hands(seq, body, "gt")
    rotation, centre = seq.object_rotation[0], seq.object_transl[0]  # columns (volar, radial, distal)
    local = (HandPosing(body, seq.shape)(seq).surfaces[-1, 1] - centre) @ rotation
    footprint = (np.abs(local[:, 1]) < BOX_HALF[1]) & (np.abs(local[:, 2]) < BOX_HALF[2])
    gap = -BOX_HALF[0] - local[footprint, 0].max()  # from the box's palm-side face to the closest vertex
    T = seq.n_frames
    return dataclasses.replace(
        seq,
        object_mesh="box.ply",
        object_rotation=np.broadcast_to(rotation @ PERMUTATION, (T, 3, 3)).copy(),
        object_transl=np.broadcast_to(centre - gap * rotation[:, 0], (T, 3))
        - [0.0, 0.0, 0.05 * lifted] * (np.arange(T) < T - 1)[:, None],
    )


def with_right_offset(body, seq: Sequence, angle: float) -> Sequence:
    """A copy whose input right index finger's base joint is the ground truth's flexed by ``angle`` rad more."""
    fingers = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=torch.float64))
    bend = torch.zeros(2, 15, 3, dtype=torch.float64)
    bend[1, 3, 0] = angle  # right hand, index1, flexion
    fingers = fingers @ body.fingers_from_angles(bend)
    pose = seq.pose.copy()
    index = body.finger_joint_index().numpy() - 1
    pose[:, index.reshape(-1)] = matrix_to_axis_angle(fingers).numpy().reshape(seq.n_frames, 30, 3)
    return dataclasses.replace(seq, sequence_id=f"{seq.sequence_id}_offset", pose=pose)


def run_cli(*args: str | Path) -> None:
    assert main([str(a) for a in args]) == 0


def test_frames_are_subsampled_then_spread_evenly():
    mask = np.zeros(200, bool)
    mask[50:150] = True
    assert select_frames(mask, every=3, max_frames=100).tolist() == list(range(50, 150, 3))
    spread = select_frames(mask, every=1, max_frames=5)
    assert spread.tolist() == [50, 75, 100, 124, 149]
    assert len(select_frames(np.zeros(10, bool))) == 0


def test_check_physics_supports_the_box_only_with_gravity_into_the_palm(scene, anny):
    path = write_sequence(palm_sequence(anny, 40, lifted=True), scene / "palm.h5")
    readings = {}
    for flag in ("--no-gravity-world", "--gravity-world"):
        out = scene / f"physics{flag}.json"
        run_cli("check-physics", path, "--mesh", scene / "box.ply", "--out", out, flag)
        summary, frames = json.loads(out.read_text()), np.load(out.with_suffix(".npz"))
        assert summary["contact_source"] == "labels" and summary["contact_frames"] == 1  # the demo's frame 39
        assert summary["frames_checked"] == len(frames["frames"]) == 1 and frames["frames"].tolist() == [39]
        assert summary["rule_stable_share"] == float(frames["rule_stable"].mean())
        assert summary["hold_stable_share"] == float(frames["hold_stable"].mean())
        assert summary["protocol_displacement_mm_mean"] == pytest.approx(1000 * frames["protocol_displacement"].mean())
        assert summary["failing_frames"]["hold"] == frames["frames"][~frames["hold_stable"]].tolist()
        assert summary["protocol"] == "grip" and summary["physics_config"]["contact_stiffness"] == 3000.0
        assert summary["frame_kinds"]["carried"] == 1 and summary["supported"]["frames_checked"] == 0
        assert summary["left_out"]["no hand contact"] == summary["frames"] - 1
        readings[flag] = frames
    into_palm, along_palm = readings["--no-gravity-world"], readings["--gravity-world"]
    assert into_palm["hold_stable"].all() and into_palm["protocol_displacement"][0] < 0.02  # supported for 1 s
    assert along_palm["rule_displacement"][0] == pytest.approx(free_fall_displacement(5), rel=1e-3)  # free fall
    assert not along_palm["rule_stable"].any() and not along_palm["hold_stable"].any()


def held_sequence(body, n_frames: int = 12) -> Sequence:
    """The palm sequence's last frame held still: the box rests 5 cm lower on the first two frames (no contact),
    then is at the palm, each frame 0.3 mm further from it than the one before (so every frame reads apart)."""
    seq = palm_sequence(body, 40)
    rotation, transl = seq.object_rotation[-1], seq.object_transl[-1]
    away = np.clip(np.arange(n_frames) - 2, 0, None)[:, None] * 0.0003 * (rotation @ PERMUTATION.T)[:, 0]
    lowered = np.where(np.arange(n_frames)[:, None] < 2, [0.0, 0.0, -0.05], 0.0)
    contact = np.zeros((n_frames, 2), bool)
    contact[2:, 1] = True
    return dataclasses.replace(
        seq,
        sequence_id="held",
        root_orient=np.repeat(seq.root_orient[-1:], n_frames, axis=0),
        pose=np.repeat(seq.pose[-1:], n_frames, axis=0),
        root_transl=np.repeat(seq.root_transl[-1:], n_frames, axis=0),
        hands_gt=np.repeat(seq.hands_gt[-1:], n_frames, axis=0),
        object_rotation=np.repeat(seq.object_rotation[-1:], n_frames, axis=0),
        object_transl=transl + lowered - away,
        contact=contact,
        phase=None if seq.phase is None else np.repeat(seq.phase[-1:], n_frames, axis=0),
    )


def test_check_physics_reads_the_input_hands_on_a_sample_of_the_same_frames(scene, anny):
    """The input hands on 3 of the 10 carried frames (evenly spaced, both ends): given the sequence itself as its
    input, each sampled frame reads exactly as the full check read it (every check is a fresh world)."""
    path = write_sequence(held_sequence(anny), scene / "held.h5")
    out = scene / "held.json"
    run_cli(
        *("check-physics", path, "--mesh", scene / "box.ply", "--out", out, "--every", "1", "--no-gravity-world"),
        *("--input-hands", path, "--input-max-frames", "3"),
    )
    summary, frames = json.loads(out.read_text()), np.load(out.with_suffix(".npz"))
    assert frames["frames"].tolist() == list(range(2, 12)) and len(set(frames["protocol_displacement"])) == 10
    inputs = summary["input_hands"]
    assert inputs["frames_checked"] == 3 and inputs["max_frames"] == 3
    sampled = np.isin(frames["frames"], [2, 6, 11])  # evenly spaced over the ten: indices 0, 4.5 -> 4, 9
    for reading in ("rule", "protocol", "hold"):
        key = f"{reading}_displacement_mm_mean"
        assert inputs[key] == pytest.approx(1000 * frames[f"{reading}_displacement"][sampled].mean(), rel=1e-12)
    assert inputs["failing_frames"]["hold"] == frames["frames"][sampled & ~frames["hold_stable"]].tolist()


def test_check_physics_refuses_a_negative_input_sample(scene, anny, capsys):
    path = write_sequence(held_sequence(anny, 4), scene / "held4.h5")
    argv = ["check-physics", str(path), "--mesh", str(scene / "box.ply"), "--out", str(scene / "bad.json")]
    assert main([*argv, "--input-hands", str(path), "--input-max-supported", "-1"]) == 2
    assert "--input-max-supported must be >= 0, got -1" in capsys.readouterr().err
    assert not (scene / "bad.json").exists()


def test_check_physics_runs_graspttas_protocol_and_names_its_parameters(scene, anny):
    path = write_sequence(palm_sequence(anny, 40, lifted=True), scene / "palm_tta.h5")
    out = scene / "physics_tta.json"
    run_cli("check-physics", path, "--mesh", scene / "box.ply", "--out", out, "--protocol", "grasptta")
    summary = json.loads(out.read_text())
    config = summary["physics_config"]
    assert summary["protocol"] == "grasptta" and summary["frames_checked"] == 1
    assert (config["mass"], config["friction"], config["contact_stiffness"], config["vhacd_resolution"]) == (
        1.0,
        3.0,
        0.0,
        1000,
    )
    assert summary["readings"]["displacement"]["steps"] == 35 and summary["readings"]["rule"]["threshold_mm"] == 1.0


def test_check_physics_without_contact_checks_no_frame(scene, anny):
    seq = palm_sequence(anny, 40)
    far = dataclasses.replace(seq, contact=None, object_transl=seq.object_transl + np.array([0.0, 0.0, 1.0]))
    out = scene / "far.json"
    run_cli("check-physics", write_sequence(far, scene / "far.h5"), "--mesh", scene / "box.ply", "--out", out)
    summary, frames = json.loads(out.read_text()), np.load(out.with_suffix(".npz"))
    assert summary["contact_source"] == "distance" and summary["contact_frames"] == 0
    assert summary["frames_checked"] == 0 and summary["rule_stable_share"] is None
    assert summary["failing_frames"] == {"rule": [], "hold": []}
    assert frames["frames"].shape == (0,) and frames["rule_displacement"].shape == (0,)


def test_metrics_of_ground_truth_against_itself_and_of_an_offset_finger(scene, anny):
    seq = palm_sequence(anny, 60)
    paths = {
        "gt": write_sequence(seq, scene / "gt.h5"),
        "offset": write_sequence(with_right_offset(anny, seq, 0.4), scene / "offset.h5"),
    }
    for name, path in paths.items():
        run_cli("metrics", path, "--mesh", scene / "box.ply", "--out", scene / "metrics" / f"{name}.json")
    gt, offset = (json.loads((scene / "metrics" / f"{n}.json").read_text()) for n in ("gt", "offset"))
    for side in ("left", "right"):
        hand = gt["hands"][side]
        assert hand["mpvpe_mm"] == 0.0 and hand["mpjpe_mm"] == 0.0 and hand["velocity_error_mm_s"] == 0.0
    assert gt["hands"]["right"]["cc_mm"] == 0.0 and gt["hands"]["right"]["cc_contacts"] > 0
    arrays = np.load(scene / "metrics" / "gt.npz")
    assert np.array_equal(arrays["heatmap"], arrays["heatmap_gt"]) and arrays["heatmap"][1].max() > 0
    assert gt["heatmap_similarity"]["pearson"][1] == pytest.approx(1.0)
    assert gt["heatmap_similarity"]["iou"][1] in (1.0, None)  # None: no vertex in contact in half the frames
    right = offset["hands"]["right"]
    assert right["mpjpe_mm"] > 1.0 and right["mpvpe_mm"] > 0.5 and right["velocity_error_mm_s"] > 0.0
    assert offset["hands"]["left"]["mpvpe_mm"] == 0.0  # only the right index finger moved

    # The ground truth's penetration equals manifold3d's intersection computed here from the raw meshes.
    t = int(np.argmax(arrays["penetration_exact"][:, 1]))
    assert arrays["penetration_exact"][t, 1] > 0.01  # cm^3: the closing fingers enter the box
    rot = anny.set_fingers(
        axis_angle_to_matrix(torch.as_tensor(seq.joint_rotvec()[t : t + 1])),
        axis_angle_to_matrix(torch.as_tensor(seq.hands_gt[t : t + 1])),
    )
    hand = anny.hand_poser(torch.as_tensor(seq.shape)).surfaces(rot, torch.as_tensor(seq.root_transl[t : t + 1]))[1]
    box = load_clean_mesh(scene / "box.ply")
    read = read_sequence(paths["gt"])
    box_world = np.asarray(box.vertices) @ read.object_rotation[t].T.astype(np.float64) + read.object_transl[t]

    def solid(v, f):
        return manifold3d.Manifold(
            manifold3d.Mesh64(
                vert_properties=np.ascontiguousarray(v, dtype=np.float64),
                tri_verts=np.ascontiguousarray(f, dtype=np.uint64),
            )
        )

    faces = np.vstack(anny.hands[1].surface_faces)
    volume = (solid(hand[0].numpy(), faces) ^ solid(box_world, box.faces)).volume() * 1e6
    assert arrays["penetration_exact"][t, 1] == pytest.approx(volume, rel=1e-3)
    assert gt["hands"]["right"]["penetration_exact_cm3_max"] == pytest.approx(arrays["penetration_exact"][:, 1].max())


def test_tables_rank_ground_truth_flat_hands_and_nearest_neighbour(scene, anny, tmp_path):
    path = write_sequence(palm_sequence(anny, 40), scene / "table.h5")  # 40: the arm moves in every frame
    report = precompute_shards([path], scene / "shards", SensorConfig(n_future=3), body=anny, progress=False)
    assert report.done
    seq = read_sequence(path)
    item = EvalItem(seq, scene / "box.ply", distance_for_mesh(scene / "box.ply"))
    neighbour = NearestNeighbour(anny, scene / "shards")
    index, gap = neighbour.search(neighbour.key(neighbour.query_features(seq, item.distance)))
    assert index.tolist() == list(range(seq.n_frames)) and np.all(gap == 0)  # each frame finds itself
    methods = {"ground truth": ground_truth, "input flat": template_hands(anny, "flat"), "nearest neighbour": neighbour}
    config = EvaluationConfig(every=1, max_frames=1, pose_noise=(0.3,), translation_noise=(0.02,))
    written = run_evaluation(anny, [item], methods, ground_truth, tmp_path, config)
    assert [p.name for p in written] == ["tables.md", "tables.json", "tables.png", "perturbation.png"]
    assert all(p.is_file() and p.stat().st_size > 0 for p in written)
    tables = json.loads((tmp_path / "tables.json").read_text())
    rows = tables["rows"]
    for side in ("left", "right"):
        assert rows["ground truth"]["hands"][side]["mpvpe_mm"] == 0.0
        assert rows["nearest neighbour"]["hands"][side]["mpvpe_mm"] < 1e-3  # float32 6D storage of the shards
    assert rows["input flat"]["hands"]["right"]["mpvpe_mm"] > 1.0 and rows["input flat"]["hands"]["right"]["cc_mm"] > 0
    # the palm touches the box where it rests: a supported frame, checked with the support present
    assert all(row["physics"]["frames_checked"] == 0 for row in rows.values())
    assert all(row["physics"]["supported"]["frames_checked"] == 1 for row in rows.values())
    assert all(row["runtime_ms_per_frame"] >= 0 for row in rows.values())
    pose, shift = tables["perturbation"]["hand pose 0.3 rad"], tables["perturbation"]["hand translation 0.02 m"]
    assert pose["before"]["hands"]["right"]["mpjpe_mm"] > 1.0 and pose["after"]["hands"]["right"]["mpjpe_mm"] == 0.0
    # The refiner returns the ground-truth fingers, which the translation-noise input already has: no change.
    assert shift["before"]["hands"]["right"]["mpjpe_mm"] > 1.0
    assert shift["after"]["hands"] == shift["before"]["hands"]
    text = (tmp_path / "tables.md").read_text()
    columns = [
        "MPVPE R / L (mm)",
        "MPJPE R / L (mm)",
        "CC R / L (mm)",
        "pen. exact R / L (cm^3)",
        "pen. voxel R / L (cm^3)",
        "contact ratio R / L",
        "stable (rule)",
        "35 steps (mm)",
        "held 1 s",
        "ms / frame",
    ]
    for name in [*methods, "hand pose 0.3 rad", "hand translation 0.02 m", *columns]:
        assert name in text


def small_networks(body, sensor: SensorConfig) -> dict[str, torch.nn.Module]:
    """Tiny untrained CNet and RNet with non-trivial weights (batch-norm statistics from a train-mode pass,
    RNet's zero-initialised head randomised so that it changes the hands it is given)."""
    from grip.models import ANet, ANetConfig, CNet, CNetConfig, InputSpec, RNet, RNetConfig

    torch.manual_seed(0)
    spec = InputSpec.from_body(body, sensor)
    models = {
        "cnet": CNet(
            CNetConfig(encoder_widths=(64, 32), latent=16, decoder_width=32, decoder_blocks=1, n_future=4), spec
        ),
        "rnet": RNet(RNetConfig(width=32, blocks=2), spec),
        "anet": ANet(ANetConfig(width=32, encoder_blocks=1, decoder_blocks=1, latent=8), spec),
    }
    for model in models.values():
        model.train()
        with torch.no_grad():
            model({name: torch.rand(8, *shape) for name, shape in model.shapes.items()})
        model.eval()
    with torch.no_grad():
        models["rnet"].head.weight.normal_(0.0, 0.05)
        models["anet"].decoder[-1].weight.normal_(0.0, 0.05)
    return models


def test_evaluate_cli_runs_every_row_through_the_inference_pipeline(scene, anny, tmp_path):
    from grip.models import save_model

    path = write_sequence(palm_sequence(anny, 40), scene / "cli.h5")
    precompute_shards([path], tmp_path / "shards", SensorConfig(n_ambient=64, n_future=3), body=anny, progress=False)
    files = {
        kind: save_model(model, tmp_path / f"{kind}.safetensors")
        for kind, model in small_networks(anny, SensorConfig(n_ambient=64)).items()
    }
    out = tmp_path / "tables"
    run_cli(
        "evaluate",
        "--sequences",
        path,
        "--mesh-dir",
        scene,
        "--cnet",
        files["cnet"],
        "--rnet",
        files["rnet"],
        "--anet",
        files["anet"],
        "--variant",
        f"no LTC={files['cnet']}",
        "--train-shards",
        tmp_path / "shards",
        "--train-split",
        "",
        "--out",
        out,
        "--no-optimisation",
        "--max-frames",
        "1",
    )
    tables = json.loads((out / "tables.json").read_text())
    assert list(tables["rows"]) == [
        "ground truth",
        "input flat",
        "input mean",
        "nearest neighbour",
        "CNet",
        "CNet+RNet",
        "CNet+RNet+projection",
        "no LTC",
    ]
    rows = tables["rows"]
    assert rows["no LTC"]["hands"] == rows["CNet"]["hands"]  # the same model file
    assert rows["CNet+RNet"]["hands"]["right"]["mpvpe_mm"] != rows["CNet"]["hands"]["right"]["mpvpe_mm"]
    assert all(rows[name]["runtime_ms_per_frame"] > 0 for name in ("CNet", "CNet+RNet", "nearest neighbour"))
    assert set(tables["perturbation"]) == {
        "hand pose 0.3 rad",
        "hand pose 0.5 rad",
        "hand translation 0.01 m",
        "hand translation 0.02 m",
    }
    pose = tables["perturbation"]["hand pose 0.3 rad"]
    assert pose["after"]["hands"]["right"]["mpjpe_mm"] != pose["before"]["hands"]["right"]["mpjpe_mm"]  # RNet acts
    shift = tables["perturbation"]["hand translation 0.01 m"]
    assert pose["refiner"] == "RNet" and shift["refiner"] == "ANet"  # the paper's split of the two refiners
    assert shift["after"]["hands"]["right"]["mpvpe_mm"] != shift["before"]["hands"]["right"]["mpvpe_mm"]  # ANet acts
    arms = tables["arms"]  # the arm-denoising benchmark runs with --anet: the noisy input, ANet and a filter
    assert list(arms) == [
        "arms 0x (0 / 0 rad)",
        "arms 1x (0.01 / 0.03 rad)",
        "arms 2x (0.02 / 0.06 rad)",
        "hand translation 0.01 m",
        "hand translation 0.02 m",
    ]
    assert arms["arms 0x (0 / 0 rad)"]["input"]["wrist_mm"] == 0.0  # clean arms: what ANet does to them
    assert (
        arms["arms 2x (0.02 / 0.06 rad)"]["input"]["elbow_deg"]
        > arms["arms 1x (0.01 / 0.03 rad)"]["input"]["elbow_deg"]
    )
    assert all(row["ANet"] != row["input"] != row["moving average (5 frames)"] for row in list(arms.values())[1:])
    assert "## Arm denoising" in (out / "tables.md").read_text()
    text = (out / "tables.md").read_text()  # paired differences: the full model against the baselines and variants
    assert "## Paired differences" in text and "| CNet - no LTC | +0.00 [+0.00, +0.00]" in text  # the same file
    assert "| CNet+RNet - nearest neighbour |" in text and "| CNet+RNet - CNet |" in text

    refined = tmp_path / "refinement"  # the refinement benchmarks alone: no method rows
    run_cli(
        "evaluate",
        "--sequences",
        path,
        "--mesh-dir",
        scene,
        "--cnet",
        files["cnet"],
        "--rnet",
        files["rnet"],
        "--anet",
        files["anet"],
        "--out",
        refined,
        "--refinement-only",
    )
    only = json.loads((refined / "tables.json").read_text())
    assert only["rows"] == {} and set(only["perturbation"]) == set(tables["perturbation"])
    assert only["arms"] == tables["arms"]  # the same seeds, the same rows
    assert all(
        only["perturbation"][k]["after"]["hands"] == v["after"]["hands"] for k, v in tables["perturbation"].items()
    )
    assert "## Methods" not in (refined / "tables.md").read_text()


def test_evaluate_refuses_a_model_file_that_fails_its_digest(scene, anny, tmp_path, capsys):
    """Evaluation loads through the same verification as inference (grip.models.verify): a CNet with flipped
    bytes is one error naming the file, unless --allow-unverified-weights."""
    from grip.models import save_model

    path = write_sequence(palm_sequence(anny, 12), scene / "tampered.h5")
    cnet = save_model(small_networks(anny, SensorConfig(n_ambient=64))["cnet"], tmp_path / "cnet.safetensors")
    raw = bytearray(cnet.read_bytes())
    raw[-8:] = bytes(b ^ 0xFF for b in raw[-8:])  # the last tensor's bytes, not the header
    cnet.write_bytes(bytes(raw))
    args = ["evaluate", "--sequences", path, "--mesh-dir", scene, "--cnet", cnet, "--out", tmp_path / "t"]
    args += ["--no-optimisation", "--max-frames", "1", "--no-perturbation"]
    assert main([str(a) for a in args]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert str(cnet) in err and "content_sha256" in err and "--allow-unverified-weights" in err
