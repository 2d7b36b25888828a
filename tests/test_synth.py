"""The synthetic engine on a tiny real run: gates, determinism, phases, contact, bad configs."""

from __future__ import annotations

import dataclasses
import json
import shutil
from collections import Counter

import numpy as np
import pytest
import torch
from PIL import Image

from grip.data.sequence import PHASES, read_sequence
from grip.geometry.distance import exact_signed_distance
from grip.geometry.rotations import axis_angle_to_matrix
from grip.mesh.cleaned import load_clean_mesh
from grip.metrics.penetration import intersection_volume, solid
from grip.render.sheet import keyframes, sheet_layout
from grip.synth import config as synth_config
from grip.synth import engine
from grip.synth.config import SynthConfig, SynthConfigError, load_config, plan, splits, validate
from grip.synth.engine import generate
from grip.synth.examples import example_frames
from grip.synth.gates import check_sequence

TINY = SynthConfig(
    name="tiny",
    seed=7,
    sequences=3,
    subjects=2,
    objects=("random_001", "random_004", "box_large"),
    test_objects=(),
    validation_objects=(),
    left_share=0.4,
    bimanual_small_share=0.0,
    workers=1,
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    card = generate(TINY, out, progress=False)
    return out, card


def _sequences(out):
    return sorted((out / "sequences").rglob("*.h5"))


def _world_hands(body, seq):
    """Both hands' closed surfaces (T, V + 1, 3) from the file's ground-truth fingers."""
    rot = seq.joint_rotations(torch.float64)
    rot = body.set_fingers(rot, axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=torch.float64)))
    poser = body.hand_poser(torch.as_tensor(seq.shape, dtype=torch.float64))
    with torch.no_grad():
        return [s.numpy() for s in poser.surfaces(rot, torch.as_tensor(seq.root_transl))]


def test_every_sequence_is_written_or_named_and_the_card_counts_them(tiny):
    """Each planned job is a file or a named failure (which of them fail depends on the CPU's float paths,
    so only the accounting is asserted, and that most of them are written)."""
    out, card = tiny
    files = _sequences(out)
    planned = {j.sequence_id: "+".join(j.sides) for j in plan(TINY)}
    assert sorted(planned.values()) == ["left", "left+right", "right"]  # one-handed each side, and two hands
    written = {f.stem for f in files}
    assert card["sequences"] == len(files) >= 2, card["failed_sequences"]
    assert written | set(card["failed_sequences"]) == set(planned) and not written & set(card["failed_sequences"])
    assert all(card["failed_sequences"].values())  # a reason for each
    assert card["frames"] == sum(read_sequence(f).n_frames for f in files)
    assert card["hands"] == dict(Counter(planned[s] for s in written))
    assert (out / "card.md").read_text().startswith("# Synthetic dataset card: tiny")
    for f in files:
        seq = read_sequence(f)
        assert 4.0 <= seq.n_frames / seq.fps <= 12.0 and seq.fps == 30.0
        assert seq.hands_gt is not None and seq.contact is not None


def test_the_card_shows_a_contact_sheet_of_each_written_type(tiny):
    """Each grasp type written has its example sheet: a PNG of the sheet's layout (the keyframes, plus the held
    frame turned most when the carry tilts; 3 rows) that shows more than the background, linked from card.md;
    the sheets do not change the config's hash."""
    out, card = tiny
    written = {r["grasp_type"] for r in card["sequences_list"] if r["ok"]}
    assert set(card["grasp_types"]) >= written and written
    for name in written:
        (example,) = card["grasp_types"][name]["examples"]  # card_examples = 1
        assert "error" not in example, example
        (path,) = (out / "sequences").rglob(f"{example['sequence']}.h5")
        seq = read_sequence(path)
        assert seq.object_id == example["object"]
        frames = example_frames(seq)
        assert set(keyframes(seq.phase, seq.n_frames)) <= set(frames) and len(frames) <= 6
        *_, size = sheet_layout(len(frames), (640, 480))
        image = np.asarray(Image.open(out / example["png"]).convert("RGB"))
        assert image.shape == (size[1], size[0], 3)
        assert image.reshape(-1, 3).std(0).min() > 10  # body, hands and object drawn, not one flat colour
        assert f"]({example['png']})" in (out / "card.md").read_text()
    assert dataclasses.replace(TINY, card_examples=0).digest() == TINY.digest()
    with pytest.raises(SynthConfigError, match="card_examples"):
        validate(dataclasses.replace(TINY, card_examples=-1))


