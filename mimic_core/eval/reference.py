"""A plain-Python reference of the metrics in :mod:`mimic_core.eval.metrics`, one sample at a time.

Written from the definitions (metrics' module docstring) without numpy, so
that the vectorised code has an independent check (tests, and the benchmark's
reference timing). Slow: for checks, not for use.

A sample is a dict: ``modes`` a list of (score, traj) with traj a list of
[x, y, psi] steps, ``gt`` a list of 40 [x, y, psi], ``valid`` a list of 40
bools, ``behavior`` a str.
"""

from __future__ import annotations

import math

ONE_S = 4
RADIUS_M = 1.0


def _err(p, g) -> float:
    return math.hypot(p[0] - g[0], p[1] - g[1])


def _nan_mean(values) -> float:
    vals = [v for v in values if v == v]
    return sum(vals) / len(vals) if vals else float("nan")


def sample_metrics(sample: dict) -> dict:
    """minADE_1s, minFDE_1s, L2_{1,2,4,8}s (where the modes are long enough), the TP flags in mode order."""
    gt, valid, modes = sample["gt"], sample["valid"], sample["modes"]
    ades, fdes = [], []
    for _score, traj in modes:
        steps = [k for k in range(ONE_S + 1) if valid[k]]
        if steps:
            ades.append(sum(_err(traj[k], gt[k]) for k in steps) / len(steps))
        if valid[ONE_S]:
            fdes.append(_err(traj[ONE_S], gt[ONE_S]))
    out = {"minADE_1s": min(ades) if ades else float("nan"), "minFDE_1s": min(fdes) if fdes else float("nan")}
    best = None
    for i, (score, _traj) in enumerate(modes):
        if best is None or score > modes[best][0]:
            best = i
    length = len(modes[0][1]) if modes else 0
    for t in (1, 2, 4, 8):
        k = 5 * t - 1
        if k < length:
            out[f"L2_{t}s"] = _err(modes[best][1][k], gt[k]) if valid[k] else float("nan")
    # true positive: the first hit in descending score order (ties: earlier mode first)
    ranked = sorted(range(len(modes)), key=lambda i: -modes[i][0])
    tp = [False] * len(modes)
    if valid[ONE_S]:
        for i in ranked:
            if _err(modes[i][1][ONE_S], gt[ONE_S]) <= RADIUS_M:
                tp[i] = True
                break
    out["tp"] = tp
    out["eligible"] = bool(valid[ONE_S])
    return out


def average_precision(pairs: list[tuple[float, bool]], n_positives: int) -> float:
    """VOC-2010 all-point AP with precision/recall taken at each distinct score."""
    if n_positives == 0:
        return float("nan")
    pairs = sorted(pairs, key=lambda p: -p[0])
    points = []  # (recall, precision) at the end of each run of equal scores
    tp = fp = 0
    for i, (score, is_tp) in enumerate(pairs):
        tp += is_tp
        fp += not is_tp
        if i + 1 == len(pairs) or pairs[i + 1][0] != score:
            points.append((tp / n_positives, tp / (tp + fp)))
    ap, prev_recall = 0.0, 0.0
    for i, (recall, _precision) in enumerate(points):
        ap += (recall - prev_recall) * max(p for _r, p in points[i:])
        prev_recall = recall
    return ap


def evaluate(samples: list[dict]) -> dict:
    """The metrics over all samples: means of the per-sample values and mAP over the classes present."""
    per = [sample_metrics(s) for s in samples]
    out = {"samples": len(samples)}
    for name in ("minADE_1s", "minFDE_1s"):
        out[name] = _nan_mean(p[name] for p in per)
    pairs: dict[str, list] = {}
    positives: dict[str, int] = {}
    for s, p in zip(samples, per):
        if not p["eligible"]:
            continue
        cls = s["behavior"]
        positives[cls] = positives.get(cls, 0) + 1
        ranked = sorted(range(len(s["modes"])), key=lambda i: -s["modes"][i][0])
        pairs.setdefault(cls, []).extend((s["modes"][i][0], p["tp"][i]) for i in ranked)
    aps = [average_precision(pairs[c], positives[c]) for c in sorted(positives)]
    out["mAP"] = sum(aps) / len(aps) if aps else float("nan")
    for t in (1, 2, 4, 8):
        name = f"L2_{t}s"
        if per and name in per[0]:
            out[name] = _nan_mean(p[name] for p in per)
    return out
