"""Simulator ground truth (``/sim/truth``), for auditing curation against it."""

from __future__ import annotations

import numpy as np

TRUTH_TOPIC = "/sim/truth"


def read_truth(log):
    """(t_ns (F,), behavior (F,) object, abnormal (F,) bool, abnormal_kind (F,) object) or None."""
    if TRUTH_TOPIC not in {c.topic for c in log.channels}:
        return None
    t, beh, ab, kind = [], [], [], []
    for ts, msg in log.messages(TRUTH_TOPIC):
        if not isinstance(msg, dict):
            continue
        t.append(int(msg.get("t_ns", ts)))
        beh.append(msg.get("behavior"))
        ab.append(bool(msg.get("abnormal", False)))
        kind.append(msg.get("abnormal_kind"))
    if not t:
        return None
    order = np.argsort(np.asarray(t, np.int64), kind="stable")
    return (np.asarray(t, np.int64)[order], np.asarray(beh, object)[order], np.asarray(ab, bool)[order],
            np.asarray(kind, object)[order])


def truth_at(sample_t_ns: np.ndarray, truth, margin_s: float):
    """Truth per sample: behavior at the sample's frame, abnormal if any truth frame within +-margin is."""
    tt, beh, ab, kind = truth
    j = np.clip(np.searchsorted(tt, sample_t_ns), 0, len(tt) - 1)
    jm = np.clip(j - 1, 0, len(tt) - 1)
    near = np.where(np.abs(tt[jm] - sample_t_ns) < np.abs(tt[j] - sample_t_ns), jm, j)
    m = int(margin_s * 1e9)
    c = np.concatenate([[0], np.cumsum(ab)])
    lo = np.searchsorted(tt, sample_t_ns - m, "left")
    hi = np.searchsorted(tt, sample_t_ns + m, "right")
    ab_near = (c[hi] - c[lo]) > 0
    # The kind nearest in time among the abnormal truth frames within the margin.
    ab_idx = np.flatnonzero(ab)
    kinds = np.full(len(sample_t_ns), None, dtype=object)
    if len(ab_idx):
        k = np.clip(np.searchsorted(tt[ab_idx], sample_t_ns), 0, len(ab_idx) - 1)
        km = np.clip(k - 1, 0, len(ab_idx) - 1)
        pick = np.where(np.abs(tt[ab_idx[km]] - sample_t_ns) < np.abs(tt[ab_idx[k]] - sample_t_ns), km, k)
        kinds = np.where(ab_near, kind[ab_idx[pick]], None)
    return beh[near], ab_near, kinds
