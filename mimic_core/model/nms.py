"""Greedy non-maximum suppression on trajectory endpoints (fixed output size).

Repeatedly take the best-scoring remaining mode and suppress every mode whose
endpoint lies within ``threshold_m`` of its endpoint. When fewer than ``m``
modes survive, the rest are filled with the best suppressed ones, so the
output always has ``m`` modes (a fixed shape for batching and ONNX).

Branch-free: each of the ``m`` rounds is an argmax over a key that ranks
unsuppressed modes above suppressed ones above taken ones, so the same code
runs batched in PyTorch and exports to ONNX as plain ops.

Default threshold 2 m (``ModelConfig.nms_threshold_m``): final modes come from
head L (8 s). A sidewalk robot at ~1.2 m/s covers ~10 m in 8 s, and 64
K-means anchors spread over that fan leave neighbouring endpoints ~1-1.5 m
apart; 2 m removes those near-duplicates while six distinct modes (straight,
slight and sharp turns either way, slowing) still fit inside the fan.
"""

from __future__ import annotations

import torch


def greedy_nms(endpoints: torch.Tensor, scores: torch.Tensor, m: int, threshold_m: float) -> torch.Tensor:
    """``endpoints (B, K, 2)`` m, ``scores (B, K)`` in [0, 1] -> chosen indices ``(B, m)`` long,
    best first."""
    b, k = scores.shape
    diff = endpoints.unsqueeze(2) - endpoints.unsqueeze(1)  # (B, K, K, 2)
    close = diff.square().sum(-1) <= threshold_m * threshold_m
    free = torch.ones_like(scores, dtype=torch.bool)  # not yet suppressed
    taken = torch.zeros_like(free)
    rows = torch.arange(b, device=scores.device)
    chosen = []
    for _ in range(m):
        # free: score + 2 in [2, 3]; suppressed: score in [0, 1]; taken: -1.
        key = torch.where(taken, torch.full_like(scores, -1.0), scores + 2.0 * free.to(scores.dtype))
        idx = key.argmax(dim=1)
        chosen.append(idx)
        taken = taken | (torch.arange(k, device=scores.device).unsqueeze(0) == idx.unsqueeze(1))
        free = free & ~close[rows, idx]
    return torch.stack(chosen, dim=1)
