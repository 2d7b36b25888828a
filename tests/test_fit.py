"""The skeleton fit's joint offsets: a target placed at a constant offset from Anny's joint is matched by the
joint plus a fitted offset (``JointMap.offsets``), against a geometric truth built from Anny's own motion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from grip.data.fit import FitConfig, _world_frames, fit_joints
from grip.data.joint_maps import load_joint_map
from tests.adapters.test_mogaze import anny_motion

SHAPE = np.array([0.3, 0.5, 0.5, 0.5, 0.7, 0.4])


def offset_targets(anny, fit_map, offsets: np.ndarray, n_frames: int = 16) -> np.ndarray:
    """(T, K, 3) targets: each map joint of a known Anny motion plus its (K, 3) offset turned by its joint."""
    rotvec, translation = anny_motion(anny, n_frames)
    frames = _world_frames(anny, SHAPE, rotvec, translation)[:, [anny.joint_names.index(j) for j in fit_map.joints]]
    frames = frames.numpy()
    return frames[..., :3, 3] + np.einsum("tkab,kb->tka", frames[..., :3, :3], offsets)


@pytest.fixture(scope="module")
def shifted(anny):
    """The smplh52 map, its true offsets (40-60 mm on the map's offset targets, zero elsewhere) and targets."""
    fit_map = load_joint_map("smplh52", anny.joint_names).fit
    assert {"pelvis", "neck", "head", "left_hip"} <= set(fit_map.offsets)
    rng = np.random.default_rng(3)
    offsets = np.zeros((len(fit_map.names), 3))
    for name in fit_map.offsets:
        direction = rng.normal(size=3)
        offsets[fit_map.index(name)] = direction / np.linalg.norm(direction) * rng.uniform(0.04, 0.06)
    return fit_map, offsets, offset_targets(anny, fit_map, offsets)


ARMS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")


def test_fitted_offsets_match_a_skeleton_that_places_the_trunk_elsewhere(anny, shifted):
    """Every target matched (the offset ones by joint + offset), the arms as if there were no offsets. The offsets
    themselves are not unique (the root's and the trunk's can trade with the phenotype): what counts is the match."""
    fit_map, _, targets = shifted
    fit = fit_joints(anny, targets, fit_map, FitConfig())
    assert fit.max_error_mm < 4.0 and fit.mean_error_mm < 1.0, fit.joint_error_mm
    assert max(fit.joint_error_mm[name] for name in ARMS) < 1.0, fit.joint_error_mm
    assert set(fit.offset_mm) == set(fit_map.offsets) and min(fit.offset_mm.values()) > 5.0, fit.offset_mm
    others = [k for k, name in enumerate(fit_map.names) if name not in fit_map.offsets]
    assert not fit.offsets[others].any()  # only the listed targets get an offset


def test_without_offsets_the_same_skeleton_bends_the_trunk_and_pulls_the_arms(anny, shifted):
    fit_map, _, targets = shifted
    plain = fit_joints(anny, targets, dataclasses.replace(fit_map, offsets=()), FitConfig())
    assert np.mean([plain.joint_error_mm[name] for name in fit_map.offsets]) > 10.0, plain.joint_error_mm
    assert np.mean([plain.joint_error_mm[name] for name in ARMS]) > 1.5, plain.joint_error_mm
    assert not plain.offset_mm and not plain.offsets.any()


def test_offsets_on_a_skeleton_that_has_none_keep_the_match(anny):
    """Zero true offsets, offsets fitted: every target still matched and the arms exactly. (The offsets may take
    up to about a centimetre from the phenotype: with the trunk matched up to an offset, the arms, legs and hands
    fix the phenotype; measured 11.6 mm at most here.)"""
    fit_map = load_joint_map("smplh52", anny.joint_names).fit
    targets = offset_targets(anny, fit_map, np.zeros((len(fit_map.names), 3)), n_frames=10)
    fit = fit_joints(anny, targets, fit_map, FitConfig(shape_frames=10))
    assert fit.max_error_mm < 3.0 and fit.mean_error_mm < 0.5, fit.joint_error_mm
    assert max(fit.joint_error_mm[name] for name in ARMS) < 0.5, fit.joint_error_mm
