"""Training losses of CNet, RNet and ANet.

Hand terms (CNet and RNet), on both hands, with the canonical hand of ``handfk`` (wrist frame):

* rotation: mean squared error of the 3 x 3 rotation matrices, weight 20 on epoch 0, annealed
  linearly to 0 at epoch ``rotation_anneal_epochs`` (10) and 0 after: it anchors the early
  epochs, then the vertex terms, which measure what is seen, take over;
* vertex: L1 over the 99 samples and the 16 joints, metres, weight 100 (an L1 in cm);
* contact vertex: L1 over the 99 samples weighted by exp(-50 max(d_gt, 0)) (d_gt: signed
  distance of the ground-truth sample to the object), weight 100: errors at contact count most;
* proximity (CNet only): L1 between the proximity head and exp(-50 max(d_gt, 0)), weight 1.
  The paper also takes this term "from the predicted mesh"; that needs the object's distance
  field inside the loop, which the shards do not carry, so the contact-weighted vertex term
  stands in for it;
* output consistency (CNet ``consistency="output"`` only): L1 between the predicted and the
  true frame-to-frame motion (t -> t+1) of the canonical points, weight 100.

RNet's target blends ground truth and RNet's INPUT hands (CNet's output, or the perturbed ground
truth of the augmented samples) per hand with w = sigmoid(100 (0.1 - min_i d_gt,i)) (min over the
hand's 99 ground-truth samples): near the object the target is the ground truth, far from it
the input itself, so RNet learns to leave far hands alone. The blend is taken on the 6D (the
first two matrix columns) and decoded with Gram-Schmidt, the project's one 6D convention; RNet
has no proximity head, so it has no proximity term.

ANet: mean squared error of the rotation matrices of the denoised arm joints over its frames
(weight ``arm_weight``, not annealed: it is ANet's only term).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from grip.geometry.rotations import sixd_to_matrix
from grip.models.cnet import CNetOutput
from grip.models.handfk import CanonicalHand


@dataclass(frozen=True)
class LossConfig:
    """Weights and schedule of the losses (see the module docstring)."""

    rotation_weight: float = 20.0
    rotation_anneal_epochs: int = 10
    vertex_weight: float = 100.0
    contact_vertex_weight: float = 100.0
    proximity_weight: float = 1.0
    consistency_weight: float = 100.0
    blend_sharpness: float = 100.0
    blend_distance: float = 0.1
    arm_weight: float = 100.0


def rotation_weight(config: LossConfig, epoch: int) -> float:
    """The annealed rotation weight of ``epoch`` (0-based): linear from full to 0."""
    if config.rotation_anneal_epochs <= 0:
        return config.rotation_weight
    return config.rotation_weight * max(0.0, 1.0 - epoch / config.rotation_anneal_epochs)


def contact_weight(signed_distance: torch.Tensor, proximity_weight: float) -> torch.Tensor:
    """exp(-w max(d, 0)), the proximity sensor's transform of signed distances (any shape)."""
    return torch.exp(-proximity_weight * signed_distance.clamp_min(0))


@dataclass
class HandTerms:
    """Unweighted hand terms (scalars) and the predicted/target canonical points they came from."""

    rotation: torch.Tensor
    vertex: torch.Tensor
    contact_vertex: torch.Tensor
    pred_samples: torch.Tensor
    target_samples: torch.Tensor
    pred_points: torch.Tensor
    target_points: torch.Tensor


def hand_terms(
    hand: CanonicalHand, pred: torch.Tensor, target: torch.Tensor, gt_sd: torch.Tensor, proximity_weight: float
) -> HandTerms:
    """Rotation, vertex and contact-vertex terms.

    Args:
        pred, target: (N, 2, 15, 3, 3) rotation matrices (target without gradient).
        gt_sd: (N, 2, 99) signed distances of the ground-truth samples.
    """
    pred_samples, pred_joints = hand(pred)
    with torch.no_grad():
        target_samples, target_joints = hand(target)
    pred_points = torch.cat([pred_samples, pred_joints], dim=2)
    target_points = torch.cat([target_samples, target_joints], dim=2)
    weight = contact_weight(gt_sd, proximity_weight)[..., None]
    return HandTerms(
        rotation=(pred - target).square().mean(),
        vertex=(pred_points - target_points).abs().mean(),
        contact_vertex=(weight * (pred_samples - target_samples)).abs().mean(),
        pred_samples=pred_samples,
        target_samples=target_samples,
        pred_points=pred_points,
        target_points=target_points,
    )


def vertex_error_mm(pred_samples: torch.Tensor, target_samples: torch.Tensor) -> torch.Tensor:
    """(..., 3) x (..., 3) -> mean Euclidean distance in mm (the validation metric, MPVPE on the samples)."""
    return (pred_samples - target_samples).norm(dim=-1).mean() * 1000.0


def _combine(terms: dict[str, torch.Tensor], weights: dict[str, float]) -> tuple[torch.Tensor, dict[str, float]]:
    total = sum(weights[name] * value for name, value in terms.items())
    logged = {name: float(value.detach()) for name, value in terms.items()}
    logged["loss"] = float(total.detach())
    return total, logged


