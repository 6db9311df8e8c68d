"""Curation quality against the simulator's truth (behaviour accuracy, abnormal precision/recall)."""

from __future__ import annotations

import polars as pl

from mimic_core.curation.config import ABNORMAL_KINDS, BEHAVIORS


def audit_labels(catalog: pl.DataFrame | pl.LazyFrame, horizon_s: float = 4.0) -> dict:
    """Compare curated labels with ``truth_*`` columns.

    Behaviour accuracy counts samples whose behaviour horizon lies inside the
    log (the last ``horizon_s`` of a log has no complete future to label).
    A sample is truly abnormal if a quirk is active within the curation margin
    (0.5 s by default; applied when the catalog was made).
    """
    lf = catalog.lazy() if isinstance(catalog, pl.DataFrame) else catalog
    df = lf.filter(pl.col("truth_behavior").is_not_null()).collect()
    if df.height == 0:
        return {"samples": 0, "logs": 0, "note": "no simulator truth in the catalog"}
    end = df.group_by("log").agg(pl.col("t_ns").max().alias("_end"))
    df = df.join(end, on="log")
    beh = df.filter(pl.col("t_ns") <= pl.col("_end") - int(horizon_s * 1e9))
    correct = beh.filter(pl.col("behavior") == pl.col("truth_behavior")).height
    confusion = {t: {p: 0 for p in BEHAVIORS} for t in BEHAVIORS}
    for t, p, n in beh.group_by("truth_behavior", "behavior").len().iter_rows():
        confusion.setdefault(t, {}).setdefault(p, 0)
        confusion[t][p] += n
    tp = df.filter(pl.col("abnormal") & pl.col("truth_abnormal")).height
    fp = df.filter(pl.col("abnormal") & ~pl.col("truth_abnormal")).height
    fn = df.filter(~pl.col("abnormal") & pl.col("truth_abnormal")).height
    per_kind = {}
    for kind in ABNORMAL_KINDS:
        truth_k = df.filter(pl.col("truth_abnormal_kind") == kind)
        if truth_k.height:
            per_kind[kind] = {
                "truth_samples": truth_k.height,
                "recall": round(truth_k.filter(pl.col("abnormal")).height / truth_k.height, 4),
            }
    return {
        "logs": df["log"].n_unique(),
        "samples": df.height,
        "behavior_samples": beh.height,
        "behavior_accuracy": round(correct / max(beh.height, 1), 4),
        "abnormal_truth_samples": tp + fn,
        "abnormal_recall": round(tp / max(tp + fn, 1), 4),
        "abnormal_precision": round(tp / max(tp + fp, 1), 4),
        "abnormal_by_kind": per_kind,
        "confusion": confusion,
    }
