"""What a fleet holds: hours and km per tag and lighting, tags' co-occurrence, distributions, abnormal segments.

The tables ``mimic report`` draws (:mod:`mimic_viz.fleet_report`), computed lazily over the index (only the
columns each needs are read). A frame counts for the time to the next frame of its log and the distance
driven meanwhile (:func:`~mimic_core.fleet.query.with_frame_spans`).

Lighting is ``night`` where the ``night`` tag holds; otherwise ``dusk`` where the sky is dim: its mean luma
(``sky_brightness``, what the night tag reads: the sky's pixels where the log has semantics, else the image's
top quarter) below :data:`DUSK_SKY_BRIGHTNESS`, or for an index without it the whole image's below
:data:`DUSK_BRIGHTNESS`; else ``day``. Without a ``night`` tag, luma below :data:`NIGHT_BRIGHTNESS` is night.
A frame without brightness is ``unknown``. (The simulator's dusk sky is as bright as its day sky, 0.85-0.87
against 0.87-0.88: its dusk logs count as day here; only their whole image is a little darker.)
"""

from __future__ import annotations

import polars as pl

from mimic_core.fleet.events import events
from mimic_core.fleet.query import tag_names, with_frame_spans
from mimic_core.fleet.tags import NIGHT_LUMA

#: mean luma (0..1) of the image below which a frame that is not tagged night is dusk
DUSK_BRIGHTNESS = 0.30
#: the sky's mean luma below which a frame that is not tagged night is dusk (the night tag's threshold + 25 %)
DUSK_SKY_BRIGHTNESS = round(NIGHT_LUMA * 1.25, 3)
#: mean luma below which a frame is night when the index has no night tag
NIGHT_BRIGHTNESS = 0.15
LIGHTING = ("day", "dusk", "night", "unknown")


def lighting_expr(schema: pl.Schema | dict) -> pl.Expr:
    """The frame's lighting, ``day`` / ``dusk`` / ``night`` / ``unknown`` (module docstring), as ``lighting``."""
    names = dict(schema)
    b = pl.col("brightness")
    night = pl.col("night").fill_null(False) if "night" in names else b < NIGHT_BRIGHTNESS
    sky = "sky_brightness" in names
    dim = pl.col("sky_brightness") < DUSK_SKY_BRIGHTNESS if sky else b < DUSK_BRIGHTNESS
    seen = pl.col("sky_brightness").is_not_null() if sky else b.is_not_null()
    return (
        pl.when(night)
        .then(pl.lit("night"))
        .when(~seen)
        .then(pl.lit("unknown"))
        .when(dim)
        .then(pl.lit("dusk"))
        .otherwise(pl.lit("day"))
        .alias("lighting")
    )


def _spans(frames: pl.LazyFrame, tags: list[str]) -> pl.LazyFrame:
    schema = frames.collect_schema()
    light = [c for c in ("brightness", "sky_brightness", "night") if c in schema and c not in tags]
    cols = ["log", "t_ns", "dist_m", *light, *tags]
    return with_frame_spans(frames.select(cols)).with_columns(lighting_expr(schema))


def amounts_by_tag(frames: pl.LazyFrame) -> pl.DataFrame:
    """Hours and km per tag and lighting: columns ``tag``, ``lighting``, ``hours``, ``km`` (the tag ``(all)``:
    every frame), rows with some time only."""
    tags = tag_names(frames.collect_schema())
    lf = _spans(frames, tags)
    aggs = [pl.col("span_s").sum().alias("(all)/s"), pl.col("span_m").sum().alias("(all)/m")]
    for t in tags:
        on = pl.col(t).fill_null(False)
        aggs += [(pl.col("span_s") * on).sum().alias(f"{t}/s"), (pl.col("span_m") * on).sum().alias(f"{t}/m")]
    wide = lf.group_by("lighting").agg(aggs).collect()
    rows = []
    for r in wide.iter_rows(named=True):
        for t in ["(all)", *tags]:
            if r[f"{t}/s"] > 0:
                rows.append(
                    {"tag": t, "lighting": r["lighting"], "hours": r[f"{t}/s"] / 3600, "km": r[f"{t}/m"] / 1000}
                )
    order = {name: i for i, name in enumerate(LIGHTING)}
    df = pl.DataFrame(rows, schema={"tag": pl.String, "lighting": pl.String, "hours": pl.Float64, "km": pl.Float64})
    return df.sort(pl.col("tag"), pl.col("lighting").replace_strict(order, default=9))


