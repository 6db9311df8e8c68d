"""Curation's view of the simulator's truth: the true labels at each sample time, for the audit.

The truth itself is read by :func:`mimic_core.io.truth.read_truth`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import polars as pl


def truth_at(
    sample_t_ns: np.ndarray, truth: pl.DataFrame, margin_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Truth per sample: behavior at the sample's frame, abnormal if any truth frame within +-margin is.

    sample_t_ns (S,) int64; truth: the DataFrame of :func:`~mimic_core.io.truth.read_truth`.
    Returns behavior (S,) object, abnormal (S,) bool, abnormal_kind (S,) object (None when normal).
    """
    tt = truth["t_ns"].to_numpy()
    beh = np.asarray(truth["behavior"].to_list(), object)
    ab = truth["abnormal"].to_numpy()
    kind = np.asarray(truth["abnormal_kind"].to_list(), object)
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
