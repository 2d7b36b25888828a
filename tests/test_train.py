"""Training on REAL shards of the demo sequence: batches, losses, resume, RNet's inputs, ANet."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest
import torch
import trimesh
from safetensors.torch import load_file

from grip.data.sequence import read_sequence, write_sequence
from grip.data.shards import iter_sequence, read_index
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.rotations import geodesic_angle, sixd_to_matrix
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh
from grip.models import CNet, CNetConfig, InputSpec, LossConfig, RNetConfig, SpecMismatchError, load_model
from grip.models.config import ANetConfig
from grip.models.handfk import CanonicalHand
from grip.models.inputs import cnet_inputs, sequence_windows
from grip.models.losses import anet_loss, cnet_loss
from grip.runtime import resolve_device
from grip.sensors import SensorConfig, compute_sensors
from grip.sensors.precompute import precompute_shards
from grip.train import TrainConfig, rnet_inputs_from_cnet, sensor_config_from_shards, train_anet, train_cnet, train_rnet
from grip.train.data import anet_batch, anet_dataset, arm_noise_std, cnet_dataset, cnet_targets

SENSOR = SensorConfig(n_ambient=64)
SMALL = CNetConfig(encoder_widths=(64, 32), latent=16, decoder_width=32, decoder_blocks=1)
FAST = TrainConfig(batch_size=16, max_epochs=2)
TRAIN, VAL = ["demo_reach_box"], ["shifted"]


@pytest.fixture(scope="module")
def shards(tmp_path_factory, anny):
    """Shards of two real 40-frame sequences (the demo reach-and-grasp, and the same 1 cm away)."""
    root = tmp_path_factory.mktemp("demo_shards")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRIP_CACHE_DIR", str(root / "cache"))
        trimesh.creation.box(extents=2 * BOX_HALF).export(root / "box_raw.ply")
        clean_mesh(root / "box_raw.ply", root / "box.ply")
        seq, _, _ = make_demo_sequence(anny, n_frames=40)
        seq.object_mesh = "box.ply"
        shifted = dataclasses.replace(seq, sequence_id="shifted", root_transl=seq.root_transl + 0.01)
        paths = [write_sequence(seq, root / "demo.h5"), write_sequence(shifted, root / "shifted.h5")]
        report = precompute_shards(paths, root / "shards", SENSOR, body=anny, progress=False)
    assert report.done == TRAIN + VAL
    return root


def collate(dataset, indices: list[int]) -> dict[str, torch.Tensor]:
    items = [dataset[i] for i in indices]
    return {k: torch.stack([item[k] for item in items]) for k in items[0]}


def test_windows_give_frames_t_and_t_plus_1(shards, anny):
    folder = shards / "shards"
    assert sensor_config_from_shards(folder) == SENSOR
    config = dataclasses.replace(SMALL, n_future=3)
    dataset = cnet_dataset(folder, config, TRAIN)
    spec = InputSpec.from_body(anny, SENSOR)
    stored = iter_sequence(folder, TRAIN[0])
    joints = list(spec.body_joints)
    for t in (0, 17, 39):  # the last frame's t+1 repeats it
        inputs = cnet_inputs(collate(dataset, [t]), spec, config)
        nxt = min(t + 1, 39)
        assert torch.equal(inputs["body_rot6d"][0], torch.from_numpy(stored["body_rot6d"][[t, nxt]][:, joints]))
        assert torch.equal(inputs["ambient"][0], torch.from_numpy(stored["ambient"][[t, nxt]]))
        assert torch.equal(inputs["future"][0], torch.from_numpy(stored["future"][t, :, :3]))
    windows = sequence_windows(stored, ["body_rot6d", "ambient"], future=1)  # the inference path, same windows
    assert torch.equal(windows["ambient"][17], collate(dataset, [17])["ambient"][0])
    target, gt_sd = cnet_targets(collate(dataset, [5]))
    assert target.shape == (1, 2, 2, 15, 6) and gt_sd.shape == (1, 2, 2, 99)


@pytest.mark.parametrize("consistency", ["latent", "output"])
def test_cnet_loss_decreases_on_a_real_batch(consistency, shards, anny):
    config = dataclasses.replace(SMALL, consistency=consistency)
    dataset = cnet_dataset(shards / "shards", config, TRAIN + VAL)
    batch = collate(dataset, list(range(0, 80, 2)))
    spec = InputSpec.from_body(anny, SENSOR)
    torch.manual_seed(0)
    model = CNet(config, spec)
    hand = CanonicalHand(anny)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    inputs, (target, gt_sd) = cnet_inputs(batch, spec, config), cnet_targets(batch)
    losses, vertex = [], []
    for _ in range(30):
        loss, logged, _ = cnet_loss(model(inputs), target, gt_sd, hand, LossConfig(), 0, 50.0, consistency == "output")
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        vertex.append(logged["vertex"])
    assert ("consistency" in logged) == (consistency == "output")
    assert losses[-1] < 0.5 * losses[0] and vertex[-1] < 0.5 * vertex[0]


def test_resume_reproduces_the_uninterrupted_run(shards, anny, tmp_path):
    folder = shards / "shards"
    whole = train_cnet(folder, tmp_path / "whole", FAST, TRAIN, VAL, anny, SMALL, progress=False)
    once = dataclasses.replace(FAST, max_epochs=1)
    first = train_cnet(folder, tmp_path / "split", once, TRAIN, VAL, anny, SMALL, progress=False)
    assert first.epochs == 1
    with pytest.raises(FileExistsError, match="resume=True"):
        train_cnet(folder, tmp_path / "split", FAST, TRAIN, VAL, anny, SMALL, progress=False)
    other = dataclasses.replace(SMALL, latent=8)
    with pytest.raises(SpecMismatchError, match=r"'model_config\.latent'"):
        train_cnet(folder, tmp_path / "split", FAST, TRAIN, VAL, anny, other, progress=False, resume=True)
    resumed = train_cnet(folder, tmp_path / "split", FAST, TRAIN, VAL, anny, SMALL, progress=False, resume=True)
    assert resumed.epochs == whole.epochs == 2
    a, b = load_file(str(whole.state_path)), load_file(str(resumed.state_path))
    assert a.keys() == b.keys() and any(k.startswith("optim.") for k in a)
    for key in a:  # weights, Adam moments, RNG states: bit for bit
        assert torch.equal(a[key], b[key]), key
    for x, y in zip(
        load_file(str(whole.model_path)).values(), load_file(str(resumed.model_path)).values(), strict=True
    ):
        assert torch.equal(x, y)
    rows = [list(csv.DictReader(r.log_path.read_text().splitlines())) for r in (whole, resumed)]
    assert len(rows[0]) == 2 and [{**r, "seconds": ""} for r in rows[0]] == [{**r, "seconds": ""} for r in rows[1]]
    assert whole.curves_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert whole.best_metric == pytest.approx(float(rows[0][whole.best_epoch]["val_vertex_mm"]))
    model = load_model(whole.model_path, anny, SENSOR, kind="cnet")
    assert model.config == SMALL


def test_rnet_inputs_are_recomputed_on_the_hands_and_rnet_trains(shards, anny, tmp_path, monkeypatch):
    monkeypatch.setenv("GRIP_CACHE_DIR", str(shards / "cache"))
    torch.manual_seed(0)
    cnet = CNet(SMALL, InputSpec.from_body(anny, SENSOR)).eval()
    ids = rnet_inputs_from_cnet(cnet, shards / "shards", tmp_path / "rnet", anny, progress=False)
    assert ids == ["demo_reach_box@cnet", "demo_reach_box@perturbed0", "shifted@cnet", "shifted@perturbed0"]
    stored = iter_sequence(tmp_path / "rnet", "demo_reach_box@cnet")
    source = read_index(shards / "shards")["sequences"]["demo_reach_box"]["attrs"]
    seq = read_sequence(source["source"])
    fingers = sixd_to_matrix(torch.from_numpy(stored["hands_in_rot6d"]).double())
    expected = compute_sensors(anny, seq, distance_for_mesh(shards / "box.ply"), SENSOR, fingers=fingers, ambient=False)
    assert np.abs(stored["proximity_in"] - expected.proximity).max() < 2e-3  # exact, up to float16 storage
    gt = sixd_to_matrix(torch.from_numpy(stored["hands_gt_rot6d"]))
    perturbed = iter_sequence(tmp_path / "rnet", "demo_reach_box@perturbed0")
    angle = geodesic_angle(sixd_to_matrix(torch.from_numpy(perturbed["hands_in_rot6d"])), gt)
    assert 0.40 < float(angle.mean()) < 0.56  # |N(0, 0.3^2 I)| has mean 0.3 sqrt(8 / pi) = 0.48 rad
    assert np.abs(perturbed["proximity_in"] - stored["proximity_in"]).max() > 0.01
    small, once = RNetConfig(width=32, blocks=2), dataclasses.replace(FAST, max_epochs=1)
    result = train_rnet(tmp_path / "rnet", tmp_path / "rnet_run", once, TRAIN, VAL, anny, small, progress=False)
    assert result.epochs == 1 and np.isfinite(result.best_metric)
    assert load_model(result.model_path, anny, SENSOR, kind="rnet").config == small


def test_anet_noise_and_training(shards, anny, tmp_path):
    config = ANetConfig(width=32, encoder_blocks=1, decoder_blocks=1, latent=8)
    once = dataclasses.replace(FAST, max_epochs=1)
    result = train_anet(shards / "shards", tmp_path / "anet", once, TRAIN, VAL, anny, config, progress=False)
    assert result.epochs == 1 and 0 < result.best_metric < 5  # degrees
    model = load_model(result.model_path, anny, SENSOR, kind="anet")
    batch = collate(anet_dataset(shards / "shards", config, TRAIN), list(range(40)))
    std = arm_noise_std(model.spec, (0.01, 0.03))
    _, noisy, gt = anet_batch(batch, model, std, torch.Generator().manual_seed(0))
    angle = geodesic_angle(noisy, gt)  # (B, F, K): K = left shoulder, left elbow, right shoulder, right elbow
    assert float(angle[:, 0].max()) < 1e-5  # the current frame is clean
    shoulders, elbows = angle[:, 1:, [0, 2]].mean(), angle[:, 1:, [1, 3]].mean()
    assert 0.012 < float(shoulders) < 0.020 and 0.040 < float(elbows) < 0.056  # 1.6 std

    # "noisy" current frame: frame 0 as noisy as the rest; a scale range U(0, 2) keeps the mean level
    model.config = dataclasses.replace(config, current_frame="noisy")
    _, noisy, gt = anet_batch(batch, model, std, torch.Generator().manual_seed(0), scale=(0.0, 2.0))
    angle = geodesic_angle(noisy, gt)
    assert 0.040 < float(angle[:, 0, [1, 3]].mean()) < 0.056
    per_window = angle[:, :, [1, 3]].mean(dim=(1, 2)) / 0.048  # each window's own factor (about 0 .. 2)
    assert float(per_window.min()) < 0.4 and float(per_window.max()) > 1.6


def test_cuda_is_refused_when_absent():
    if torch.cuda.is_available():
        assert resolve_device("cuda").type == "cuda"
    else:
        with pytest.raises(RuntimeError, match="CUDA is not available"):
            resolve_device("cuda")


def test_the_balanced_arm_loss_weighs_each_joint_and_bad_noise_settings_are_refused():
    """anet_loss with joint weights is the weighted mean of the per-joint squared errors (a slow loop)."""
    gt = torch.eye(3).expand(2, 3, 4, 3, 3).clone()
    pred = gt.clone()
    turn = sixd_to_matrix(torch.tensor([1.0, 0.1, 0.0, -0.1, 1.0, 0.0]))
    pred[:, :, 0] = turn  # only the left shoulder is wrong
    weights = torch.tensor([1.8, 0.2, 1.8, 0.2])
    config = LossConfig()
    uniform, _, _ = anet_loss(pred, gt, config)
    weighted, _, _ = anet_loss(pred, gt, config, weights)
    squared = [
        float((pred[b, f, k] - gt[b, f, k]).square().mean()) for b in range(2) for f in range(3) for k in range(4)
    ]
    expected = np.mean([s * float(weights[i % 4]) for i, s in enumerate(squared)])
    assert float(weighted) == pytest.approx(config.arm_weight * expected, rel=1e-5)
    assert float(weighted) == pytest.approx(1.8 * float(uniform), rel=1e-5)
    with pytest.raises(ValueError, match="arm_noise_scale"):
        TrainConfig(arm_noise_scale=(2.0, 1.0))
    with pytest.raises(ValueError, match="arm_balance"):
        TrainConfig(arm_balance=-1.0)


def test_train_rnet_refuses_a_cnet_that_fails_its_digest(shards, anny, tmp_path, capsys):
    """The CNet that makes RNet's inputs is verified like any loaded model file (grip.models.verify)."""
    from grip.cli import main
    from grip.models import save_model

    cnet = save_model(CNet(SMALL, InputSpec.from_body(anny, SENSOR)), tmp_path / "cnet.safetensors")
    raw = bytearray(cnet.read_bytes())
    raw[-8:] = bytes(b ^ 0xFF for b in raw[-8:])
    cnet.write_bytes(bytes(raw))
    args = ["train", "rnet", "--shards", shards / "shards", "--cnet", cnet, "--out", tmp_path / "run"]
    args += ["--train-ids", *TRAIN, "--val-ids", *VAL, "--no-progress"]
    assert main([str(a) for a in args]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("grip train rnet: ") and str(cnet) in err and "content_sha256" in err


def test_mirror_augmentation_swaps_the_hands_of_the_drawn_windows(shards, anny, tmp_path):
    from grip.sensors.mirror import mirror_features
    from grip.train.data import mirrored_share

    dataset = cnet_dataset(shards / "shards", SMALL, TRAIN)
    batch = collate(dataset, list(range(0, 40, 3)))
    generator = torch.Generator().manual_seed(4)
    assert mirrored_share(batch, 0.0, generator, anny) is batch
    assert torch.equal(generator.get_state(), torch.Generator().manual_seed(4).get_state())  # nothing drawn
    every = mirrored_share(batch, 1.0, generator, anny)
    index = ("frame", "sequence_index")
    expected = mirror_features({k: v for k, v in batch.items() if k not in index}, anny)
    assert set(batch) - set(expected) == set(index) and torch.equal(every["frame"], batch["frame"])
    for name, value in expected.items():
        assert torch.allclose(every[name], value), name
    # the demo grasps with the right hand: mirrored, the left hand's targets hold the grasp
    right, left = batch["proximity_gt_sd"][:, :, 1], every["proximity_gt_sd"][:, :, 0]
    assert torch.equal(right, left) and not torch.equal(batch["proximity_gt_sd"][:, :, 0], left)
    half = mirrored_share(batch, 0.5, torch.Generator().manual_seed(0), anny)
    swapped = [not torch.equal(half["ambient"][i], batch["ambient"][i]) for i in range(len(batch["frame"]))]
    assert 0 < sum(swapped) < len(swapped)
    once = dataclasses.replace(FAST, max_epochs=1)
    plain = train_cnet(shards / "shards", tmp_path / "plain", once, TRAIN, VAL, anny, SMALL, progress=False)
    config = dataclasses.replace(once, mirror_share=0.5)
    mirrored = train_cnet(shards / "shards", tmp_path / "mirror", config, TRAIN, VAL, anny, SMALL, progress=False)
    a, b = load_file(str(plain.model_path)), load_file(str(mirrored.model_path))
    assert mirrored.epochs == 1 and any(not torch.equal(a[k], b[k]) for k in a)  # the same run but for the mirror
    with pytest.raises(ValueError, match="mirror_share"):
        TrainConfig(mirror_share=1.5)
