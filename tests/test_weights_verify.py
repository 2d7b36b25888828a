"""Model files are verified at load: the shipped ones against their card's sha256, a lab's own (no card)
against the content digest ``save_model`` writes into the header; a mismatch stops the run in one line
naming the file, the expected and the actual hash, unless ``--allow-unverified-weights``."""

from __future__ import annotations

import hashlib
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grip.cli import main
from grip.data.sequence import read_sequence, write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.inference import DEFAULT_WEIGHTS, WEIGHTS_DIR, Pipeline
from grip.mesh.clean import clean_mesh
from grip.models import CNet, CNetConfig, InputSpec, save_model
from grip.models.verify import WeightsVerificationError, verify_weights
from grip.sensors import SensorConfig

N_FRAMES = 8


def card_sha256(kind: str) -> str:
    """The sha256 the shipped card lists for ``kind`` (read here, independently of grip)."""
    return json.loads((WEIGHTS_DIR / "card.json").read_text())["networks"][kind]["sha256"]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def flip_float_bytes(path: Path, count: int = 16) -> None:
    """Flip the lowest mantissa byte of ``count`` values of the file's first float tensor that has as many (the
    values stay finite, so the network still runs: only the hash can tell)."""
    data = bytearray(path.read_bytes())
    (header_len,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + header_len])
    size = {"F32": 4, "F16": 2}
    entry = next(
        v
        for k, v in header.items()
        if k != "__metadata__" and v["dtype"] in size and np.prod(v["shape"], dtype=int) >= count
    )
    start = 8 + header_len + entry["data_offsets"][0]
    for i in range(count):
        data[start + size[entry["dtype"]] * i] ^= 0xFF  # little-endian: the lowest byte comes first
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def demo(tmp_path_factory, anny) -> Path:
    """A short demo sequence file with its cleaned box mesh."""
    root = tmp_path_factory.mktemp("verify")
    trimesh.creation.box(extents=2 * BOX_HALF).export(root / "box_raw.ply")
    clean_mesh(root / "box_raw.ply", root / "box.ply")
    seq, _, _ = make_demo_sequence(anny, n_frames=N_FRAMES)
    seq.object_mesh = "box.ply"
    return write_sequence(seq, root / "demo.h5")


@pytest.fixture
def shipped_copy(tmp_path) -> Path:
    """A copy of the shipped CNet and its card in a folder of its own."""
    folder = tmp_path / "weights"
    folder.mkdir()
    shutil.copy(WEIGHTS_DIR / "card.json", folder / "card.json")
    shutil.copy(DEFAULT_WEIGHTS["cnet"], folder / "cnet.safetensors")
    return folder / "cnet.safetensors"


@pytest.mark.parametrize("kind", ["cnet", "rnet", "anet"])
def test_shipped_weights_match_their_card(kind):
    check = verify_weights(DEFAULT_WEIGHTS[kind])
    assert check.verified and check.verified_by == "card"
    assert check.sha256 == file_sha256(DEFAULT_WEIGHTS[kind]) == card_sha256(kind)


def test_tampered_shipped_weights_stop_predict_in_one_line(demo, shipped_copy, tmp_path, capsys):
    flip_float_bytes(shipped_copy)
    actual = file_sha256(shipped_copy)
    assert actual != card_sha256("cnet")
    out = tmp_path / "out"
    argv = ["predict", str(demo), "--cnet", str(shipped_copy), "--no-rnet", "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(shipped_copy) in err and card_sha256("cnet") in err and actual in err
    assert "--allow-unverified-weights" in err
    assert not out.exists()

    assert main([*argv, "--allow-unverified-weights"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["weights_verified"] is False
    assert "UNVERIFIED" in captured.err and actual in captured.err
    provenance = read_sequence(out / "demo.h5").provenance
    assert provenance["predict_weights_verified"] == "false"
    assert provenance["predict_cnet_verified_by"] == "unverified"
    assert provenance["predict_cnet_sha256"] == actual


def test_untampered_weights_are_recorded_as_verified(demo, shipped_copy, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["predict", str(demo), "--cnet", str(shipped_copy), "--no-rnet", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["weights_verified"] is True
    provenance = read_sequence(out / "demo.h5").provenance
    assert provenance["predict_weights_verified"] == "true"
    assert provenance["predict_cnet_verified_by"] == "card"
    assert provenance["predict_cnet_sha256"] == card_sha256("cnet")


def test_a_file_the_card_does_not_list_is_refused(shipped_copy):
    other = shipped_copy.with_name("cnet_finetuned.safetensors")
    shipped_copy.rename(other)
    with pytest.raises(WeightsVerificationError, match="not listed in") as info:
        verify_weights(other)
    assert str(other) in str(info.value) and file_sha256(other) in str(info.value)
    assert not verify_weights(other, allow_unverified=True).verified


def test_a_lab_model_file_without_a_card_verifies_by_its_header_digest(anny, tmp_path):
    spec = InputSpec.from_body(anny, SensorConfig(hand_input="mean", n_future=2))
    small = CNetConfig(encoder_widths=(32,), latent=8, decoder_width=16, n_future=2)
    path = save_model(CNet(small, spec), tmp_path / "model.safetensors")
    check = verify_weights(path)
    assert check.verified_by == "header" and check.sha256 == file_sha256(path)
    assert Pipeline.from_files(path, body=anny).weights_verified

    flip_float_bytes(path, count=1)
    with pytest.raises(WeightsVerificationError, match="content_sha256") as info:
        verify_weights(path)
    assert str(path) in str(info.value) and "expected" in str(info.value) and "actual" in str(info.value)
    with pytest.raises(WeightsVerificationError):
        Pipeline.from_files(path, body=anny)
    pipeline = Pipeline.from_files(path, body=anny, allow_unverified=True)
    assert not pipeline.weights_verified and pipeline.provenance()["predict_weights_verified"] == "false"


def test_a_cardless_file_without_a_digest_is_refused_unless_allowed(tmp_path):
    legacy = tmp_path / "anet.safetensors"  # the shipped ANet predates content_sha256: alone, nothing vouches for it
    shutil.copy(DEFAULT_WEIGHTS["anet"], legacy)
    with pytest.raises(WeightsVerificationError, match="nothing to verify it against") as info:
        Pipeline.for_stage("anet", legacy)
    assert file_sha256(legacy) in str(info.value)
    pipeline = Pipeline.for_stage("anet", legacy, allow_unverified=True)
    assert pipeline.verified_by == {"anet": ""} and not pipeline.weights_verified
    assert np.isfinite(next(pipeline.anet.parameters()).detach().numpy()).all()


def test_predict_stage_checks_its_weights_too(demo, tmp_path, capsys):
    folder = tmp_path / "weights"
    folder.mkdir()
    shutil.copy(WEIGHTS_DIR / "card.json", folder / "card.json")
    tampered = Path(shutil.copy(DEFAULT_WEIGHTS["anet"], folder / "anet.safetensors"))
    flip_float_bytes(tampered)
    out = tmp_path / "anet.h5"
    argv = ["predict-stage", "anet", str(demo), "--mesh", str(demo.parent / "box.ply"), "--anet", str(tampered)]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and card_sha256("anet") in err and file_sha256(tampered) in err
    assert main([*argv, "--out", str(out), "--allow-unverified-weights"]) == 0
    provenance = read_sequence(out).provenance
    assert provenance["stage_anet_weights_verified"] == "false"
    assert provenance["stage_anet_sha256"] == file_sha256(tampered)
