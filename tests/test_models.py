"""The networks, their model files, the canonical hand and the loss pieces (no training data needed)."""

from __future__ import annotations

import dataclasses
import os
import pickle

import pytest
import torch
from safetensors.torch import save_file

from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_6d, sixd_to_matrix
from grip.models import (
    ANet,
    ANetConfig,
    CanonicalHand,
    CNet,
    CNetConfig,
    InputSpec,
    LossConfig,
    ModelFileError,
    RNet,
    RNetConfig,
    SpecMismatchError,
    load_model,
    load_model_for_spec,
    save_model,
)
from grip.models.cnet import HandDecoder
from grip.models.losses import blend_weight, blended_target, rotation_weight
from grip.sensors.features import SensorConfig

SMALL_CNET = CNetConfig(encoder_widths=(64, 32), latent=16, decoder_width=32, decoder_blocks=2)
SMALL_RNET = RNetConfig(width=32, blocks=3)
SMALL_ANET = ANetConfig(width=32, encoder_blocks=2, decoder_blocks=2, latent=8)


def smplx_spec(sensor: SensorConfig | None = None) -> InputSpec:
    """The SMPL-X layout (55 joints, body joints 1-24, 10 betas), without any SMPL-X file."""
    return InputSpec(
        body_model="smplx-neutral-test",
        n_joints=55,
        body_joints=tuple(range(1, 25)),
        arm_joints=(16, 18, 17, 19),
        shape_dim=10,
        sensor=sensor or SensorConfig(),
    )


def random_inputs(shapes: dict[str, tuple[int, ...]], batch: int, seed: int = 0) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return {name: torch.rand((batch, *shape), generator=gen) for name, shape in shapes.items()}


def random_rotations(shape: tuple[int, ...], scale: float, seed: int = 0, dtype=torch.float32) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return axis_angle_to_matrix(scale * torch.randn((*shape, 3), generator=gen, dtype=dtype))


def with_running_stats(model: torch.nn.Module, batch: int = 16) -> torch.nn.Module:
    """Run one train-mode forward so batch norms hold non-trivial running statistics."""
    model.train()
    with torch.no_grad():
        model(random_inputs(model.shapes, batch, seed=1))
    return model.eval()


def test_6d_round_trip_and_gram_schmidt():
    rot = random_rotations((64,), 2.0, dtype=torch.float64)
    r6 = matrix_to_6d(rot)
    assert r6.shape == (64, 6)
    assert torch.allclose(sixd_to_matrix(r6), rot, atol=1e-12)
    assert torch.equal(r6[:, :3], rot[:, :, 0]) and torch.equal(r6[:, 3:], rot[:, :, 1])  # first two columns
    decoded = sixd_to_matrix(r6 + 0.1 * torch.randn_like(r6))  # any 6D decodes to a rotation
    assert torch.allclose(decoded.transpose(-1, -2) @ decoded, torch.eye(3, dtype=torch.float64).expand(64, 3, 3))
    assert torch.allclose(torch.linalg.det(decoded), torch.ones(64, dtype=torch.float64))


def test_input_sizes_follow_the_body_model_and_sensor_config(anny):
    anny_spec = InputSpec.from_body(anny, SensorConfig())
    assert anny_spec.n_body_joints == len(anny.body_joints()) == 35 and anny_spec.shape_dim == anny.shape_dim == 6
    assert anny_spec.arm_joints == (*anny.arm_joints("left").denoise, *anny.arm_joints("right").denoise)
    nb, s = anny_spec.n_body_joints, anny_spec.shape_dim
    assert (
        CNet(SMALL_CNET, anny_spec).input_norm.num_features == nb * 6 * 2 + s + 2 * 2 * 99 + 2 * 2 * 1024 + 2 * 10 * 2
    )
    # The paper's count for the SMPL-X layout: 4830 numbers.
    assert CNet(SMALL_CNET, smplx_spec()).input_norm.num_features == 4830
    assert RNet(SMALL_RNET, smplx_spec()).input_norm.num_features == 24 * 6 + 2 * 15 * 6 + 10 + 2 * 99
    small = smplx_spec(SensorConfig(n_ambient=32, n_future=5))
    assert CNet(dataclasses.replace(SMALL_CNET, n_future=5), small).shapes["ambient"] == (2, 2, 32)
    assert ANet(SMALL_ANET, small).shapes["rates"] == (2, 5)
    with pytest.raises(ValueError, match="n_future = 10 exceeds the 5"):
        CNet(SMALL_CNET, small)