def cooccurrence(frames: pl.LazyFrame) -> tuple[list[str], list[list[float]]]:
    """(tags, hours[i][j]): the hours of frames that carry both tag i and tag j (the diagonal: tag i's)."""
    tags = tag_names(frames.collect_schema())
    lf = _spans(frames, tags)
    aggs = [
        (pl.col("span_s") * (pl.col(a).fill_null(False) & pl.col(b).fill_null(False))).sum().alias(f"{i}:{j}")
        for i, a in enumerate(tags)
        for j, b in enumerate(tags)
        if j >= i
    ]
    if not aggs:
        return tags, []
    row = lf.select(aggs).collect().row(0, named=True)
    n = len(tags)
    m = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            m[i][j] = m[j][i] = float(row[f"{i}:{j}"]) / 3600
    return tags, m


def histogram(
    frames: pl.LazyFrame, column: str, *, bins: int = 40, clip: tuple[float, float] | None = None
) -> pl.DataFrame:
    """The hours of frames per bin of ``column`` (``left``, ``right``, ``hours``; nulls left out), values
    clipped to ``clip`` when given (e.g. curvature's long tails), else the 0.5-99.5 % range."""
    lf = with_frame_spans(frames.select("log", "t_ns", "dist_m", column)).filter(
        pl.col(column).is_not_null() & pl.col(column).is_not_nan()
    )
    if clip is None:
        q = lf.select(pl.col(column).quantile(0.005).alias("lo"), pl.col(column).quantile(0.995).alias("hi")).collect()
        lo, hi = q["lo"][0], q["hi"][0]
    else:
        lo, hi = clip
    if lo is None or hi is None:
        return pl.DataFrame(schema={"left": pl.Float64, "right": pl.Float64, "hours": pl.Float64})
    lo, hi = float(lo), float(hi)
    if hi <= lo:
        hi = lo + 1e-6
    width = (hi - lo) / bins
    binned = (
        lf.with_columns(
            ((pl.col(column).clip(lo, hi) - lo) / width).floor().clip(0, bins - 1).cast(pl.Int64).alias("_b")
        )
        .group_by("_b")
        .agg((pl.col("span_s").sum() / 3600).alias("hours"))
        .collect()
    )
    full = pl.DataFrame({"_b": list(range(bins))}).join(binned, on="_b", how="left").fill_null(0.0)
    return full.select(
        (lo + pl.col("_b") * width).alias("left"), (lo + (pl.col("_b") + 1) * width).alias("right"), "hours"
    )


def abnormal_segments(frames: pl.LazyFrame, *, merge_gap_s: float = 1.0, top: int = 20) -> pl.DataFrame:
    """The catalog's abnormal stretches (``abnormal`` true; none when the index has no catalog columns): per
    kind, the events (:data:`~mimic_core.fleet.events.EVENT_COLUMNS`, ``name`` the kind), longest first, the
    first ``top``."""
    lf = frames.select("log", "t_ns", "frame", "abnormal", "abnormal_kind").filter(pl.col("abnormal").fill_null(False))
    hits = lf.with_columns(pl.col("abnormal_kind").fill_null("abnormal")).collect()
    out = [
        events(hits.filter(pl.col("abnormal_kind") == kind), pl.lit(True), name=kind, merge_gap_s=merge_gap_s)
        for kind in sorted(hits["abnormal_kind"].unique().to_list())
    ]
    if not out:
        return events(hits, pl.lit(True))
    return pl.concat(out).sort("duration_s", descending=True).head(top)


def fleet_totals(frames: pl.LazyFrame) -> dict:
    """``{"logs", "frames", "hours", "km"}`` of the whole index."""
    lf = with_frame_spans(frames.select("log", "t_ns", "dist_m"))
    r = lf.select(
        pl.col("log").n_unique().alias("logs"),
        pl.len().alias("frames"),
        (pl.col("span_s").sum() / 3600).alias("hours"),
        (pl.col("span_m").sum() / 1000).alias("km"),
    ).collect()
    return r.row(0, named=True)


__all__ = [
    "DUSK_BRIGHTNESS",
    "DUSK_SKY_BRIGHTNESS",
    "LIGHTING",
    "NIGHT_BRIGHTNESS",
    "abnormal_segments",
    "amounts_by_tag",
    "cooccurrence",
    "fleet_totals",
    "histogram",
    "lighting_expr",
]
