"""Open-loop metrics of predicted trajectories against the ground truth (vectorised numpy).

The definitions, each written once here (docs/eval.md repeats them):

- Steps are 5 Hz from 0.2 s: step index ``k`` is ``t = 0.2 (k + 1)`` s, so
  1 s is index 4, 2 s index 9, 4 s index 19, 8 s index 39. Errors are the
  Euclidean distance in the ground plane (x, y; the heading is not scored), m.
- **minADE_1s**: per mode, the mean error over the steps 0.2 ... 1.0 s whose
  ground truth is valid; the minimum over the sample's modes. A sample with no
  valid step in that window is left out.
- **minFDE_1s**: the minimum over modes of the error at 1 s; samples whose 1 s
  ground truth is invalid are left out.
- **L2_Ts** (T = 1, 2, 4, 8): the error at T s of the highest-scoring mode
  (ties: the lower slot, i.e. the lower mode number); samples whose T s ground
  truth is invalid are left out.
- **mAP**: a mode is a hit if its 1 s endpoint lies within 1 m (<= 1 m) of
  the ground truth's. Per sample the modes are taken by descending score
  (ties: lower mode number first); the first hit is the sample's true positive
  (TP), every other mode, hits after it included, a false positive. Per
  behaviour class, all (score, TP) pairs of the class's samples are pooled and
  ranked by descending score; precision and recall are taken at each distinct
  score (pairs with equal scores enter together, so their order does not
  matter); recall's denominator is the number of the class's samples with a
  valid 1 s ground truth. AP is the area under the interpolated precision
  envelope over all points (VOC 2010): ``sum_i (r_i - r_{i-1}) * max_{j >= i}
  p_j`` with ``r_0 = 0``. mAP is the mean AP over the classes present (those
  with at least one such sample). Samples without a valid 1 s ground truth
  take no part.
- A head's metrics are the same over its own modes, for the metrics its
  horizon covers (I covers 1 s but not 2 s; QF is single-mode). A metric with
  no qualifying sample is NaN.
- Subsets: ``regular`` and ``recovery`` (each when present) and ``all``; a
  metric of a subset is the mean over its samples (mAP: over its samples'
  pairs).
- The modes are those read (``read_predictions(max_modes=...)``; ``mimic
  eval`` keeps each head's 6 highest-scoring, the paper's top 6).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.eval.contract import (
    STEP_S,
    SUBSETS,
    ContractError,
    HeadModes,
    Predictions,
    Samples,
    copied_provenance,
    write_parquet_atomic,
)

#: the L2 horizons, seconds
L2_HORIZONS_S = (1, 2, 4, 8)
#: a mode's 1 s endpoint within this distance of the ground truth is a hit
TP_RADIUS_M = 1.0
#: the metrics in table order
METRICS = ("minADE_1s", "minFDE_1s", "mAP", "L2_1s", "L2_2s", "L2_4s", "L2_8s")


def step_index(seconds: float) -> int:
    """The step index of a time ahead: 1 s -> 4 (steps are 0.2 s, 0.4 s, ...)."""
    return int(round(seconds / STEP_S)) - 1


ONE_S = step_index(1.0)


def steps_needed(metric: str) -> int:
    """How many steps a head must predict for ``metric`` (minADE_1s, minFDE_1s, mAP: 5; L2_Ts: 5 T)."""
    if metric.startswith("L2_"):
        return step_index(float(metric[3:-1])) + 1
    return ONE_S + 1


def xy_error(traj: np.ndarray, gt: np.ndarray, steps: int | None = None) -> np.ndarray:
    """Ground-plane distance of every mode's step to the ground truth, m.

    ``traj``: (N, K, T, 3); ``gt``: (N, T_gt, 3), T_gt >= steps; ``steps``:
    the first steps to compare (default T). Returns (N, K, steps) float64.
    """
    steps = traj.shape[2] if steps is None else steps
    d = traj[:, :, :steps, :2].astype(np.float64) - gt[:, None, :steps, :2].astype(np.float64)
    return np.sqrt(np.einsum("nkti,nkti->nkt", d, d))


def min_ade(
    traj: np.ndarray, mask: np.ndarray, gt: np.ndarray, valid: np.ndarray, steps: int = ONE_S + 1
) -> np.ndarray:
    """minADE over the first ``steps`` steps (default 1 s); (N,) float64, NaN where left out.

    ``traj``: (N, K, T, 3); ``mask``: (N, K) bool; ``gt``: (N, T_gt, 3);
    ``valid``: (N, T_gt) bool. Definition: module docstring.
    """
    err = xy_error(traj, gt, steps)
    v = valid[:, None, :steps]
    n_valid = v.sum(axis=2)
    ade = np.where(v, err, 0.0).sum(axis=2) / np.maximum(n_valid, 1)
    ade = np.where(mask & (n_valid > 0), ade, np.inf)
    return _min_or_nan(ade)


def min_fde(traj: np.ndarray, mask: np.ndarray, gt: np.ndarray, valid: np.ndarray, step: int = ONE_S) -> np.ndarray:
    """minFDE at step index ``step`` (default 1 s); (N,) float64, NaN where left out."""
    err = xy_error(traj[:, :, step : step + 1], gt[:, step : step + 1])[:, :, 0]
    err = np.where(mask & valid[:, step : step + 1], err, np.inf)
    return _min_or_nan(err)


def _min_or_nan(a: np.ndarray) -> np.ndarray:
    if a.shape[1] == 0:
        return np.full(a.shape[0], np.nan)
    m = a.min(axis=1)
    return np.where(np.isfinite(m), m, np.nan)


def best_mode(score: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Slot of the highest-scoring mode (ties: the lower slot); (N,) int64, -1 where no mode."""
    if score.shape[1] == 0:
        return np.full(score.shape[0], -1, np.int64)
    s = np.where(mask, score.astype(np.float64), -np.inf)
    best = s.argmax(axis=1)
    return np.where(mask.any(axis=1), best, -1)


