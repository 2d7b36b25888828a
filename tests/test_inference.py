"""Inference on REAL demo sequences: batched pipeline, upgraded files, streaming, failures, CLIs."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import trimesh
from torch import nn

from grip.body import load_body_model
from grip.cli import main
from grip.data.sequence import read_sequence, write_sequence
from grip.data.splits import resolve_splits
from grip.demo import BOX_HALF, make_demo_sequence
from grip.files import sha256_file
from grip.geometry.rotations import (
    axis_angle_to_6d,
    axis_angle_to_matrix,
    geodesic_angle,
    project_to_rotation,
    sixd_to_matrix,
)
from grip.inference import (
    DEFAULT_WEIGHTS,
    MissingWeightsError,
    Pipeline,
    StreamingPredictor,
    predict_many,
    resolve_weights,
)
from grip.inference.projection import ProjectionConfig
from grip.inference.steps import anet_step, denoise_arms, object_velocity, replace_joints, with_rotvec
from grip.inference.streaming import stream_sequence
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh
from grip.models import ANet, ANetConfig, CNet, CNetConfig, InputSpec, RNet, RNetConfig
from grip.models.inputs import cnet_features, cnet_inputs, rnet_inputs, sequence_windows
from grip.sensors import SensorConfig, compute_sensors
from grip.sensors.precompute import precompute_shards

SENSOR = SensorConfig(n_ambient=64)
SMALL_CNET = CNetConfig(encoder_widths=(64, 32), latent=16, decoder_width=32, decoder_blocks=1, n_future=4)
SMALL_RNET = RNetConfig(width=32, blocks=2)
SMALL_ANET = ANetConfig(width=32, encoder_blocks=1, decoder_blocks=1, latent=8, n_frames=3)
N_FRAMES = 40


@pytest.fixture(scope="module")
def data(tmp_path_factory, anny):
    """Two real 40-frame sequences (the demo reach-and-grasp; the same 1 cm away) with splits, their box
    mesh, and their shards."""
    root = tmp_path_factory.mktemp("inference")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRIP_CACHE_DIR", str(root / "cache"))
        trimesh.creation.box(extents=2 * BOX_HALF).export(root / "box_raw.ply")
        clean_mesh(root / "box_raw.ply", root / "box.ply")
        seq, _, _ = make_demo_sequence(anny, n_frames=N_FRAMES)
        seq.object_mesh = "box.ply"
        seq.provenance["split"] = "train"
        shifted = dataclasses.replace(seq, sequence_id="shifted", root_transl=seq.root_transl + 0.01)
        shifted.provenance = {**seq.provenance, "split": "val"}
        paths = [write_sequence(seq, root / "demo.h5"), write_sequence(shifted, root / "shifted.h5")]
        report = precompute_shards(paths, root / "shards", SENSOR, body=anny, progress=False)
    assert report.done == ["demo_reach_box", "shifted"]
    return root


@pytest.fixture(autouse=True)
def cache(data, monkeypatch):
    monkeypatch.setenv("GRIP_CACHE_DIR", str(data / "cache"))


def networks(anny, anet: bool = False, current_frame: str = "clean") -> dict[str, nn.Module]:
    """Small networks with non-trivial weights: batch-norm statistics from a train-mode pass, RNet's and
    ANet's zero-initialised heads randomised (else RNet would return its input hands, ANet its input arms)."""
    torch.manual_seed(0)
    spec = InputSpec.from_body(anny, SENSOR)
    models = {"cnet": CNet(SMALL_CNET, spec), "rnet": RNet(SMALL_RNET, spec)}
    if anet:
        models["anet"] = ANet(dataclasses.replace(SMALL_ANET, current_frame=current_frame), spec)
    for model in models.values():
        model.train()
        with torch.no_grad():
            model({name: torch.rand(8, *shape) for name, shape in model.shapes.items()})
        model.eval()
    with torch.no_grad():
        models["rnet"].head.weight.normal_(0.0, 0.05)
        if anet:
            models["anet"].decoder[-1].weight.normal_(0.0, 0.02)
    return models


