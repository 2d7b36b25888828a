"""Export: read -> canonical -> (new hands) -> export -> read gives the same motion and the new hands, per format.

GRAB and InterCap files are FORMAT FIXTURES (``tests/adapters/formats.py``), the SMPL-X
model the project's format fixture with a random hand PCA basis.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import roma
import torch

from grip.body.smplx_backend import SmplxModelError
from grip.cli import main
from grip.data.adapters import GenericAdapter, GrabAdapter, InterCapAdapter
from grip.data.safe_pickle import load_npz_arrays, load_npz_objects, safe_load
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.export import ExportError, export_sequence
from tests.adapters.formats import (
    SMPLX_TO_CANONICAL,
    add_fullpose,
    generic_fields,
    grab_record,
    hand_basis,
    intercap_frames,
    random_pca_model_dir,
    rotvecs,
    write_box_ply,
    write_generic,
    write_grab_tree,
    write_intercap_segment,
)

BETAS = np.linspace(-1.0, 1.0, 10)[None]


@pytest.fixture(scope="session")
def pca_smplx_dir(smplx_dir, tmp_path_factory) -> Path:
    return random_pca_model_dir(smplx_dir, tmp_path_factory)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _rotmat(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float64)).numpy()


def _upgrade(canonical: Path, out: Path, seed: int = 5) -> tuple[Path, np.ndarray]:
    """What the upgrade stage writes: new fingers (SMPL-X joints 25-54) in ``pose``, its provenance, the previous
    file as ``source_file`` (as ``grip prepare`` / ``grip predict`` chain them)."""
    seq = read_sequence(canonical)
    new = rotvecs(np.random.default_rng(seed), seq.n_frames, 30, scale=0.6)
    pose = seq.pose.copy()
    pose[:, 24:54] = new
    provenance = {**seq.provenance, "source_file": str(canonical), "hands": "grip-predicted"}
    provenance |= {"predict_config_hash": "cfg123", "predict_cnet_sha256": "c" * 64, "predict_rnet_sha256": "r" * 64}
    mesh = str(Path(canonical).parent / seq.object_mesh) if not Path(seq.object_mesh).is_absolute() else seq.object_mesh
    write_sequence(dataclasses.replace(seq, pose=pose, provenance=provenance, object_mesh=mesh), out)
    return out, read_sequence(out).pose[:, 24:54]


def _same_motion(a: Sequence, b: Sequence, atol: float = 1e-6) -> None:
    """Body (root, translation, body / jaw / eye joints) and object motion agree."""
    assert a.n_frames == b.n_frames and a.fps == b.fps
    assert np.allclose(_rotmat(a.root_orient), _rotmat(b.root_orient), atol=atol)
    assert np.allclose(a.root_transl, b.root_transl, atol=atol)
    assert np.allclose(_rotmat(a.pose[:, :24]), _rotmat(b.pose[:, :24]), atol=atol)
    assert np.allclose(a.object_rotation, b.object_rotation, atol=atol)
    assert np.allclose(a.object_transl, b.object_transl, atol=atol)
    assert np.allclose(a.shape, b.shape, atol=atol)


def _canonical_hands(smplx_hands: np.ndarray) -> np.ndarray:
    """(T, 30, 3) SMPL-X order -> (T, 2, 15, 3) canonical order."""
    return smplx_hands.reshape(-1, 2, 15, 3)[:, :, SMPLX_TO_CANONICAL]


# -- GRAB --------------------------------------------------------------------------------------------------------------
@pytest.fixture
def grab_chain(pca_smplx_dir, tmp_path):
    """A GRAB file, its canonical read, the upgraded file (chained through an intermediate canonical file)."""
    record = grab_record(n_frames=17)
    add_fullpose(record, *hand_basis(pca_smplx_dir))
    raw = write_grab_tree(tmp_path / "GRAB", record, betas=BETAS)
    first = GrabAdapter(smplx_dir=pca_smplx_dir).read(raw)
    canonical = write_sequence(first, tmp_path / "results" / "raw" / "s1" / "mug_drink_1.h5")
    upgraded, new = _upgrade(canonical, tmp_path / "results" / "hands" / "s1" / "mug_drink_1.h5")
    return raw, first, upgraded, new


def test_grab_round_trip(grab_chain, pca_smplx_dir):
    raw, first, upgraded, new = grab_chain
    before = raw.read_bytes()
    out = export_sequence(upgraded, "grab", raw.with_name("mug_drink_1_grip.npz"), smplx_dir=pca_smplx_dir)
    back = GrabAdapter(smplx_dir=pca_smplx_dir, input_hands="keep").read(out)
    assert back.sequence_id == "s1/mug_drink_1_grip" and back.n_frames == 5 and back.fps == 30.0
    _same_motion(back, first)
    _same_motion(back, read_sequence(upgraded))
    assert np.allclose(back.pose[:, 24:54], new, atol=1e-6)  # the new hands, via the 45-component PCA
    assert np.allclose(back.hands_gt, _canonical_hands(new), atol=1e-6)
    assert np.array_equal(back.contact, first.contact)
    assert raw.read_bytes() == before

    stored = load_npz_objects(out)
    stamp = stored["grip"]
    assert stamp["source_file"] == str(raw) and stamp["source_sha256"] == _sha256(raw)
    assert stamp["sequence_sha256"] == _sha256(upgraded) and stamp["config_hash"] == "cfg123"
    assert json.loads(stamp["weights_sha256"]) == {"cnet": "c" * 64, "rnet": "r" * 64}
    assert stamp["flat_hand_mean"] == "False" and "full hand PCA basis" in stamp["hand_pose"]
    params = stored["body"]["params"]
    assert stored["n_comps"] == 45 and stored["framerate"] == 30.0 and stored["n_frames"] == 5
    assert params["left_hand_pose"].shape == (5, 45) and np.allclose(params["fullpose"][:, 75:], new.reshape(5, 90))
    assert stored["sbj_id"] == "s1" and stored["contact"]["object"].shape[0] == 5  # the source's fields, decimated


def test_grab_needs_its_source_and_never_overwrites_it(grab_chain, pca_smplx_dir, tmp_path):
    raw, _, upgraded, _ = grab_chain
    with pytest.raises(ExportError, match="refusing to overwrite"):
        export_sequence(upgraded, "grab", raw, smplx_dir=pca_smplx_dir)
    seq = read_sequence(upgraded)
    alone = write_sequence(dataclasses.replace(seq, provenance={"source_file": "gone.npz"}), tmp_path / "alone.h5")
    with pytest.raises(ExportError, match=r"source GRAB \.npz"):
        export_sequence(alone, "grab", tmp_path / "x.npz", smplx_dir=pca_smplx_dir)
    with pytest.raises(ExportError, match="does not exist"):
        export_sequence(upgraded, "grab", tmp_path / "x.npz", source=tmp_path / "nope.npz", smplx_dir=pca_smplx_dir)


def test_failed_export_leaves_nothing(grab_chain, tmp_path):
    raw, _, upgraded, _ = grab_chain
    out = raw.with_name("mug_drink_1_grip.npz")
    with pytest.raises(SmplxModelError):
        export_sequence(upgraded, "grab", out, smplx_dir=tmp_path / "no_models")
    assert not out.exists() and not [p for p in raw.parent.iterdir() if ".tmp-" in p.name]


# -- InterCap ----------------------------------------------------------------------------------------------------------
def test_intercap_round_trip(pca_smplx_dir, tmp_path):
    frames, objects = intercap_frames(n_frames=9)
    root = tmp_path / "InterCap"
    segment = write_intercap_segment(root, frames, objects, subject="01", number="01", segment=0)
    first = InterCapAdapter(smplx_dir=pca_smplx_dir).read(segment)  # up_axis -y: the world is rotated
    canonical = write_sequence(first, tmp_path / "results" / "raw" / "01_01_Seg_0.h5")
    upgraded, new = _upgrade(canonical, tmp_path / "results" / "hands" / "01_01_Seg_0.h5")
    out = export_sequence(upgraded, "intercap", root / "Res_grip" / "01" / "01" / "Seg_0", smplx_dir=pca_smplx_dir)
    back = InterCapAdapter(smplx_dir=pca_smplx_dir, input_hands="keep").read(out)
    _same_motion(back, first)
    assert np.allclose(back.pose[:, 24:54], new, atol=1e-6)
    assert np.allclose(back.hands_gt, _canonical_hands(new), atol=1e-6)

    with open(out / "res_1.pkl", "rb") as fh:
        body = safe_load(fh, out / "res_1.pkl")  # plain dicts of numpy arrays: the restricted unpickler reads them
    source_expression = np.concatenate([f["expression"] for f in frames])
    assert isinstance(body, dict) and np.array_equal(body["expression"], source_expression)
    assert body["left_hand_pose"].shape == (9, 45) and body["grip_provenance"]["source_file"] == str(segment)
    hashes = json.loads(body["grip_provenance"]["source_sha256"])  # the source is a folder: its files are hashed
    assert hashes == {"res_1.pkl": _sha256(segment / "res_1.pkl"), "res_2.pkl": _sha256(segment / "res_2.pkl")}
    with pytest.raises(ExportError, match="refusing to overwrite"):
        export_sequence(upgraded, "intercap", segment, smplx_dir=pca_smplx_dir)


# -- generic and canonical ---------------------------------------------------------------------------------------------
@pytest.fixture
def generic_chain(tmp_path):
    fields = generic_fields(n_frames=12, body_model="smplx")
    write_box_ply(tmp_path / "data" / "box.ply")
    source = write_generic(tmp_path / "data" / "seq.npz", fields)
    first = GenericAdapter().read(source)
    canonical = write_sequence(first, tmp_path / "results" / "raw" / "seq.h5")
    upgraded, new = _upgrade(canonical, tmp_path / "results" / "hands" / "seq.h5")
    return source, first, upgraded, new


def test_generic_round_trip(generic_chain, tmp_path):
    source, first, upgraded, new = generic_chain
    out = export_sequence(upgraded, "generic", source.with_name("seq_grip.npz"))
    back = GenericAdapter().read(out)
    _same_motion(back, first)
    assert np.allclose(back.pose[:, 24:54], new, atol=1e-6) and np.allclose(back.hands_gt, first.hands_gt, atol=1e-6)
    assert np.array_equal(back.contact, first.contact) and np.array_equal(back.phase, first.phase)
    stamp = json.loads(str(load_npz_arrays(out)["grip_provenance"]))  # no pickles in the file
    assert stamp["source_sha256"] == _sha256(source) and stamp["format"] == "generic"


@pytest.mark.parametrize(("units", "up_axis"), [("mm", "y"), ("cm", "-y"), ("mm", "z")])
def test_generic_export_goes_back_to_the_source_units_and_up_axis(smplx_dir, tmp_path, units, up_axis):
    """A dataset read with ``--units`` / ``--up-axis`` is exported in its own frame: the exported body and object
    motion equal the source file's (the reference: the reader's own ``to_metres_z_up`` on the source)."""
    from grip.data.adapters.base import SmplxModelInfo
    from grip.data.adapters.units import from_metres_z_up

    write_box_ply(tmp_path / "data" / "box.ply")
    write_box_ply(tmp_path / "m" / "box.ply")
    metres = GenericAdapter().read(
        write_generic(tmp_path / "m" / "seq.npz", generic_fields(n_frames=12, body_model="smplx"))
    )
    metres.provenance |= {"source_units": units, "source_up_axis": up_axis}
    pelvis = SmplxModelInfo.load(smplx_dir, metres.gender).pelvis(np.asarray(metres.shape, dtype=np.float64))
    theirs = from_metres_z_up(metres, pelvis)  # the source file, as the lab holds it
    fields = generic_fields(n_frames=12, body_model="smplx")
    fields |= {k: getattr(theirs, k) for k in ("root_orient", "root_transl", "object_rotation", "object_transl")}
    source = write_generic(tmp_path / "data" / "seq.npz", fields)
    first = GenericAdapter().read(source, units=units, up_axis=up_axis, smplx_dir=smplx_dir)
    _same_motion(first, metres, atol=1e-5)  # reading converts to metres, z-up
    canonical = write_sequence(first, tmp_path / "results" / "raw" / "seq.h5")
    upgraded, new = _upgrade(canonical, tmp_path / "results" / "hands" / "seq.h5")
    out = export_sequence(upgraded, "generic", tmp_path / "out" / "seq_grip.npz", smplx_dir=smplx_dir)
    back = load_npz_arrays(out)
    assert np.allclose(_rotmat(back["root_orient"]), _rotmat(fields["root_orient"]), atol=1e-5)
    assert np.allclose(back["object_rotation"], fields["object_rotation"], atol=1e-5)
    tolerance = 1e-5 / UNITS_PER_METRE[units]  # float32 storage of the canonical file
    assert np.allclose(back["root_transl"], fields["root_transl"], atol=tolerance * 1e3)
    assert np.allclose(back["object_transl"], fields["object_transl"], atol=tolerance * 1e3)
    assert np.allclose(back["pose"][:, 24:54], new, atol=1e-6)  # the new hands, relative joints: unchanged
    hdf5 = read_sequence(export_sequence(upgraded, "hdf5", tmp_path / "out" / "seq.h5"))
    assert np.allclose(hdf5.root_transl, first.root_transl, atol=1e-5)  # the canonical export stays metres, z-up


UNITS_PER_METRE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}


@pytest.mark.parametrize(("split", "written"), [("test", "test"), ("validation", "validation"), ("holdout", None)])
def test_generic_export_keeps_the_split(tmp_path, split, written):
    write_box_ply(tmp_path / "box.ply")
    seq = GenericAdapter().read(write_generic(tmp_path / "seq.npz", generic_fields(n_frames=4)))
    seq.provenance["split"] = split
    out = export_sequence(write_sequence(seq, tmp_path / "seq.h5"), "generic", tmp_path / "out.npz")
    fields = load_npz_arrays(out)
    assert (str(fields["split"]) if "split" in fields else None) == written  # only splits the format accepts
    assert GenericAdapter().read(out).provenance.get("split") == written


def test_hdf5_round_trip(generic_chain, tmp_path):
    source, first, upgraded, new = generic_chain
    out = export_sequence(upgraded, "hdf5", tmp_path / "export" / "seq.h5")
    back = read_sequence(out)
    _same_motion(back, first)
    assert np.allclose(back.pose[:, 24:54], new, atol=1e-6)
    assert (out.parent / back.object_mesh).resolve() == Path(first.object_mesh).resolve()
    assert back.provenance["export_source_sha256"] == _sha256(source)
    assert back.provenance["export_grip_version"] and back.provenance["export_config_hash"] == "cfg123"
    with pytest.raises(ExportError, match="refusing to overwrite"):
        export_sequence(upgraded, "hdf5", upgraded)


def test_anny_bodies_export_to_generic_and_hdf5_only(tmp_path):
    fields = generic_fields(n_frames=4, body_model="anny")
    write_box_ply(tmp_path / "box.ply")
    seq = GenericAdapter().read(write_generic(tmp_path / "anny.npz", fields))
    path = write_sequence(seq, tmp_path / "anny.h5")
    back = GenericAdapter().read(export_sequence(path, "generic", tmp_path / "anny_out.npz"))
    _same_motion(back, seq)
    with pytest.raises(ExportError, match="anny body cannot be written as SMPL-X"):
        export_sequence(path, "intercap", tmp_path / "Seg_0")


# -- the command line --------------------------------------------------------------------------------------------------
def test_cli_help_and_export(generic_chain, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--help"])
    assert exit_info.value.code == 0 and "--format" in capsys.readouterr().out
    _, _, upgraded, _ = generic_chain
    out = tmp_path / "cli" / "seq.npz"
    assert main(["export", str(upgraded), "--format", "generic", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["out"] == str(out) and out.is_file()
    assert main(["export", str(upgraded), "--format", "hdf5", "--out", str(upgraded)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    with open(tmp_path / "evil.pkl", "wb") as fh:
        pickle.dump({"x": 1}, fh)
    assert main(["export", str(tmp_path / "evil.pkl"), "--out", str(tmp_path / "o.h5")]) == 2