@pytest.mark.parametrize("which", ["anny", "smplx"])
def test_output_shapes(which, anny):
    spec = InputSpec.from_body(anny, SensorConfig(n_ambient=48)) if which == "anny" else smplx_spec()
    batch = 5
    cnet = CNet(SMALL_CNET, spec)
    out = cnet(random_inputs(cnet.shapes, batch))
    assert out.rot6d.shape == (batch, 2, 2, 15, 6) and out.proximity.shape == (batch, 2, 2, 99)
    assert out.codes.shape == (batch, 2, 16) and out.residual.shape == (batch, 16)
    assert float(out.proximity.detach().min()) > 0 and float(out.proximity.detach().max()) < 1
    rnet = RNet(SMALL_RNET, spec)
    assert rnet(random_inputs(rnet.shapes, batch)).shape == (batch, 2, 15, 6)
    anet = ANet(SMALL_ANET, spec)
    a = anet(random_inputs(anet.shapes, batch))
    assert a.corrections6d.shape == (batch, 6, spec.n_arm_joints, 6) and a.codes.shape == (batch, 6, 8)
    with pytest.raises(ValueError, match="input 'body_shape' has shape"):
        bad = random_inputs(cnet.shapes, batch)
        bad["body_shape"] = bad["body_shape"][:, :3]
        cnet(bad)


def test_variants_read_their_inputs():
    spec = smplx_spec(SensorConfig(n_ambient=32))
    shapes = {
        "no ambient": CNet(dataclasses.replace(SMALL_CNET, ambient="none"), spec).shapes,
        "voxel": CNet(dataclasses.replace(SMALL_CNET, ambient="voxel"), spec).shapes,
        "no proximity": CNet(dataclasses.replace(SMALL_CNET, proximity=False), spec).shapes,
        "no future": CNet(dataclasses.replace(SMALL_CNET, n_future=0), spec).shapes,
        "3 future": CNet(dataclasses.replace(SMALL_CNET, n_future=3), spec).shapes,
    }
    assert "ambient" not in shapes["no ambient"] and "voxel" not in shapes["no ambient"]
    assert shapes["voxel"]["voxel"] == (2, 2, 32) and "ambient" not in shapes["voxel"]
    assert "proximity" not in shapes["no proximity"]
    assert "future" not in shapes["no future"]
    assert shapes["3 future"]["future"] == (2, 3, 2)
    with pytest.raises(ValueError, match="consistency"):
        CNetConfig(consistency="smooth")


def test_ltc_ties_the_two_frames_through_one_decoder():
    torch.manual_seed(0)
    model = CNet(SMALL_CNET, smplx_spec(SensorConfig(n_ambient=32)))
    decoders = [m for m in model.modules() if isinstance(m, HandDecoder)]
    assert decoders == [model.decoder]  # ONE decoder module
    seen = []
    model.decoder.register_forward_hook(lambda module, args, output: seen.append(args[0].detach()))
    batch = 6
    out = model(random_inputs(model.shapes, batch))
    assert len(seen) == 1 and seen[0].shape == (2 * batch, 16)  # called once, on both frames' codes
    first, second = seen[0][:batch], seen[0][batch:]
    assert torch.allclose(second, first + out.residual.detach())  # z_{t+1} = z_t + r
    assert torch.equal(out.codes[:, 0], first) and torch.equal(out.codes[:, 1], second)
    model.eval()
    out = model(random_inputs(model.shapes, batch))
    rot, prox = model.decoder(out.codes[:, 1])  # decoding the next frame's code alone gives its output
    assert torch.allclose(rot, out.rot6d[:, 1], atol=1e-6) and torch.allclose(prox, out.proximity[:, 1], atol=1e-6)
    independent = CNet(dataclasses.replace(SMALL_CNET, consistency="none"), model.spec)
    assert independent(random_inputs(model.shapes, batch)).residual is None


