"""The per-sample errors file (``mimic eval ... --per-sample OUT.parquet``): reading it back, ranking failures.

Its columns are :data:`~mimic_core.eval.metrics.PER_SAMPLE_COLUMNS` (written
by :func:`~mimic_core.eval.metrics.write_per_sample`); the viewers plot them
over time and ``mimic failures`` sorts by them.
"""

from __future__ import annotations

import os
from pathlib import Path

import polars as pl

from mimic_core.errors import NO_SUCH_FILE
from mimic_core.eval.contract import ContractError
from mimic_core.eval.metrics import PER_SAMPLE_COLUMNS

#: the errors a failure can be ranked by (metres; larger is worse)
RANKABLE_METRICS: tuple[str, ...] = ("minADE_1s", "minFDE_1s", "L2_1s", "L2_2s", "L2_4s", "L2_8s")
#: what a reader of the file needs: where each sample is, and its 1 s errors
REQUIRED_COLUMNS: tuple[str, ...] = ("sample_id", "log", "t_ns", "minADE_1s", "minFDE_1s", "tp_1s")


def read_per_sample(path: str | os.PathLike) -> pl.DataFrame:
    """Read a per-sample errors file: every column of :data:`PER_SAMPLE_COLUMNS` it has, sorted by (log, t_ns).

    Missing optional columns (``frame``, ``subset``, ``behavior``, the L2
    errors, ...) are added as nulls; a missing required one, or a file that is
    not parquet, is a :class:`ContractError` naming the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ContractError(p, NO_SUCH_FILE if not p.exists() else "is a directory, not a parquet file")
    try:
        df = pl.read_parquet(p)
    except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
        first = (str(e).strip().splitlines() or [""])[0]
        raise ContractError(p, f"not a parquet file ({type(e).__name__}: {first})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ContractError(
            p,
            f"missing column(s) {', '.join(missing)} (a per-sample errors file, as "
            f"mimic eval --per-sample writes, has {', '.join(PER_SAMPLE_COLUMNS)})",
        )
    dtypes = {
        "sample_id": pl.String,
        "log": pl.String,
        "t_ns": pl.Int64,
        "frame": pl.Int64,
        "subset": pl.String,
        "split": pl.String,
        "behavior": pl.String,
        "tp_1s": pl.Boolean,
        "best_mode": pl.Int32,
        **{m: pl.Float64 for m in RANKABLE_METRICS},
    }
    cols = []
    for name in PER_SAMPLE_COLUMNS:
        want = dtypes[name]
        if name not in df.columns:
            cols.append(pl.lit(None, dtype=want).alias(name))
            continue
        try:
            cols.append(df[name].cast(want, strict=True))
        except Exception:  # noqa: BLE001 - a failed cast
            raise ContractError(p, f"column {name!r} has dtype {df.schema[name]}, expected {want}") from None
    out = df.with_columns(cols).select(PER_SAMPLE_COLUMNS)
    for name in ("sample_id", "log", "t_ns"):
        nulls = out[name].is_null().arg_true()
        if len(nulls):
            raise ContractError(p, f"row {int(nulls[0])}: {name} is null")
    return out.sort("log", "t_ns", maintain_order=True)


def rank_samples(
    table: pl.DataFrame, metric: str = "minFDE_1s", worst_first: bool = True, top: int | None = None
) -> pl.DataFrame:
    """The samples sorted by ``metric`` (worst = largest first, or best first; ties: file order), samples
    without it left out, the first ``top`` only when given. ``metric``: one of :data:`RANKABLE_METRICS`.
    Adds ``rank`` (Int32, 1 = first)."""
    if metric not in RANKABLE_METRICS:
        raise ContractError("--metric", f"unknown metric {metric!r} (choose from {', '.join(RANKABLE_METRICS)})")
    if top is not None and top < 1:
        raise ContractError("--top", f"must be at least 1, got {top}")
    ranked = table.filter(pl.col(metric).is_not_null() & pl.col(metric).is_not_nan())
    ranked = ranked.sort(metric, descending=worst_first, maintain_order=True)
    if top is not None:
        ranked = ranked.head(top)
    return ranked.with_row_index("rank", offset=1).with_columns(pl.col("rank").cast(pl.Int32))


def worst_samples(table: pl.DataFrame, metric: str = "minFDE_1s", top: int = 20) -> pl.DataFrame:
    """The ``top`` samples with the largest ``metric``, worst first (:func:`rank_samples`)."""
    return rank_samples(table, metric, worst_first=True, top=top)


__all__ = ["RANKABLE_METRICS", "REQUIRED_COLUMNS", "rank_samples", "read_per_sample", "worst_samples"]