def test_pipeline_writes_the_upgraded_sequence_and_rnet_reads_the_recomputed_proximity(data, anny, tmp_path):
    models = networks(anny)
    pipeline = Pipeline(anny, models["cnet"], models["rnet"], sensor_config=SENSOR, batch_size=16)
    report = predict_many(pipeline, [data / "demo.h5"], tmp_path / "out", progress=False)
    assert report.failed == {} and report.frames == N_FRAMES
    assert {"sensors", "cnet", "recompute", "rnet", "total"} <= set(report.timings)
    seq = read_sequence(data / "demo.h5")
    out = read_sequence(tmp_path / "out" / "demo.h5")

    # the body and the object are the input's, bit for bit; only the finger joints changed
    for name in ("shape", "root_orient", "root_transl", "object_rotation", "object_transl", "hands_gt", "contact"):
        assert np.array_equal(getattr(out, name), getattr(seq, name)), name
    fingers = anny.finger_joint_index().reshape(-1).numpy() - 1  # pose excludes the root
    others = np.setdiff1d(np.arange(seq.pose.shape[1]), fingers)
    assert np.array_equal(out.pose[:, others], seq.pose[:, others])
    assert (tmp_path / "out" / out.object_mesh).resolve() == (data / "box.ply").resolve()
    assert out.provenance["hands"] == "grip-predicted" and out.provenance["split"] == "train"
    assert out.provenance["predict_source_sha256"] == sha256_file(data / "demo.h5")
    assert out.provenance["predict_rnet_sha256"].startswith("state:") and out.provenance["arms"] == "input"

    # the stages, recomputed here from the public pieces
    distance = distance_for_mesh(data / "box.ply")
    prediction = pipeline.predict_sequence(seq, distance)
    stage1 = compute_sensors(anny, seq, distance, SENSOR)
    features = {"body_rot6d": stage1_rot6d(seq), "body_shape": np.tile(seq.shape, (N_FRAMES, 1)), **stage1.as_dict()}
    windows = sequence_windows(features, cnet_features(SMALL_CNET, targets=False), future=1)
    with torch.no_grad():
        cnet6d = models["cnet"](cnet_inputs(windows, pipeline.spec, SMALL_CNET)).rot6d[:, 0]
    assert torch.allclose(prediction.hands_cnet, sixd_to_matrix(cnet6d), atol=1e-6)
    recomputed = compute_sensors(anny, seq, distance, SENSOR, fingers=sixd_to_matrix(cnet6d.double()), ambient=False)
    assert np.allclose(prediction.proximity_refine, recomputed.proximity, atol=1e-6)
    assert np.abs(recomputed.proximity - stage1.proximity).max() > 0.05  # not the stage-1 (mean-hand) sensor
    window = {
        "body_rot6d": windows["body_rot6d"][:, :1],
        "hands_in_rot6d": cnet6d[:, None],
        "body_shape": windows["body_shape"][:, :1],
        "proximity_in": torch.from_numpy(recomputed.proximity)[:, None],
    }
    with torch.no_grad():
        refined = models["rnet"](rnet_inputs(window, pipeline.spec))
        window["proximity_in"] = torch.from_numpy(stage1.proximity)[:, None]
        with_stage1 = models["rnet"](rnet_inputs(window, pipeline.spec))
    assert torch.allclose(prediction.hands, sixd_to_matrix(refined), atol=1e-6)
    assert (prediction.hands - sixd_to_matrix(with_stage1)).abs().max() > 1e-3  # the proximity input matters
    assert (prediction.hands - prediction.hands_cnet).abs().max() > 1e-3  # RNet changed CNet's hands

    # the written fingers are the predicted ones
    written = axis_angle_to_matrix(torch.from_numpy(out.pose[:, fingers]).double()).reshape(N_FRAMES, 2, 15, 3, 3)
    assert torch.allclose(written.float(), prediction.hands, atol=1e-5)


def stage1_rot6d(seq) -> np.ndarray:
    return axis_angle_to_6d(torch.as_tensor(seq.joint_rotvec())).numpy().astype(np.float32)