def test_the_card_gives_each_types_acceptance_and_contact_and_phase_statistics(tiny):
    """Per type: candidates and accepted grasps add up to the gate counts; mean phase seconds add up to the mean
    sequence length; the contact share is the written sequences' contact frames over their frames."""
    _, card = tiny
    types = card["grasp_types"]
    assert sum(v["candidates"] for v in types.values()) == card["gates"]["candidates"]
    written = [r for r in card["sequences_list"] if r["ok"]]
    for name, v in types.items():
        mine = [r for r in written if r["grasp_type"] == name]
        assert v["acceptance_rate"] == v["accepted"] / v["candidates"] and v["accepted"] >= 1  # a grasp serves many
        mean_seconds = np.mean([r["frames"] for r in mine]) / 30.0
        assert sum(v["mean_phase_seconds"].values()) == pytest.approx(mean_seconds, abs=0.01)
        contact = sum(r["contact_frames"] for r in mine) / sum(r["frames"] for r in mine)
        assert v["contact_share"] == pytest.approx(contact) and 0.2 < contact < 1.0
        assert v["carried_hold_share"] >= TINY.min_hold_share


def test_grasps_in_the_library_passed_the_gates(tiny):
    out, card = tiny
    grasps = [g for f in (out / "grasp_library").glob("*.json") for g in json.loads(f.read_text())["grasps"]]
    assert grasps
    for entry in grasps:
        for hand in entry["hands"].values():
            assert hand["volume_cm3"] <= 1.0 and hand["depth"] <= 0.005
            contact = hand["fingers_in_contact"]
            assert contact[0] and sum(contact[1:]) >= 2
            assert all(hand["hold"].values()) and all(hand["rule"].values())
    assert card["gates"]["passed_hold"] == len(grasps)
    assert 0 < card["gates"]["acceptance_rate"] <= 1