def test_predict_hands_is_frame_t_of_the_forward_pass():
    """``CNet.predict_hands`` (inference: frame t's code decoded alone, in batches) gives ``forward``'s frame t."""
    torch.manual_seed(0)
    model = with_running_stats(CNet(SMALL_CNET, smplx_spec(SensorConfig(n_ambient=32))))
    inputs = random_inputs(model.shapes, 10, seed=1)
    with torch.no_grad():
        expected = model(inputs).rot6d[:, 0]
    hands = model.predict_hands(inputs, batch_size=4)
    assert hands.shape == (10, 2, 15, 6) and hands.dtype == torch.float32
    assert torch.allclose(hands, expected, atol=1e-6)


@pytest.mark.parametrize("kind", ["cnet", "rnet", "anet"])
def test_save_load_round_trip_gives_identical_outputs(kind, tmp_path, anny):
    sensor = SensorConfig(n_ambient=48)
    spec = InputSpec.from_body(anny, sensor)
    torch.manual_seed(0)
    model = {"cnet": CNet(SMALL_CNET, spec), "rnet": RNet(SMALL_RNET, spec), "anet": ANet(SMALL_ANET, spec)}[kind]
    model = with_running_stats(model)
    inputs = random_inputs(model.shapes, 7, seed=2)
    with torch.no_grad():
        expected = model(inputs)
    path = save_model(model, tmp_path / f"{kind}.safetensors", info={"note": "test"})
    loaded = load_model(path, anny, sensor, kind=kind)
    assert not loaded.training and loaded.config == model.config
    with torch.no_grad():
        got = loaded(inputs)
    for a, b in zip(_tensors(expected), _tensors(got), strict=True):
        assert torch.equal(a, b)
    half = save_model(model, tmp_path / f"{kind}_half.safetensors", half=True)
    assert half.stat().st_size < 0.6 * path.stat().st_size
    loaded_half = load_model(half, anny, sensor)
    assert all(p.dtype == torch.float32 for p in loaded_half.parameters())
    with torch.no_grad():
        for a, b in zip(_tensors(expected), _tensors(loaded_half(inputs)), strict=True):
            assert torch.allclose(a, b, atol=0.05)
    with pytest.raises(ModelFileError, match="expected 'rnet'" if kind != "rnet" else "expected 'cnet'"):
        load_model(path, anny, sensor, kind="rnet" if kind != "rnet" else "cnet")


def _tensors(out) -> list[torch.Tensor]:
    if isinstance(out, torch.Tensor):
        return [out]
    return [v for v in dataclasses.asdict(out).values() if isinstance(v, torch.Tensor)]


def test_mismatched_body_or_sensors_are_refused_naming_the_field(tmp_path, anny):
    sensor = SensorConfig(n_ambient=48)
    model = CNet(SMALL_CNET, InputSpec.from_body(anny, sensor))
    path = save_model(model, tmp_path / "cnet.safetensors")
    with pytest.raises(SpecMismatchError, match=r"'sensor\.n_future' is 10 in the file but 5 here"):
        load_model(path, anny, dataclasses.replace(sensor, n_future=5))
    with pytest.raises(SpecMismatchError, match=r"'sensor\.hand_input'"):
        load_model(path, anny, dataclasses.replace(sensor, hand_input="flat"))
    with pytest.raises(SpecMismatchError, match=r"'body_model' is 'anny-.*' in the file but 'smplx-neutral-test'"):
        load_model_for_spec(path, smplx_spec(sensor))
    load_model(path, anny, dataclasses.replace(sensor, chunk_frames=7))  # chunking does not change features