@pytest.mark.parametrize(("current_frame", "mirror"), [("clean", "none"), ("noisy", "none"), ("clean", "left")])
def test_streaming_equals_batched_with_its_latency(data, anny, current_frame, mirror):
    models = networks(anny, anet=True, current_frame=current_frame)
    nets = (models["cnet"], models["rnet"], models["anet"])
    pipeline = Pipeline(anny, *nets, sensor_config=SENSOR, batch_size=16, mirror=mirror)
    seq = read_sequence(data / "demo.h5")
    distance = distance_for_mesh(data / "box.ply")
    batched = pipeline.predict_sequence(seq, distance)
    stream = StreamingPredictor(pipeline, distance, seq.shape)
    latency = stream.latency_frames
    assert latency == SMALL_CNET.n_future + SMALL_ANET.n_frames - 1
    rotvec, outputs = seq.joint_rotvec(), []
    for t in range(N_FRAMES):
        ready = stream.push(rotvec[t], seq.root_transl[t], seq.object_rotation[t], seq.object_transl[t])
        assert [o.frame for o in ready] == ([t - latency] if t >= latency else [])  # out as soon as t + L is in
        outputs += ready
    rest = stream.flush()
    assert [o.frame for o in rest] == list(range(N_FRAMES - latency, N_FRAMES))
    outputs += rest
    arms_in = axis_angle_to_matrix(torch.as_tensor(rotvec[:, list(pipeline.spec.arm_joints)])).float()
    assert (batched.arms - arms_in).abs().max() > 1e-3  # ANet changed the arms
    for name in ("hands", "hands_cnet", "arms"):
        streamed = torch.stack([getattr(o, name) for o in outputs])
        assert torch.allclose(streamed, getattr(batched, name), atol=1e-5), name
    streamed = np.stack([o.proximity_refine for o in outputs])
    assert np.allclose(streamed, batched.proximity_refine, atol=1e-5)
    with pytest.raises(RuntimeError, match="flushed"):
        stream.push(rotvec[0], seq.root_transl[0], seq.object_rotation[0], seq.object_transl[0])


def test_the_projection_runs_after_the_networks_in_every_path(data, anny):
    """Batched: the networks' hands, then ``project_hands`` on the body with ANet's arms; streamed
    (``stream_sequence``): the same on the streamed hands and arms. Compared on equal inputs (the projection
    is an optimisation: a rounding-size change in its input, as between the two paths' networks, moves its
    output by more); the settings count in the config hash and the provenance."""
    models = networks(anny, anet=True)
    plain = Pipeline(anny, models["cnet"], models["rnet"], models["anet"], sensor_config=SENSOR, batch_size=16)
    projecting = Pipeline(
        anny, models["cnet"], models["rnet"], models["anet"], SENSOR, batch_size=16, projection=ProjectionConfig()
    )
    seq = read_sequence(data / "demo.h5")
    distance = distance_for_mesh(data / "box.ply")
    for run in (Pipeline.predict_sequence, stream_sequence):
        networks_only, projected = run(plain, seq, distance), run(projecting, seq, distance)
        assert networks_only.projection is None and projected.projection is not None
        assert "projection" in projected.timings
        arms_seq = with_rotvec(seq, replace_joints(seq.joint_rotvec(), plain.spec.arm_joints, networks_only.arms))
        expected, _ = projecting.project_hands(arms_seq, networks_only.hands, distance)
        assert torch.equal(projected.hands, expected), run.__name__
        assert float(geodesic_angle(projected.hands, networks_only.hands).max()) > 1e-3  # it smoothed, at least
    assert plain.config_hash != projecting.config_hash
    assert projecting.provenance()["hands_stages"] == "anet+cnet+rnet+projection"
    assert "predict_projection" not in plain.provenance()


