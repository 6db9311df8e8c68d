"""The few open-loop figures training reports: minADE over modes and the constant-velocity baseline.

Waypoints are 5 Hz from 0.2 s, so the first ``round(seconds * 5)`` steps cover ``seconds``.
"""

from __future__ import annotations

import numpy as np

STEP_S = 0.2


def steps_for(seconds: float) -> int:
    return int(round(seconds / STEP_S))


def min_ade(modes: np.ndarray, gt: np.ndarray, valid: np.ndarray, seconds: float = 1.0) -> np.ndarray:
    """Per sample, the smallest average displacement (m) over the modes within ``seconds``.

    modes (B, M, >=S, >=2), gt (B, >=S, >=2), valid (B, >=S) bool -> (B,) float64
    (NaN for a sample with no valid step in that span). Displacement in x, y.
    """
    s = steps_for(seconds)
    m = np.asarray(modes, np.float64)[:, :, :s, :2]
    g = np.asarray(gt, np.float64)[:, None, :s, :2]
    v = np.asarray(valid, bool)[:, :s]
    d = np.linalg.norm(m - g, axis=-1)  # (B, M, S)
    n = v.sum(1)
    ade = (d * v[:, None, :]).sum(-1) / np.maximum(n, 1)[:, None]
    out = ade.min(1)
    out[n == 0] = np.nan
    return out


def constant_velocity(ego_now: np.ndarray, steps: int = 40) -> np.ndarray:
    """The constant-velocity prediction from the current [v, w, ...] (B, >=2): (B, 1, steps, 3).

    x = v t along the current heading, y = 0, psi = w t (t = 0.2 k s).
    """
    e = np.asarray(ego_now, np.float64)
    t = STEP_S * np.arange(1, steps + 1)[None, :]
    v, w = e[:, 0:1], e[:, 1:2]
    out = np.stack([v * t, np.zeros_like(v * t), w * t], -1)
    return out[:, None].astype(np.float32)


__all__ = ["STEP_S", "constant_velocity", "min_ade", "steps_for"]
