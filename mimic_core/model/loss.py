"""The MIMIC training loss.

Per decoder layer, for each horizon h (I, S, M, L of T_h steps):

- the positive mode: the anchor whose point at the sample's *reference step* is
  nearest (x, y) to the ground truth there. The reference step is the horizon's
  endpoint, or the last valid step inside the horizon when the log ends before
  it; a sample with no valid step inside the horizon is left out of that
  horizon's terms.
- regression: smooth L1 (``smooth_l1_beta``) between the positive mode's
  predicted trajectory and the ground truth over the valid steps, on x, y (m)
  and psi (rad, the difference wrapped to [-pi, pi]); mean over valid
  elements per sample.
- score: BCE with logits, target 1 for the positive anchor and 0 for the
  others, summed over the K anchors; weighted by ``score_loss_weight``
  (lambda).

Plus the query-free regression (same smooth L1 over the first ``qf_steps``).
Only the heads in ``config.loss_heads`` enter the loss (all five by default;
the head ablation trains a subset).
Per-sample terms are averaged with the catalog's sample weights over the
samples included; the layer total is ``sum_h (reg_h + lambda * bce_h) + qf``,
and the loss is the mean of the layer totals.

The regression baselines (``config.architecture`` ``vint`` or ``citywalker``)
have their own loss, :func:`mimic_core.model.regression.regression_loss`;
:func:`policy_loss` hands their outputs to it.

A perfect prediction (trajectories equal to the ground truth, logits at +inf
for the positive and -inf elsewhere, in practice +/-1e4) gives exactly 0.
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

from .anchors import Anchors
from .config import HEAD_NAMES, ModelConfig
from .decoder import PolicyOutput, anchor_trajectories


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def reference_steps(valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``valid (B, T_i)`` -> (index of the last valid step (B,) long, any valid (B,) bool)."""
    steps = valid.shape[1]
    idx = torch.arange(steps, device=valid.device).expand_as(valid)
    last = torch.where(valid, idx, torch.full_like(idx, -1)).amax(dim=1)
    return last.clamp(min=0), last >= 0