def test_a_stage_pipeline_is_built_once_per_file_and_settings(anny):
    """A chunk job's sequences share one stage pipeline (network, rigs, projection surfaces): the same file's
    bytes and settings give the same pipeline, other settings another."""
    rnet = DEFAULT_WEIGHTS["rnet"]
    first = Pipeline.for_stage("rnet", rnet, projection=ProjectionConfig())
    assert Pipeline.for_stage("rnet", rnet, projection=ProjectionConfig()) is first
    assert Pipeline.for_stage("rnet", rnet, projection=ProjectionConfig(margin_mm=1.0)) is not first
    assert Pipeline.for_stage("rnet", rnet, batch_size=64, projection=ProjectionConfig()) is not first
    assert Pipeline.for_stage("rnet", rnet) is not first
    shape = np.zeros(first.body.shape_dim)
    assert first.rig(shape) is Pipeline.for_stage("rnet", rnet).rig(shape)  # rigs: one per process and body


def test_windowed_anet_is_the_mean_of_its_windows_estimates(data, anny):
    """A "noisy" ANet's frame t is the chordal mean of R_t C_k over the windows t-k holding it: checked against
    one ``anet_step`` per window (edges repeated), and an ANet that corrects nothing returns its input."""
    models = networks(anny, anet=True, current_frame="noisy")
    anet, seq = models["anet"], read_sequence(data / "demo.h5")
    pipeline = Pipeline(anny, models["cnet"], anet=anet, sensor_config=SENSOR)
    sensors = compute_sensors(anny, seq, distance_for_mesh(data / "box.ply"), SENSOR, ambient=False)
    arms = seq.joint_rotations(joints=list(pipeline.spec.arm_joints)).float()
    velocity = object_velocity(seq.object_transl, seq.fps)
    cues = (seq.shape, sensors.proximity, sensors.future, velocity)
    window, last = anet.config.n_frames, N_FRAMES - 1
    sums = torch.zeros_like(arms)
    for s in range(N_FRAMES):
        j = np.minimum(np.arange(s, s + window), last)
        rates = sensors.future[s, :, : window - 1, 1]
        estimates = anet_step(anet, arms[s], arms[j[1:]], seq.shape, sensors.proximity[j[:2]], rates, velocity[j])
        for k, frame in enumerate(j):
            sums[frame] += estimates[k]
    denoised = denoise_arms(anet, arms, *cues)
    assert torch.allclose(denoised, project_to_rotation(sums), atol=1e-5)
    assert (denoised - arms).abs().max() > 1e-3
    with torch.no_grad():
        anet.decoder[-1].weight.zero_()  # corrections are the identity again
    assert torch.allclose(denoise_arms(anet, arms, *cues), arms, atol=1e-5)


def test_bfloat16_networks_are_an_opt_in_copy(data, anny):
    models = networks(anny)
    seq, distance = read_sequence(data / "demo.h5"), distance_for_mesh(data / "box.ply")
    full = Pipeline(anny, models["cnet"], models["rnet"], sensor_config=SENSOR).predict_sequence(seq, distance)
    half = Pipeline(anny, models["cnet"], models["rnet"], sensor_config=SENSOR, dtype=torch.bfloat16)
    assert next(models["cnet"].parameters()).dtype == torch.float32 and half.cnet is not models["cnet"]
    angle = geodesic_angle(half.predict_sequence(seq, distance).hands, full.hands)
    assert 0 < float(angle.max()) < 0.05  # radians


def test_a_bad_file_fails_only_itself(data, anny, tmp_path):
    models = networks(anny)
    pipeline = Pipeline(anny, models["cnet"], sensor_config=SENSOR)
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(b"not an hdf5 file")
    fast = dataclasses.replace(read_sequence(data / "demo.h5"), sequence_id="fast", fps=60.0)
    fast.object_mesh = str(data / "box.ply")
    write_sequence(fast, tmp_path / "fast.h5")
    paths = [corrupt, data / "demo.h5", tmp_path / "fast.h5", data / "shifted.h5"]
    report = predict_many(pipeline, paths, tmp_path / "out", progress=False)
    assert sorted(report.written) == sorted(str(p) for p in (data / "demo.h5", data / "shifted.h5"))
    assert "not a readable HDF5 file" in report.failed[str(corrupt)]
    assert "resample" in report.failed[str(tmp_path / "fast.h5")]
    assert read_sequence(tmp_path / "out" / "shifted.h5").provenance["hands_stages"] == "cnet"