def cnet_loss(
    out: CNetOutput,
    target_rot6d: torch.Tensor,
    gt_sd: torch.Tensor,
    hand: CanonicalHand,
    config: LossConfig,
    epoch: int,
    proximity_weight: float,
    output_consistency: bool,
) -> tuple[torch.Tensor, dict[str, float], torch.Tensor]:
    """CNet's loss over both frames.

    Args:
        out: the network's output (rot6d (B, 2, 2, 15, 6), proximity (B, 2, 2, 99)).
        target_rot6d: (B, 2 frames, 2, 15, 6) ground-truth hands; gt_sd: (B, 2, 2, 99).
        proximity_weight: the sensor's w (50).
        output_consistency: add the output-space consistency term.
    Returns:
        total loss, logged terms, and the vertex error (mm) of frame t.
    """
    batch = out.rot6d.shape[0]
    pred = sixd_to_matrix(out.rot6d.flatten(0, 1))
    target = sixd_to_matrix(target_rot6d.flatten(0, 1))
    terms = hand_terms(hand, pred, target, gt_sd.flatten(0, 1), proximity_weight)
    values = {
        "rotation": terms.rotation,
        "vertex": terms.vertex,
        "contact_vertex": terms.contact_vertex,
        "proximity": (out.proximity - contact_weight(gt_sd, proximity_weight)).abs().mean(),
    }
    weights = {
        "rotation": rotation_weight(config, epoch),
        "vertex": config.vertex_weight,
        "contact_vertex": config.contact_vertex_weight,
        "proximity": config.proximity_weight,
    }
    if output_consistency:
        p = terms.pred_points.reshape(batch, 2, *terms.pred_points.shape[1:])
        q = terms.target_points.reshape(batch, 2, *terms.target_points.shape[1:])
        values["consistency"] = ((p[:, 1] - p[:, 0]) - (q[:, 1] - q[:, 0])).abs().mean()
        weights["consistency"] = config.consistency_weight
    total, logged = _combine(values, weights)
    samples = terms.pred_samples.reshape(batch, 2, *terms.pred_samples.shape[1:])[:, 0]
    target_samples = terms.target_samples.reshape(batch, 2, *terms.target_samples.shape[1:])[:, 0]
    return total, logged, vertex_error_mm(samples.detach(), target_samples)


def blend_weight(gt_sd: torch.Tensor, config: LossConfig) -> torch.Tensor:
    """(..., 99) ground-truth sample distances -> (...) w = sigmoid(k (d0 - min d))."""
    return torch.sigmoid(config.blend_sharpness * (config.blend_distance - gt_sd.min(dim=-1).values))


def blended_target(gt_rot6d: torch.Tensor, cnet_rot6d: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """(B, 2, 15, 6) x2, weight (B, 2) -> (B, 2, 15, 3, 3): Gram-Schmidt of w GT + (1 - w) CNet in 6D."""
    w = weight[..., None, None]
    return sixd_to_matrix(w * gt_rot6d + (1 - w) * cnet_rot6d)


def rnet_loss(
    pred_rot6d: torch.Tensor,
    cnet_rot6d: torch.Tensor,
    gt_rot6d: torch.Tensor,
    gt_sd: torch.Tensor,
    hand: CanonicalHand,
    config: LossConfig,
    epoch: int,
    proximity_weight: float,
) -> tuple[torch.Tensor, dict[str, float], torch.Tensor]:
    """RNet's loss against the blended target.

    Args:
        pred_rot6d, cnet_rot6d (its input hands), gt_rot6d: (B, 2, 15, 6); gt_sd: (B, 2, 99).
    Returns:
        total loss, logged terms (with the mean blend weight), vertex error (mm) against the GROUND TRUTH.
    """
    weight = blend_weight(gt_sd, config)
    target = blended_target(gt_rot6d, cnet_rot6d, weight)
    terms = hand_terms(hand, sixd_to_matrix(pred_rot6d), target, gt_sd, proximity_weight)
    values = {"rotation": terms.rotation, "vertex": terms.vertex, "contact_vertex": terms.contact_vertex}
    weights = {
        "rotation": rotation_weight(config, epoch),
        "vertex": config.vertex_weight,
        "contact_vertex": config.contact_vertex_weight,
    }
    total, logged = _combine(values, weights)
    logged["blend"] = float(weight.mean())
    with torch.no_grad():
        gt_samples, _ = hand(sixd_to_matrix(gt_rot6d))
    return total, logged, vertex_error_mm(terms.pred_samples.detach(), gt_samples)


def anet_loss(
    pred: torch.Tensor, target: torch.Tensor, config: LossConfig, joint_weights: torch.Tensor | None = None
) -> tuple[torch.Tensor, dict[str, float], torch.Tensor]:
    """(B, F, K, 3, 3) denoised and ground-truth arm rotations -> loss, logged terms, mean angle error (deg).

    ``joint_weights`` (K,) weigh each joint's squared error (mean 1 keeps the scale; None: uniform)."""
    squared = (pred - target).square().mean(dim=(-1, -2))  # (B, F, K)
    if joint_weights is not None:
        squared = squared * joint_weights.to(squared)
    values = {"arm_rotation": squared.mean()}
    total, logged = _combine(values, {"arm_rotation": config.arm_weight})
    cos = ((pred * target).sum(dim=(-1, -2)) - 1) / 2
    angle = torch.rad2deg(torch.acos(cos.clamp(-1.0, 1.0))).mean()
    return total, logged, angle.detach()
