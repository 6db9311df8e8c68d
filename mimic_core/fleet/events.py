"""Events: runs of frames where a condition holds, per log, merged over short gaps.

A tag or a query marks frames; an analyst wants the moments: "the robot
waited behind someone from 12:03:04 to 12:03:11". :func:`events` turns a
frames table and a Boolean polars expression into one row per run of frames
where it holds (within one log), merging runs separated by less than
``merge_gap_s`` and dropping runs shorter than ``min_duration_s``, with the
frame of peak interest (where ``peak`` is smallest; the middle frame without
one). :func:`mark_events` paints the kept runs back onto the frames (what the
index stores as a tag's column).
"""

from __future__ import annotations

import numpy as np
import polars as pl

#: columns of :func:`events`' result
EVENT_COLUMNS = (
    "log",
    "name",
    "start_ns",
    "end_ns",
    "duration_s",
    "start_frame",
    "end_frame",
    "peak_ns",
    "peak_frame",
    "frames",
)


def _runs(lf: pl.LazyFrame, where: pl.Expr, merge_gap_s: float) -> pl.LazyFrame:
    """The frames where ``where`` holds, with ``_event`` numbering their runs (fleet-wide)."""
    gap_ns = int(merge_gap_s * 1e9)
    hit = lf.filter(where.fill_null(False)).sort("log", "t_ns")
    new = (pl.col("log") != pl.col("log").shift(1)).fill_null(True) | (
        (pl.col("t_ns") - pl.col("t_ns").shift(1)).fill_null(gap_ns + 1) > gap_ns
    )
    return hit.with_columns(new.cum_sum().alias("_event"))


def events(
    frames: pl.DataFrame | pl.LazyFrame,
    where: pl.Expr,
    *,
    name: str = "hit",
    merge_gap_s: float = 1.0,
    min_duration_s: float = 0.0,
    peak: pl.Expr | None = None,
) -> pl.DataFrame:
    """One row per event (:data:`EVENT_COLUMNS`), sorted by log and start.

    frames: a frames table (``log``, ``t_ns``, ``frame`` and what ``where`` and ``peak`` read);
    where: which frames (null counts as false); peak: the frame of peak interest is where it is
    smallest (e.g. ``pl.col("person_ahead_m")``; nulls last), the run's middle frame without it.
    """
    lf = _runs(frames.lazy(), where, merge_gap_s)
    if peak is not None:
        lf = lf.with_columns(peak.alias("_peak"))
        pick = pl.col("_peak").fill_null(float("inf")).arg_min()
    else:
        pick = (pl.len() // 2).cast(pl.UInt32)
    out = (
        lf.group_by("_event", maintain_order=True)
        .agg(
            pl.col("log").first(),
            pl.col("t_ns").min().alias("start_ns"),
            pl.col("t_ns").max().alias("end_ns"),
            pl.col("frame").min().alias("start_frame"),
            pl.col("frame").max().alias("end_frame"),
            pl.col("t_ns").get(pick).alias("peak_ns"),
            pl.col("frame").get(pick).alias("peak_frame"),
            pl.len().cast(pl.Int64).alias("frames"),
        )
        .with_columns(
            pl.lit(name).alias("name"),
            ((pl.col("end_ns") - pl.col("start_ns")) / 1e9).alias("duration_s"),
        )
        .filter(pl.col("duration_s") >= min_duration_s)
        .select(EVENT_COLUMNS)
        .sort("log", "start_ns")
    )
    return out.collect()


def is_one_log(frames: pl.DataFrame) -> bool:
    """Whether ``frames`` are one log's, in time order (an index part): what :func:`one_log_spans` takes."""
    return bool(frames.height) and frames["log"].n_unique() == 1 and frames["t_ns"].is_sorted()


def one_log_spans(
    t_ns: np.ndarray, hit: np.ndarray, merge_gap_s: float, min_duration_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`events`' start and end times (E,) int64 ns for one log's frames in time order, in numpy:
    ``t_ns`` (F,) the frames' times, ``hit`` (F,) bool where the condition holds; runs closer than
    ``merge_gap_s`` merge, runs shorter than ``min_duration_s`` drop (what an index part needs, without
    the group-by)."""
    th = np.asarray(t_ns, np.int64)[np.asarray(hit, bool)]
    if not len(th):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    new = np.r_[True, np.diff(th) > int(merge_gap_s * 1e9)]
    start = th[new]
    end = np.maximum.reduceat(th, np.flatnonzero(new))
    keep = (end - start) / 1e9 >= min_duration_s
    return start[keep], end[keep]


def mark_events(frames: pl.DataFrame, ev: pl.DataFrame, column: str) -> pl.DataFrame:
    """``frames`` with Boolean ``column``: the frame lies within one of the events ``ev`` (of its log)."""
    if ev.is_empty():
        return frames.with_columns(pl.lit(False).alias(column))
    spans = ev.select("log", "start_ns", "end_ns").sort("log", "start_ns")
    marked = (
        frames.select("log", "t_ns")
        .with_row_index("_row")
        .sort("log", "t_ns")
        .join_asof(spans, left_on="t_ns", right_on="start_ns", by="log", strategy="backward", check_sortedness=False)
        .with_columns((pl.col("end_ns").is_not_null() & (pl.col("t_ns") <= pl.col("end_ns"))).alias(column))
        .sort("_row")
    )
    return frames.with_columns(marked[column])


__all__ = ["EVENT_COLUMNS", "events", "is_one_log", "mark_events", "one_log_spans"]
