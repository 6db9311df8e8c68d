"""Dataset statistics over a catalog (lazy polars; no per-row Python)."""

from __future__ import annotations

import polars as pl

SPEED_BINS = (0.05, 0.5, 1.0, 1.5, 2.0)


def catalog_stats(catalog: pl.DataFrame | pl.LazyFrame, sample_hz: float = 5.0) -> dict:
    """Hours, km, speed distribution, class histograms before/after balancing, abnormal kinds, per-log table.

    ``per_log[i]["issues"]`` lists what the reader recovered from in that log (the catalog's
    ``log_issues``; empty for a catalog written before that column existed), and
    ``logs_with_issues`` counts the logs where it is not empty.
    """
    lf = catalog.lazy() if isinstance(catalog, pl.DataFrame) else catalog
    if "log_issues" in lf.collect_schema().names():
        issues = pl.col("log_issues").first().fill_null([]).alias("issues")
    else:
        issues = pl.lit([], dtype=pl.List(pl.Utf8)).alias("issues")
    per_log = (
        lf.group_by("log")
        .agg(
            pl.col("log_duration_s").first().alias("duration_s"),
            pl.col("log_distance_m").first().alias("distance_m"),
            pl.len().alias("samples"),
            pl.col("keep").sum().alias("kept"),
            pl.col("abnormal").sum().alias("abnormal"),
            pl.col("split").first().alias("split"),
            pl.col("v").abs().mean().alias("mean_speed_mps"),
            issues,
        )
        .sort("log")
        .collect()
    )
    before = lf.filter(pl.col("full_window")).group_by("behavior").len().collect()
    after = lf.filter(pl.col("keep")).group_by("behavior").len().collect()
    kinds = lf.filter(pl.col("abnormal")).group_by("abnormal_kind").len().collect()
    speed = lf.select(pl.col("v").abs().alias("s")).collect()["s"]
    edges = (0.0,) + SPEED_BINS + (float("inf"),)
    hist = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        n = int(((speed >= lo) & (speed < hi)).sum())
        hist.append({"from_mps": lo, "to_mps": None if hi == float("inf") else hi, "samples": n})
    totals = (
        lf.select(
            pl.len().alias("samples"), pl.col("keep").sum().alias("kept"), pl.col("abnormal").sum().alias("abnormal")
        )
        .collect()
        .row(0, named=True)
    )
    return {
        "logs": per_log.height,
        "hours": round(float(per_log["duration_s"].sum()) / 3600.0, 4) if per_log.height else 0.0,
        "km": round(float(per_log["distance_m"].sum()) / 1000.0, 4) if per_log.height else 0.0,
        "samples": totals["samples"],
        "kept": int(totals["kept"] or 0),
        "abnormal": int(totals["abnormal"] or 0),
        "speed_mps": {
            "mean": round(float(speed.mean()), 3) if len(speed) else 0.0,
            "median": round(float(speed.median()), 3) if len(speed) else 0.0,
            "p95": round(float(speed.quantile(0.95)), 3) if len(speed) else 0.0,
            "histogram": hist,
        },
        "classes_before_balancing": {r[0]: r[1] for r in before.sort("behavior").iter_rows()},
        "classes_after_balancing": {r[0]: r[1] for r in after.sort("behavior").iter_rows()},
        "abnormal_by_kind": {str(r[0]): r[1] for r in kinds.sort("abnormal_kind").iter_rows()},
        "splits": {r[0]: r[1] for r in per_log.group_by("split").len().sort("split").iter_rows()},
        "split_scheme": _split_scheme(lf),
        "logs_with_issues": int((per_log["issues"].list.len() > 0).sum()) if per_log.height else 0,
        "per_log": per_log.to_dicts(),
    }


def _split_scheme(lf: pl.LazyFrame) -> dict:
    """The split training uses (:mod:`.splits`: whole logs, or time blocks on few logs)."""
    from mimic_core.curation.splits import assign_splits

    cols = [c for c in ("log", "t_ns", "split", "keep") if c in lf.collect_schema().names()]
    _, info = assign_splits(lf.select(cols))
    return info.to_dict()