def positive_modes(
    anchors: torch.Tensor, future: torch.Tensor, valid: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The positive anchor per sample for one horizon.

    anchors (K, T_i, 3); future (B, >=T_i, 3); valid (B, >=T_i) bool ->
    (anchor index (B,) long, included (B,) bool). Distance in x, y at the
    reference step (the endpoint or the last valid step before it).
    """
    steps = anchors.shape[1]
    ref, included = reference_steps(valid[:, :steps])
    gt = future[torch.arange(future.shape[0], device=future.device), ref, :2]  # (B, 2)
    anchor_pts = anchors[:, :, :2].permute(1, 0, 2)[ref]  # (B, K, 2)
    dist = (anchor_pts - gt.unsqueeze(1)).square().sum(-1)
    return dist.argmin(dim=1), included


def trajectory_error(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor, beta: float) -> torch.Tensor:
    """Smooth L1 per sample: pred (..., B, T_i, 3), gt (B, T_i, 3), valid (B, T_i) -> (..., B) mean over
    valid x, y, psi (leading dims of ``pred``, e.g. decoder layers, share the ground truth).
    Samples with no valid step get 0."""
    diff = torch.cat([pred[..., :2] - gt[..., :2], wrap_angle(pred[..., 2:] - gt[..., 2:])], dim=-1)
    per = F.smooth_l1_loss(diff, torch.zeros_like(diff), reduction="none", beta=beta) if beta > 0 else diff.abs()
    mask = valid.unsqueeze(-1).to(per.dtype)
    return (per * mask).sum(dim=(-2, -1)) / (3.0 * valid.sum(dim=1).clamp(min=1).to(per.dtype))


def weighted_mean(values: torch.Tensor, weight: torch.Tensor, included: torch.Tensor) -> torch.Tensor:
    """Sum(w * v) / sum(w) over included samples: values (..., B), weight and included (B,) -> (...);
    0 (with a gradient path) when none is included."""
    w = weight * included.to(weight.dtype)
    total = w.sum()
    return (values * w).sum(dim=-1) / total.clamp(min=1e-12)


def loss_targets(batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A batch's ``future`` (B, T, 3), ``valid`` (B, T) bool and per-sample ``weight`` (B,) in the
    future's dtype (1 where the batch carries none)."""
    future = batch["future"]
    weight = batch.get("weight")
    if weight is None:
        weight = torch.ones(future.shape[0], dtype=future.dtype, device=future.device)
    return future, batch["valid"].to(torch.bool), weight.to(future.dtype)


def head_terms(
    output: PolicyOutput,
    name: str,
    anchors: torch.Tensor,
    future: torch.Tensor,
    valid: torch.Tensor,
    weight: torch.Tensor,
    beta: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One anchor head's regression and score terms, every decoder layer at once: anchors (K, T_i, 3),
    future (B, T, 3), valid (B, T), weight (B,) -> (reg (L,), bce (L,)) for the L layers."""
    steps = anchors.shape[1]
    pos, included = positive_modes(anchors, future, valid)
    pred = torch.stack([anchor_trajectories(layer, name, pos) for layer in output.layers])  # (L, B, T_i, 3)
    reg = weighted_mean(trajectory_error(pred, future[:, :steps], valid[:, :steps], beta), weight, included)
    logits = torch.stack([layer.scores[name] for layer in output.layers])  # (L, B, K)
    target = F.one_hot(pos, logits.shape[-1]).to(logits.dtype).expand_as(logits)
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none").sum(dim=-1)  # (L, B)
    return reg, weighted_mean(bce, weight, included)


def policy_loss(
    output: PolicyOutput, batch: dict[str, torch.Tensor], anchors: Anchors, config: ModelConfig
) -> tuple[torch.Tensor, dict[str, float]]:
    """``(loss scalar, parts)``; parts: ``reg_<h>``, ``bce_<h>`` per head, ``qf``, ``loss``, each
    averaged over layers, and ``loss_last`` (the last layer's total) as floats.

    Each head's terms are computed for all layers at once (:func:`head_terms`); where the layers'
    trajectories are :class:`~.decoder.HeadTrajectories` only the positive anchors' are computed."""
    if config.architecture != "mimic":
        from .regression import regression_loss

        return regression_loss(output, batch, config)
    future, valid, weight = loss_targets(batch)
    lam = config.score_loss_weight
    beta = config.smooth_l1_beta
    n = len(output.layers)

    totals = torch.zeros(n, dtype=future.dtype, device=future.device)  # (L,) per-layer totals
    terms: dict[str, torch.Tensor] = {}  # (L,) per-layer terms, for the parts
    for name in (h for h in HEAD_NAMES if h in config.loss_heads):
        reg, bce = head_terms(output, name, anchors[name].to(future.device), future, valid, weight, beta)
        totals = totals + reg + lam * bce
        terms[f"reg_{name}"], terms[f"bce_{name}"] = reg, bce
    if "QF" in config.loss_heads:
        qf_steps = config.qf_steps
        qf_valid = valid[:, :qf_steps]
        qf_pred = torch.stack([layer.qf for layer in output.layers])  # (L, B, qf_steps, 3)
        qf = weighted_mean(trajectory_error(qf_pred, future[:, :qf_steps], qf_valid, beta), weight, qf_valid.any(dim=1))
        totals = totals + qf
        terms["qf"] = qf
    loss = totals.mean()
    # one conversion to floats for every part
    names = list(terms)
    values = torch.stack([*(terms[k].detach().mean() for k in names), loss.detach(), totals[-1].detach()]).tolist()
    parts = dict(zip(names, values[: len(names)]))
    parts["loss"], parts["loss_last"] = values[-2], values[-1]
    return loss, parts
