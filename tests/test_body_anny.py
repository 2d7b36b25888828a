"""Anny backend: its own truths, the packaged hand assets, caches, no network."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from grip.body import hands as hand_assets
from grip.body.anny_backend import ASSET_PATH

REPO = Path(__file__).resolve().parents[1]


def test_identity_pose_reproduces_annys_reference_skeleton(anny):
    """Identity rotations give the reference pose as Anny's own FK defines it ('local-bone-world')."""
    from anny.utils import kinematics

    rest = anny._rest(anny.default_shape())["rest_bone_poses"].double()
    identity = torch.eye(4, dtype=torch.float64).expand_as(rest)
    reference = kinematics.forward_kinematic(
        (anny.model.kinematic_chain_levels, anny.model.kinematic_chain_indices),
        rest,
        identity,
        "local-bone-world",
        anny.model.reference_bone_orientations.double(),
    )[1]
    root = reference[0, 0]
    expected = (torch.linalg.inv(root) @ reference[0])[:, :3, 3]  # our root sits at the origin unrotated
    ours = anny.rig(anny.default_shape()).forward(anny.identity_rotations(1), torch.zeros(1, 3, dtype=torch.float64))
    assert torch.allclose(ours[0, :, :3, 3], expected, atol=1e-10)


def test_root_parameter_is_the_global_transform(anny):
    from grip.geometry.rotations import axis_angle_to_matrix

    rot = anny.identity_rotations(1)
    base = anny.forward(anny.default_shape(), rot, torch.zeros(1, 3, dtype=torch.float64)).vertices[0]
    R = axis_angle_to_matrix(torch.tensor([0.3, -1.2, 0.5], dtype=torch.float64))
    t = torch.tensor([0.5, -0.2, 1.0], dtype=torch.float64)
    rot[0, 0] = R
    moved = anny.forward(anny.default_shape(), rot, t[None]).vertices[0]
    assert torch.allclose(moved, base @ R.T + t, atol=1e-10)


def test_packaged_hand_assets_are_what_the_sampler_builds(anny):
    """Determinism: rebuilding from the model reproduces the committed, versioned asset file."""
    built = anny.build_hand_assets()
    doc = json.loads(ASSET_PATH.read_text())
    assert doc["asset_version"] == hand_assets.ASSET_VERSION and doc["model"] == anny.model_id
    for side, assets in built.items():
        for key, value in assets.items():
            assert np.array_equal(np.asarray(doc["hands"][side][key]), value), (side, key)


def test_asset_file_for_another_model_is_refused(tmp_path, anny):
    path = tmp_path / "hands.json"
    hand_assets.save_assets(path, "some-other-model", anny.n_vertices, anny.build_hand_assets())
    try:
        hand_assets.load_assets(path, anny.model_id, anny.n_vertices)
    except ValueError as exc:
        assert "some-other-model" in str(exc) and str(path) in str(exc)
    else:
        raise AssertionError("a mismatched asset file was accepted")


def test_fingertips_are_the_distal_extremes(anny):
    poser = anny.hand_poser()
    out = anny.forward(anny.default_shape(), anny.identity_rotations(1), torch.zeros(1, 3, dtype=torch.float64))
    pose = poser.pose(anny.identity_rotations(1), torch.zeros(1, 3, dtype=torch.float64))
    for h, hand in enumerate(anny.hands):
        tips = out.vertices[0, hand.fingertip_vertices]
        wrist = pose.joints[0, h, 0]
        distal = pose.joints[0, h, 3::3]  # last joint of each finger
        assert bool(((tips - wrist).norm(dim=-1) > (distal - wrist).norm(dim=-1)).all())
    # the documented default-shape indices (anny 0.6.2)
    assert anny.hands[1].fingertip_vertices[[0, 1, 2, 4]].tolist() == [2664, 1911, 2103, 2487]


def _run(code: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)


def test_cache_dirs_default_to_the_users_cache_and_follow_the_environment(tmp_path):
    """One cache per machine and user (XDG_CACHE_HOME, else ~/.cache), so a new clone reuses its builds."""
    code = (
        "from grip.paths import configure_model_caches; import os; configure_model_caches(); "
        "print(os.environ['ANNY_CACHE_DIR']); print(os.environ['WARP_CACHE_PATH'])"
    )
    unset = ("ANNY_CACHE_DIR", "WARP_CACHE_PATH", "GRIP_CACHE_DIR", "XDG_CACHE_HOME")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    lines = _run(code, env).stdout.split()
    home = Path(env["HOME"]) / ".cache" / "grip"
    assert lines == [str(home / "anny"), str(home / "warp")]
    env["XDG_CACHE_HOME"] = str(tmp_path / "x")
    xdg = tmp_path / "x" / "grip"
    assert _run(code, env).stdout.split() == [str(xdg / "anny"), str(xdg / "warp")]
    env["ANNY_CACHE_DIR"] = str(tmp_path / "a")
    env["GRIP_CACHE_DIR"] = str(tmp_path / "g")
    lines = _run(code, env).stdout.split()
    assert lines == [str(tmp_path / "a"), str(tmp_path / "g" / "warp")]


def test_anny_constructs_and_poses_with_the_network_blocked():
    code = (
        "import socket\n"
        "def refuse(*a, **k):\n    raise RuntimeError('network access attempted')\n"
        "socket.socket.connect = refuse\nsocket.create_connection = refuse\nsocket.getaddrinfo = refuse\n"
        "import torch\nfrom grip.body.anny_backend import AnnyBody\n"
        "b = AnnyBody()\nout = b.forward(b.default_shape(), b.identity_rotations(2), torch.zeros(2, 3))\n"
        "print(tuple(out.vertices.shape))\n"
    )
    result = _run(code, dict(os.environ))
    assert result.returncode == 0, result.stderr[-2000:]
    assert "(2, 13718, 3)" in result.stdout