def l2_at(traj: np.ndarray, best: np.ndarray, gt: np.ndarray, valid: np.ndarray, step: int) -> np.ndarray:
    """Error at step index ``step`` of the slot ``best`` of each sample; (N,) float64, NaN where left out."""
    n = traj.shape[0]
    b = np.maximum(best, 0)
    d = traj[np.arange(n), b, step, :2].astype(np.float64) - gt[:, step, :2].astype(np.float64)
    err = np.hypot(d[:, 0], d[:, 1])
    return np.where((best >= 0) & valid[:, step], err, np.nan)


def score_order(score: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Slots by descending score, masked-out slots last (ties: lower slot first); (N, K) int64."""
    s = np.where(mask, -score.astype(np.float64), np.inf)
    return np.argsort(s, axis=1, kind="stable")


def first_true_positives(
    traj: np.ndarray,
    score: np.ndarray,
    mask: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    step: int = ONE_S,
    radius_m: float = TP_RADIUS_M,
) -> np.ndarray:
    """(N, K) bool: True at the slot of each sample's true positive (its first hit in score order).

    A hit: a mode whose endpoint at ``step`` is within ``radius_m`` of the
    ground truth's; samples whose ground truth at ``step`` is invalid have none.
    """
    n, k = mask.shape
    err = xy_error(traj[:, :, step : step + 1], gt[:, step : step + 1])[:, :, 0]
    hit = mask & (err <= radius_m) & valid[:, step : step + 1]
    order = score_order(score, mask)
    hit_sorted = np.take_along_axis(hit, order, axis=1)
    any_hit = hit_sorted.any(axis=1)
    first = hit_sorted.argmax(axis=1)
    tp = np.zeros((n, k), bool)
    rows = np.flatnonzero(any_hit)
    tp[rows, order[rows, first[rows]]] = True
    return tp


def average_precision(score: np.ndarray, tp: np.ndarray, n_positives: int) -> float:
    """AP of (score, TP) pairs: the area under the interpolated precision envelope (VOC 2010, all points).

    ``score``, ``tp``: (P,); ``n_positives``: recall's denominator. Pairs are
    ranked by descending score and precision/recall taken at each distinct
    score; AP = sum_i (r_i - r_{i-1}) * max_{j >= i} p_j. NaN if
    ``n_positives`` is 0; 0 if there are no pairs.
    """
    if n_positives <= 0:
        return float("nan")
    if len(score) == 0:
        return 0.0
    s = np.asarray(score, np.float64)
    order = np.argsort(-s, kind="stable")
    s, t = s[order], np.asarray(tp, bool)[order]
    ctp = np.cumsum(t)
    cfp = np.cumsum(~t)
    last = np.r_[np.flatnonzero(s[1:] != s[:-1]), len(s) - 1]  # the last pair of each distinct score
    precision = ctp[last] / (ctp[last] + cfp[last])
    recall = ctp[last] / n_positives
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    return float(np.sum(np.diff(recall, prepend=0.0) * envelope))


def mean_average_precision(
    score: np.ndarray, mask: np.ndarray, tp: np.ndarray, behavior: np.ndarray, eligible: np.ndarray
) -> tuple[float, dict[str, float]]:
    """mAP over behaviour classes and the AP of each class present.

    ``score``, ``mask``, ``tp``: (N, K); ``behavior``: (N,) str; ``eligible``:
    (N,) bool, the samples taking part (valid 1 s ground truth). Returns
    (mAP, {class: AP}); mAP is NaN when no class is present.
    """
    aps = {}
    classes, code = np.unique(np.asarray(behavior).astype(str), return_inverse=True)  # codes: compare ints, not str
    for c in np.unique(code[eligible]):
        cls, sel = str(classes[c]), eligible & (code == c)
        # pairs in (sample, descending score) order: the stable global sort then breaks no ties by accident
        order = score_order(score[sel], mask[sel])
        m = np.take_along_axis(mask[sel], order, axis=1)
        s = np.take_along_axis(score[sel], order, axis=1)[m]
        t = np.take_along_axis(tp[sel], order, axis=1)[m]
        aps[cls] = average_precision(s, t, int(sel.sum()))
    return (float(np.mean(list(aps.values()))) if aps else float("nan")), aps


@dataclass(frozen=True)
class SampleErrors:
    """Per-sample errors of one head's modes (N samples; NaN where a sample is left out).

    ``minADE_1s``, ``minFDE_1s``: (N,) float64; ``l2``: {"L2_1s": (N,), ...}
    for the horizons the head covers; ``tp``: (N, K) bool, each sample's true
    positive; ``eligible``: (N,) bool, valid 1 s ground truth; ``best``: (N,)
    int64, slot of the highest-scoring mode; ``score``, ``mask``: (N, K).
    """

    head: str
    minADE_1s: np.ndarray
    minFDE_1s: np.ndarray
    l2: dict[str, np.ndarray]
    tp: np.ndarray
    eligible: np.ndarray
    best: np.ndarray
    score: np.ndarray
    mask: np.ndarray

    def covers(self, metric: str) -> bool:
        return not metric.startswith("L2_") or metric in self.l2


def sample_errors(modes: HeadModes, gt: np.ndarray, valid: np.ndarray) -> SampleErrors:
    """Every per-sample metric of one head. ``gt``: (N, 40, 3); ``valid``: (N, 40) bool."""
    traj, mask, score = modes.traj, modes.mask, modes.score
    best = best_mode(score, mask)
    l2 = {f"L2_{t}s": l2_at(traj, best, gt, valid, step_index(t)) for t in L2_HORIZONS_S if step_index(t) < modes.steps}
    return SampleErrors(
        head=modes.head,
        minADE_1s=min_ade(traj, mask, gt, valid),
        minFDE_1s=min_fde(traj, mask, gt, valid),
        l2=l2,
        tp=first_true_positives(traj, score, mask, gt, valid),
        eligible=valid[:, ONE_S].copy(),
        best=best,
        score=score,
        mask=mask,
    )


def summarize(errors: SampleErrors, behavior: np.ndarray, select: np.ndarray | None = None) -> dict[str, float]:
    """The head's metrics over the selected samples (``select``: (N,) bool, default all).

    Returns {"samples": count, metric: value} for the metrics the head covers
    (METRICS order); a mean over no sample is NaN.
    """
    sel = np.ones(len(behavior), bool) if select is None else np.asarray(select, bool)
    out: dict[str, float] = {"samples": int(sel.sum())}
    for name in METRICS:
        if not errors.covers(name):
            continue
        if name == "mAP":
            out[name] = mean_average_precision(
                errors.score[sel], errors.mask[sel], errors.tp[sel], behavior[sel], errors.eligible[sel]
            )[0]
        else:
            vals = (errors.l2[name] if name.startswith("L2_") else getattr(errors, name))[sel]
            vals = vals[np.isfinite(vals)]
            out[name] = float(vals.mean()) if len(vals) else float("nan")
    return out


def subset_masks(samples: Samples) -> dict[str, np.ndarray]:
    """{"regular": (N,) bool, "recovery": ..., "all": ...}: each subset present, then all."""
    subset = samples.subset
    out = {name: subset == name for name in SUBSETS if (subset == name).any()}
    out["all"] = np.ones(len(samples), bool)
    return out


def evaluate(
    samples: Samples, predictions: Predictions, heads: list[str] | tuple[str, ...] | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """{subset: {head: {metric: value}}} over the heads read (default: all in ``predictions``).

    Metric names as in METRICS plus "samples" (the subset's size); a head has
    only the metrics its horizon covers. Which modes count is decided when
    reading (``read_predictions(max_modes=...)``).
    """
    heads = list(predictions.heads) if heads is None else list(heads)
    absent = [h for h in heads if h not in predictions.heads]
    if absent:
        raise ContractError(", ".join(predictions.paths) or "<predictions>", f"no rows of head(s) {', '.join(absent)}")
    behavior = samples.behavior
    errs = {h: sample_errors(predictions.heads[h], samples.gt, samples.valid) for h in heads}
    return {
        name: {h: summarize(e, behavior, sel) for h, e in errs.items()} for name, sel in subset_masks(samples).items()
    }


#: columns of the per-sample errors table
PER_SAMPLE_COLUMNS = (
    "sample_id",
    "log",
    "t_ns",
    "frame",
    "subset",
    "split",
    "behavior",
    "minADE_1s",
    "minFDE_1s",
    "L2_1s",
    "L2_2s",
    "L2_4s",
    "L2_8s",
    "tp_1s",
    "best_mode",
)


def per_sample_table(samples: Samples, predictions: Predictions, head: str = "final") -> pl.DataFrame:
    """One row per sample with its errors under ``head``'s modes (null where left out or not covered).

    ``tp_1s``: whether any mode is a true positive (null without a valid 1 s
    ground truth); ``best_mode``: the mode number of the highest-scoring mode.
    """
    modes = predictions.heads[head]
    e = sample_errors(modes, samples.gt, samples.valid)
    n = len(samples)
    best_mode_no = np.where(
        e.best >= 0, modes.mode[np.arange(n), np.maximum(e.best, 0)] if modes.mode.shape[1] else -1, -1
    )
    cols = {
        "minADE_1s": e.minADE_1s,
        "minFDE_1s": e.minFDE_1s,
        **{f"L2_{t}s": e.l2.get(f"L2_{t}s", np.full(n, np.nan)) for t in L2_HORIZONS_S},
    }
    df = samples.table.select("sample_id", "log", "t_ns", "frame", "subset", "split", "behavior").with_columns(
        *(pl.Series(k, v, dtype=pl.Float64).fill_nan(None) for k, v in cols.items()),
        pl.Series("tp_1s", e.tp.any(axis=1)),
        pl.Series("best_mode", best_mode_no, dtype=pl.Int32),
    )
    return df.with_columns(
        pl.when(pl.Series(e.eligible)).then(pl.col("tp_1s")).otherwise(None).alias("tp_1s"),
        pl.when(pl.col("best_mode") >= 0).then(pl.col("best_mode")).otherwise(None).alias("best_mode"),
    ).select(PER_SAMPLE_COLUMNS)


def write_per_sample(
    path: str | os.PathLike[str], samples: Samples, predictions: Predictions, head: str = "final"
) -> Path:
    """Write :func:`per_sample_table` to ``path`` (parquet, atomically); return the path."""
    meta = {"per_sample_head": head}
    for k in ("config_hash", "catalog_hash"):
        vals = sorted({m[k] for m in predictions.metadata if m.get(k)})
        if vals:
            meta[k] = ",".join(vals)
    meta.update(copied_provenance([*predictions.metadata, *samples.metadata]))  # where the logs are
    return write_parquet_atomic(path, per_sample_table(samples, predictions, head), meta)