def test_pickles_are_never_unpickled(tmp_path, anny):
    marker = tmp_path / "executed"

    class Payload:
        def __reduce__(self):
            return (os.mkdir, (str(marker),))

    sensor = SensorConfig(n_ambient=48)
    raw, zipped = tmp_path / "raw.safetensors", tmp_path / "torch.safetensors"
    raw.write_bytes(pickle.dumps(Payload()))
    torch.save({"weights": Payload()}, zipped)
    for path in (raw, zipped):
        with pytest.raises(ModelFileError, match="not a safetensors file"):
            load_model(path, anny, sensor)
    assert not marker.exists()
    bare = tmp_path / "bare.safetensors"
    save_file({"w": torch.zeros(2)}, str(bare))  # safetensors, but no grip header
    with pytest.raises(ModelFileError, match="no grip header"):
        load_model(bare, anny, sensor)


def test_canonical_hand_matches_the_fast_path(body):
    hand = CanonicalHand(body, dtype=torch.float64)
    fingers = random_rotations((12, 2, 15), 0.5, dtype=torch.float64)
    samples, joints = hand(fingers)
    rot = body.set_fingers(body.identity_rotations(12).double(), fingers)
    pose = body.hand_poser().pose(rot.to(body.dtype), torch.zeros(12, 3, dtype=body.dtype))
    inverse = torch.linalg.inv(pose.wrist_frames.double())[:, :, None]  # (B, 2, 1, 4, 4)

    def local(points):
        return (inverse[..., :3, :3] @ points.double()[..., None])[..., 0] + inverse[..., :3, 3]

    assert samples.shape == (12, 2, 99, 3) and joints.shape == (12, 2, 16, 3)
    assert torch.allclose(samples, local(pose.samples), atol=1e-9)
    assert torch.allclose(joints, local(pose.joints), atol=1e-9)
    assert float(joints[:, :, 0].abs().max()) == 0.0  # wrists at the origin
    fingers.requires_grad_(True)
    hand(fingers)[0].sum().backward()
    assert fingers.grad is not None and float(fingers.grad.abs().sum()) > 0


def test_rnet_blend_weight_and_target():
    config = LossConfig()
    sd = torch.full((3, 2, 99), 0.5)
    sd[0, :, 7] = 0.0  # touching
    sd[1, :, 7] = 0.3  # 30 cm away
    sd[2, :, 7] = 0.1
    w = blend_weight(sd, config)
    assert w.shape == (3, 2)
    assert float(w[0].min()) > 0.9999 and float(w[1].max()) < 1e-8 and torch.allclose(w[2], torch.tensor(0.5))
    gt, cnet = matrix_to_6d(random_rotations((3, 2, 15), 0.5, seed=1)), matrix_to_6d(random_rotations((3, 2, 15), 0.5))
    target = blended_target(gt, cnet, torch.tensor([[1.0, 1.0], [0.0, 0.0], [0.5, 0.5]]))
    assert torch.allclose(target[0], sixd_to_matrix(gt[0]), atol=1e-6)
    assert torch.allclose(target[1], sixd_to_matrix(cnet[1]), atol=1e-6)
    assert torch.allclose(target[2].transpose(-1, -2) @ target[2], torch.eye(3).expand(2, 15, 3, 3), atol=1e-5)


def test_rotation_weight_is_annealed_to_zero():
    config = LossConfig()
    assert rotation_weight(config, 0) == 20.0
    assert rotation_weight(config, 5) == pytest.approx(10.0)
    assert rotation_weight(config, 10) == 0.0 and rotation_weight(config, 50) == 0.0


def test_untrained_rnet_and_anet_return_their_inputs():
    spec = smplx_spec(SensorConfig(n_ambient=32))
    rnet = RNet(SMALL_RNET, spec).eval()
    inputs = random_inputs(rnet.shapes, 4)
    assert torch.equal(rnet(inputs), inputs["hands_rot6d"])  # zero residual head
    anet = ANet(SMALL_ANET, spec).eval()
    corrections = sixd_to_matrix(anet(random_inputs(anet.shapes, 4)).corrections6d)
    assert torch.allclose(corrections, torch.eye(3).expand_as(corrections))