def test_held_frames_really_touch_and_barely_penetrate(tiny, anny):
    """Independent check on the written files: exact distances and the boolean volume mid-carry."""
    out, _ = tiny
    for path in _sequences(out):
        seq = read_sequence(path)
        mesh = load_clean_mesh(path.parent / seq.object_mesh)
        t = int(np.flatnonzero(seq.phase == PHASES.index("manipulation"))[len(seq.phase) // 20])
        obj = solid(np.asarray(mesh.vertices), np.asarray(mesh.faces), "object")
        grasping = seq.provenance["grasping"].split(",")
        for h, verts in enumerate(_world_hands(anny, seq)):
            if ("left", "right")[h] not in grasping:
                continue
            local = (verts[t] - seq.object_transl[t]) @ seq.object_rotation[t]
            sd = exact_signed_distance(
                torch.as_tensor(local), torch.as_tensor(mesh.vertices), torch.as_tensor(mesh.faces)
            ).numpy()
            assert sd.min() > -0.0055  # the 5 mm depth gate, read on the sequence itself
            assert (sd < 0.005).sum() > 20  # many hand vertices at the surface
            faces = np.vstack(anny.hands[h].surface_faces)
            assert intersection_volume(solid(local, faces, "hand"), obj) <= 1.05


def test_phases_open_wider_before_contact_and_again_at_release(tiny, anny):
    out, _ = tiny
    for path in _sequences(out):
        seq = read_sequence(path)
        h = ("left", "right").index(seq.provenance["grasping"].split(",")[0])
        flexion = np.abs(seq.hands_gt[:, h]).sum(axis=(1, 2))  # total finger rotation
        approach = np.flatnonzero(seq.phase == PHASES.index("approach"))
        grasp = np.flatnonzero(seq.phase == PHASES.index("grasp"))
        held = np.flatnonzero(seq.phase == PHASES.index("manipulation"))
        release = np.flatnonzero(seq.phase == PHASES.index("release"))
        assert flexion[approach[-1]] < flexion[held].min() - 0.1  # open wider than the grasp before contact
        assert flexion[grasp[0]] < flexion[grasp[-1]]  # fingers close during the grasp phase
        assert flexion[release[-1]] < flexion[held].min() - 0.1  # and open again when releasing
        assert seq.contact[held, h].mean() > 0.95


def test_the_object_never_moves_without_a_hand_in_contact(tiny):
    out, card = tiny
    assert card["moved_without_contact_frames"] == 0
    for path in _sequences(out):
        seq = read_sequence(path)
        moved = np.linalg.norm(np.diff(seq.object_transl, axis=0), axis=1) > 1e-7
        turned = np.abs(np.diff(seq.object_rotation, axis=0)).max(axis=(1, 2)) > 1e-7
        moving = np.flatnonzero(moved | turned) + 1
        assert moving.size > 0 and seq.contact[moving].any(axis=1).all()
        assert seq.contact[moving - 1].any(axis=1).all()  # in contact before the move too


def test_carried_frames_hold_in_physics(tiny):
    """The card's physics of carried frames is what the written-frame gate guarantees, sequence by sequence."""
    _, card = tiny
    physics = card["carried_physics"]
    assert physics["checked_frames"] >= card["sequences"] * 4
    for r in card["sequences_list"]:
        if r["ok"]:
            assert r["carried_held"] >= TINY.min_hold_share * r["carried_checked"] > 0
            assert r["rule_passed"] >= TINY.min_rule_share * r["carried_checked"]
    assert physics["hold_share"] >= TINY.min_hold_share


def test_a_written_file_passes_the_gates_again_and_a_broken_one_fails_them(tiny, anny):
    """check_sequence reads the gates from the file alone; moving the object into the hand, or opening the
    fingers, fails the depth or the contact gate."""
    out, _ = tiny
    path = _sequences(out)[0]
    seq = read_sequence(path)
    mesh = path.parent / seq.object_mesh
    again = check_sequence(seq, mesh)
    assert again.ok, again.failures
    assert again.depth_mm <= TINY.grasp.max_depth * 1000 + 0.5 and again.carried_checked > 0
    held = seq.phase == PHASES.index("manipulation")
    h = int(seq.contact[held].mean(0).argmax())
    centre = _world_hands(anny, seq)[h].mean(1)  # (T, 3) the hand's centroid
    pushed = dataclasses.replace(seq, object_transl=seq.object_transl + 0.02 * _unit(centre - seq.object_transl))
    assert any("deep" in f for f in check_sequence(pushed, mesh).failures)
    opened = dataclasses.replace(seq, hands_gt=np.zeros_like(seq.hands_gt))  # flat fingers
    assert any("fingers in contact" in f for f in check_sequence(opened, mesh).failures)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.slow  # regenerates the tiny dataset on 2 workers (about 70 s)
def test_same_seed_same_bytes_whatever_the_workers(tiny, tmp_path):
    out, _ = tiny
    generate(dataclasses.replace(TINY, workers=2), tmp_path, progress=False)
    first, second = _sequences(out), _sequences(tmp_path)
    assert [p.name for p in first] == [p.name for p in second]
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


@pytest.mark.slow  # reruns one object group (about 30 s)
def test_a_stopped_run_resumes_after_its_finished_objects(tiny, tmp_path, monkeypatch):
    out, card = tiny
    shutil.copytree(out, tmp_path / "run")
    (tmp_path / "run" / "progress" / "box_large.json").unlink()  # as if stopped before that object finished
    for path in (tmp_path / "run").rglob("box_large*.h5"):
        path.unlink()
    ran = []
    real = engine.run_object
    monkeypatch.setattr(engine, "run_object", lambda args: ran.append(args[0]) or real(args))
    again = generate(TINY, tmp_path / "run", progress=False)
    assert ran == ["box_large"] and again["sequences"] == card["sequences"]
    for a, b in zip(_sequences(out), _sequences(tmp_path / "run"), strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_finished_run_resumed_generates_nothing_and_says_so(tiny, tmp_path):
    out, card = tiny
    shutil.copytree(out, tmp_path / "run")
    again = generate(TINY, tmp_path / "run", progress=False)
    assert again["resumed_sequences"] == len(card["sequences_list"]) and again["frames"] == card["frames"]
    assert again["frames_per_second_generated"] == 0.0 and card["resumed_sequences"] == 0


def test_bad_configs_are_refused_clearly(tmp_path):
    with pytest.raises(SynthConfigError, match=r"unknown object.*no_such_thing"):
        generate(dataclasses.replace(TINY, objects=("no_such_thing",)), tmp_path, progress=False)
    path = tmp_path / "bad.yaml"
    path.write_text("motion:\n  table_height: [1.6, 1.8]\n")
    with pytest.raises(SynthConfigError, match="table_height"):
        load_config(path)
    path.write_text("sequencs: 3\n")
    with pytest.raises(SynthConfigError, match="unknown synth config keys"):
        load_config(path)
    path.write_text("phenotype:\n  height: [0.2, 1.4]\n")
    with pytest.raises(SynthConfigError, match=r"phenotype\.height"):
        load_config(path)


def test_the_shipped_object_split_is_the_configs_split():
    """config/synth/train_split.json (what the default weights were trained on) is what the config computes."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    shipped = json.loads((root / "config" / "synth" / "train_split.json").read_text())
    config = load_config(root / shipped["config"])
    assert shipped["config_hash"] == config.digest()
    computed = splits(config)
    for split, objects in shipped["objects"].items():
        assert objects == sorted(o for o, v in computed.items() if v == split)
    assert not set(shipped["objects"]["test"]) & set(shipped["objects"]["train"])


def test_an_extension_batch_plans_exactly_the_jobs_a_longer_run_adds():
    """first_sequence: N gives jobs N.. of the longer config: same ids, objects, subjects, sides and splits."""

    base = dataclasses.replace(TINY, objects=(), random_objects=30, sequences=20)
    longer = dataclasses.replace(base, sequences=50)
    extension = dataclasses.replace(longer, first_sequence=20)
    assert plan(extension) == plan(longer)[20:]
    assert not {j.sequence_id for j in plan(base)} & {j.sequence_id for j in plan(extension)}
    assert splits(extension) == splits(base)
    with pytest.raises(SynthConfigError, match="first_sequence"):
        synth_config.validate(dataclasses.replace(base, first_sequence=20))


def test_fingers_adjust_while_held_and_only_they_differ(tiny, tmp_path):
    """A run asking every job for a lift: each written sequence with the adjustment is the static run's file
    (same grasp: same attempts) but for one hand's spare finger, inside the carried hold; its changed frames
    passed the 1 s hold, and the gates find them again in the file."""
    out, card = tiny
    lifted = generate(dataclasses.replace(TINY, finger_adjustments=(("lift", 1.0),)), tmp_path, progress=False)
    static = {r["sequence_id"]: r for r in card["sequences_list"]}
    compared = 0
    for r in lifted["sequences_list"]:
        if not (r["ok"] and r["adjusted"] and static[r["sequence_id"]]["ok"]):
            continue
        assert r["adjusted_checked"] >= 1 and r["adjusted_held"] == r["adjusted_checked"]
        if r["attempts"] != static[r["sequence_id"]]["attempts"]:
            continue
        (a,) = (out / "sequences").rglob(f"{r['sequence_id']}.h5")
        (b,) = tmp_path.glob(f"sequences/*/{r['sequence_id']}.h5")
        before, after = read_sequence(a), read_sequence(b)
        for name in ("pose", "root_orient", "root_transl", "object_rotation", "object_transl", "phase"):
            np.testing.assert_array_equal(getattr(before, name), getattr(after, name), err_msg=name)
        differ = np.argwhere(np.abs(after.hands_gt - before.hands_gt).max(-1) > 0)  # (frame, hand, joint)
        assert len({(h, j // 3) for _, h, j in differ}) == 1  # one finger of one hand
        held = np.flatnonzero(before.phase == PHASES.index("manipulation"))
        assert set(differ[:, 0]) <= set(held)
        assert after.provenance["finger_adjustment"].startswith("lift: ")
        again = check_sequence(after, b.parent / after.object_mesh)
        assert again.ok and again.adjusted_checked == r["adjusted_checked"], again.failures
        compared += 1
    assert compared >= 1, lifted["sequences_list"]
    summary = lifted["finger_adjustments"]["lift"]
    assert summary["planned"] == 3 and summary["frames_held"] == summary["frames_checked"] >= 1
    (example,) = summary["examples"]
    frames = example_frames(read_sequence(next(tmp_path.glob(f"sequences/*/{example['sequence']}.h5"))))
    assert len(frames) >= 5 and (tmp_path / example["png"]).is_file()  # the change frame is a column