def test_missing_default_weights_give_a_clear_error(data, tmp_path, monkeypatch, capsys):
    absent = tmp_path / "weights" / "cnet.safetensors"
    monkeypatch.setitem(DEFAULT_WEIGHTS, "cnet", absent)
    with pytest.raises(MissingWeightsError, match="--cnet PATH"):
        resolve_weights("cnet")
    monkeypatch.setitem(DEFAULT_WEIGHTS, "rnet", tmp_path / "weights" / "rnet.safetensors")
    assert resolve_weights("rnet", required=False) is None
    assert main(["predict", str(data / "demo.h5"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(absent) in err and "--cnet PATH" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["predict"], ["--cnet", "--rnet", "--anet", "--out", "--mesh", "--batch", "--device", "--stream"]),
        (["train", "cnet"], ["--shards", "--train-split", "--train-ids", "--val-ids", "--epochs", "--resume"]),
        (["train", "rnet"], ["--cnet", "--rnet-inputs", 'provenance["split"]']),
    ],
)
def test_cli_help(argv, expected, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for word in expected:
        assert word in text, word


def test_splits_from_a_file_ids_or_the_sequence_files(data, tmp_path):
    shards = data / "shards"
    assert resolve_splits(shards) == (["demo_reach_box"], ["shifted"])  # provenance["split"] of the sources
    split_file = tmp_path / "split.yaml"
    split_file.write_text("train: [shifted]\nvalidation: [demo_reach_box]\ntest: []\n")
    assert resolve_splits(shards, split_file) == (["shifted"], ["demo_reach_box"])
    assert resolve_splits(shards, split_file, val_ids=["shifted"]) == (["shifted"], ["shifted"])
    with pytest.raises(ValueError, match="no sequences"):
        resolve_splits(shards, train_ids=["nope"], val_ids=["shifted"])


def test_train_cli_writes_weights_that_predict_loads(data, tmp_path, capsys):
    config = tmp_path / "small.yaml"
    config.write_text(json.dumps({"model": dataclasses.asdict(SMALL_CNET), "train": {"seed": 1}}))
    shards, run = str(data / "shards"), tmp_path / "cnet"
    cnet_argv = ["train", "cnet", "--shards", shards, "--out", str(run), "--epochs", "1", "--batch", "16"]
    assert main([*cnet_argv, "--config", str(config), "--no-progress"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert trained["epochs"] == 1 and trained["train"] == 1 and trained["val"] == 1
    small_rnet = tmp_path / "rnet.yaml"
    small_rnet.write_text(json.dumps({"model": dataclasses.asdict(SMALL_RNET)}))
    rnet_run = tmp_path / "rnet"
    rnet_argv = ["train", "rnet", "--shards", shards, "--cnet", str(run / "model.safetensors"), "--out", str(rnet_run)]
    rnet_argv += ["--batch", "16", "--config", str(small_rnet), "--no-progress"]
    assert main([*rnet_argv, "--epochs", "1"]) == 0
    capsys.readouterr()
    resumed = [*rnet_argv, "--epochs", "2", "--resume"]  # continues the run, reusing its RNet inputs
    assert main(resumed) == 0 and json.loads(capsys.readouterr().out)["epochs"] == 2
    assert main([*rnet_argv, "--epochs", "2"]) == 2 and "--resume" in capsys.readouterr().err
    out = tmp_path / "predicted"
    argv = ["predict", str(data / "demo.h5"), "--cnet", str(run / "model.safetensors"), "--out", str(out)]
    assert main([*argv, "--rnet", str(rnet_run / "model.safetensors"), "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["written"] == 1 and summary["frames"] == N_FRAMES
    upgraded = read_sequence(out / "demo.h5")
    assert upgraded.provenance["predict_cnet_sha256"] == sha256_file(run / "model.safetensors")
    assert upgraded.provenance["hands_stages"] == "cnet+rnet+projection"  # grip predict projects by default
    assert json.loads(upgraded.provenance["predict_projection"]) == ProjectionConfig().to_json()


def test_weights_of_one_smplx_gender_run_on_a_subject_of_another(smplx_dir, anny, tmp_path):
    """GRAB and InterCap name each subject's gender: a network trained on one SMPL-X variant runs on the
    subject's own model (its template for the sensors), the spec otherwise unchanged."""
    import shutil

    folder = tmp_path / "models"
    folder.mkdir()
    for gender in ("NEUTRAL", "MALE"):
        shutil.copy(smplx_dir / "SMPLX_NEUTRAL.npz", folder / f"SMPLX_{gender}.npz")
    body = load_body_model("smplx", model_dir=folder, gender="neutral")
    spec = InputSpec.from_body(body, SensorConfig(n_future=10))
    pipeline = Pipeline(
        body, CNet(CNetConfig(encoder_widths=(16,), latent=8, decoder_width=16, decoder_blocks=1), spec)
    )
    other = make_demo_sequence(anny, n_frames=4)[0]
    seq = dataclasses.replace(other, body_model="smplx", gender="male", shape=np.zeros(10), pose=np.zeros((4, 54, 3)))
    with pytest.raises(ValueError, match="male"):
        pipeline.check_sequence(seq)
    male = pipeline.for_sequence(seq, folder)
    assert male.body.gender == "male" and male.cnet is pipeline.cnet and pipeline.body.gender == "neutral"
    male.check_sequence(seq)
    assert pipeline.for_sequence(other, folder) is pipeline  # another model: left to check_sequence to refuse


def test_the_mirror_pass_gives_the_left_hand_what_the_networks_do_for_the_right(data, anny):
    """mirror="left": CNet's left hand is its right hand on the mirror-image scene (built from its geometry:
    body, hands and object reflected), mirrored back, and its right hand the one-pass one; RNet refines those
    hands the same way, so the whole pipeline commutes with the mirror: each final hand is the mirror image of
    the other hand on the mirror-image scene."""
    from grip.body.mirror import body_mirror
    from grip.data.mirror import mirror_sequence

    models = networks(anny)
    kwargs = {"sensor_config": SENSOR, "batch_size": 16}  # stage-1 hands: the mean hand, mirror-symmetric
    plain = Pipeline(anny, models["cnet"], models["rnet"], **kwargs)
    left = Pipeline(anny, models["cnet"], models["rnet"], mirror="left", **kwargs)
    seq, distance = read_sequence(data / "demo.h5"), distance_for_mesh(data / "box.ply")  # the box: its own mirror
    mirror = body_mirror(anny)
    one, two = plain.predict_sequence(seq, distance), left.predict_sequence(seq, distance)
    mirrored_seq = mirror_sequence(seq, anny)
    k = torch.as_tensor(mirror.finger_reflection(anny)[1], dtype=torch.float32)  # the right hand's
    cnet_right = plain.predict_sequence(mirrored_seq, distance).hands_cnet[:, 1]
    assert (two.hands_cnet[:, 0] - k.transpose(-1, -2) @ cnet_right @ k).abs().max() < 1e-4
    assert torch.equal(two.hands_cnet[:, 1], one.hands_cnet[:, 1])
    final_right = left.predict_sequence(mirrored_seq, distance).hands[:, 1]
    assert (two.hands[:, 0] - k.transpose(-1, -2) @ final_right @ k).abs().max() < 1e-4
    for name in ("hands", "hands_cnet"):  # the left hand is a pass of its own
        assert (getattr(two, name)[:, 0] - getattr(one, name)[:, 0]).abs().max() > 1e-2, name
    assert left.provenance()["predict_mirror"] == "left" and left.config_hash != plain.config_hash
    with pytest.raises(ValueError, match="mirror must be one of"):
        Pipeline(anny, models["cnet"], mirror="right", **kwargs)
