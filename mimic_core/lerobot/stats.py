"""Feature statistics as LeRobot keeps them (``meta/stats.json`` and the episodes' ``stats/...`` columns).

Per feature: ``min``, ``max``, ``mean``, ``std`` (population), ``count`` ([N]) and the quantiles ``q01``,
``q10``, ``q50``, ``q90``, ``q99``, each over the frames, one value per dimension. Images are per channel,
scaled to [0, 1], shape (3, 1, 1). The dataset's stats aggregate the episodes' as LeRobot's
``aggregate_stats`` does: min of the minima, max of the maxima, count-weighted mean, pooled variance, and the
count-weighted mean of the episodes' quantiles.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mimic_core.lerobot.format import QUANTILES

Stats = dict[str, np.ndarray]
#: frames of an episode its image stats are taken over, and the largest side they are taken at
IMAGE_SAMPLES = 100
IMAGE_SIDE = 160


def feature_stats(values: np.ndarray) -> Stats:
    """Stats of one feature over N frames: ``values`` (N, D) or (N,) (a (1,)-shaped feature)."""
    a = np.asarray(values, np.float64)
    if a.ndim == 1:
        a = a[:, None]
    out: Stats = {
        "min": a.min(0),
        "max": a.max(0),
        "mean": a.mean(0),
        "std": a.std(0),
        "count": np.array([a.shape[0]], np.int64),
    }
    for q, v in zip(QUANTILES, np.quantile(a, QUANTILES, axis=0), strict=True):
        out[f"q{round(q * 100):02d}"] = v
    return out


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel stats of RGB frames (N, H, W, 3) uint8, in [0, 1], each (3, 1, 1); count is N.

    As LeRobot's ``sample_images``, over at most :data:`IMAGE_SAMPLES` frames spread over the episode, every
    k-th pixel each way where a side exceeds :data:`IMAGE_SIDE` pixels."""
    frames = np.asarray(frames)
    n = int(frames.shape[0])
    pick = np.unique(np.round(np.linspace(0, n - 1, min(n, IMAGE_SAMPLES))).astype(int))
    step = max(1, max(frames.shape[1:3]) // IMAGE_SIDE)
    a = frames[pick, ::step, ::step].reshape(-1, 3)
    st = feature_stats(a.astype(np.float32) / 255.0)
    out = {k: v.reshape(3, 1, 1) for k, v in st.items() if k != "count"}
    out["count"] = np.array([n], np.int64)
    return out


def aggregate(stats: Sequence[Stats]) -> Stats:
    """The stats of the union of the frames the ``stats`` (one per episode) were taken over."""
    counts = np.array([float(s["count"][0]) for s in stats])
    total = counts.sum()
    shape = (-1,) + (1,) * (np.asarray(stats[0]["mean"]).ndim)
    w = counts.reshape(shape)
    means = np.stack([s["mean"] for s in stats])
    mean = (means * w).sum(0) / total
    var = ((np.stack([s["std"] for s in stats]) ** 2 + (means - mean) ** 2) * w).sum(0) / total
    out: Stats = {
        "min": np.min(np.stack([s["min"] for s in stats]), 0),
        "max": np.max(np.stack([s["max"] for s in stats]), 0),
        "mean": mean,
        "std": np.sqrt(var),
        "count": np.array([int(total)], np.int64),
    }
    for k in stats[0]:
        if k.startswith("q"):
            out[k] = (np.stack([s[k] for s in stats]) * w).sum(0) / total
    return out


def to_json(stats: Stats) -> dict[str, list]:
    """One feature's stats as JSON lists (nested for images)."""
    return {k: np.asarray(v).tolist() for k, v in stats.items()}
