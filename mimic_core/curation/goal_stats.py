"""What a policy trains on: goals and motion of a catalog's kept samples, and their summaries.

:func:`training_goals` takes the kept samples of one effective split
(:func:`~mimic_core.curation.splits.assign_splits`, the split training uses)
and gives, per sample, the quantities the closed loop can be compared on
(:mod:`mimic_core.eval.closed_loop.route_stats` gives the same columns for
the routes):

- ``goal_d_m``: the goal's distance (the catalog's ``goal_d``);
- ``goal_bearing_deg``: its bearing in the ego frame, ``atan2(goal_sin, goal_cos)``
  in degrees (0 straight ahead, + to the left);
- ``speed_mps``, ``yaw_rate_dps``: the robot's forward speed and yaw rate at
  the sample (the catalog's ``v`` and ``w``, as the policy's ego input reads them);
- ``turn_8s_deg``: the heading change over the next 8 s of the recorded
  drive (the catalog's de-flipped, unwrapped ``yaw`` at ``t + 8 s`` minus at
  ``t``, within the sample's segment): the turn of the future the policy is
  trained to predict (null where the segment ends sooner).

:func:`distribution_summary` summarises any frame with these columns
(quantiles, and the shares of goals to the side, behind or far away);
:func:`training_goal_summary` adds the catalog's own facts (goal strategies,
split scheme).
"""

from __future__ import annotations

import math
import os
from typing import Any, Literal, overload

import numpy as np
import polars as pl

from mimic_core.curation.catalog import scan_catalog
from mimic_core.curation.splits import SPLITS, SplitConfig, SplitInfo, assign_splits
from mimic_core.errors import ConfigError, LogError

#: the columns both sides of the comparison share (training samples, closed-loop steps)
QUANTITIES = ("goal_d_m", "goal_bearing_deg", "speed_mps", "yaw_rate_dps", "turn_8s_deg")
#: what each quantity is, with its unit (tables and axis labels)
LABELS = {
    "goal_d_m": "goal distance (m)",
    "goal_bearing_deg": "goal bearing (deg, + left)",
    "speed_mps": "speed (m/s)",
    "yaw_rate_dps": "yaw rate (deg/s, + left)",
    "turn_8s_deg": "heading change over the next 8 s (deg, + left)",
}
#: the future the turn angle covers: the policy's T = 40 steps at 5 Hz
TURN_HORIZON_S = 8.0
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
NEEDED_COLUMNS = ("log", "t_ns", "segment", "yaw", "v", "w", "keep", "split", "goal_d", "goal_cos", "goal_sin")
#: what the functions here read a catalog from: a parquet path, or the catalog as a polars frame
CatalogSource = str | os.PathLike | pl.DataFrame | pl.LazyFrame


def read_goal_catalog(catalog: CatalogSource) -> pl.DataFrame:
    """The catalog (parquet path, DataFrame or LazyFrame) sorted by log and time, its needed columns checked."""
    is_path = isinstance(catalog, (str, os.PathLike))
    if isinstance(catalog, (str, os.PathLike)):
        lf = scan_catalog(catalog)
    elif isinstance(catalog, (pl.DataFrame, pl.LazyFrame)):
        lf = catalog.lazy()
    else:
        raise ConfigError(f"catalog must be a parquet path or a polars DataFrame, got {type(catalog).__name__}")
    names = lf.collect_schema().names()
    missing = [c for c in NEEDED_COLUMNS if c not in names]
    if missing:
        problem = f"not a curation catalog (no column {missing[0]!r})"
        raise LogError(catalog, problem) if is_path else ConfigError(f"catalog: {problem}")
    return lf.sort("log", "t_ns").collect()


def future_turn(df: pl.DataFrame, horizon_s: float = TURN_HORIZON_S, tolerance_s: float = 0.1) -> np.ndarray:
    """(N,) heading change (deg) from each row's time to ``horizon_s`` later, within its log and segment.

    ``df``: catalog rows (every sample, not only the kept ones: the future runs
    over the samples after a kept one) sorted by log and time. The yaw is
    unwrapped along each segment and interpolated at ``t + horizon_s``; NaN
    where that lies more than ``tolerance_s`` past the segment's last sample.
    """
    out = np.full(df.height, np.nan)
    if not df.height:
        return out
    logs = df["log"].to_numpy()
    seg = df["segment"].to_numpy()
    t = df["t_ns"].to_numpy().astype(np.int64)
    yaw = df["yaw"].to_numpy().astype(np.float64)
    # group boundaries (df is sorted by log, t_ns; a segment is contiguous in time within its log)
    change = np.flatnonzero((logs[1:] != logs[:-1]) | (seg[1:] != seg[:-1])) + 1
    for a, b in zip(np.concatenate([[0], change]), np.concatenate([change, [df.height]])):
        ts = (t[a:b] - t[a]) / 1e9
        y = np.unwrap(yaw[a:b])
        target = ts + horizon_s
        ok = target <= ts[-1] + tolerance_s
        out[a:b] = np.where(ok, np.degrees(np.interp(target, ts, y) - y), np.nan)
    return out


@overload
def training_goals(
    catalog: CatalogSource,
    split: str = ...,
    *,
    kept_only: bool = ...,
    split_cfg: SplitConfig | None = ...,
    horizon_s: float = ...,
    with_info: Literal[False] = ...,
) -> pl.DataFrame: ...
@overload
def training_goals(
    catalog: CatalogSource,
    split: str = ...,
    *,
    kept_only: bool = ...,
    split_cfg: SplitConfig | None = ...,
    horizon_s: float = ...,
    with_info: Literal[True],
) -> tuple[pl.DataFrame, SplitInfo]: ...
@overload
def training_goals(
    catalog: CatalogSource,
    split: str = ...,
    *,
    kept_only: bool = ...,
    split_cfg: SplitConfig | None = ...,
    horizon_s: float = ...,
    with_info: bool,
) -> pl.DataFrame | tuple[pl.DataFrame, SplitInfo]: ...
def training_goals(
    catalog: CatalogSource,
    split: str = "train",
    *,
    kept_only: bool = True,
    split_cfg: SplitConfig | None = None,
    horizon_s: float = TURN_HORIZON_S,
    with_info: bool = False,
) -> pl.DataFrame | tuple[pl.DataFrame, SplitInfo]:
    """One row per (kept) sample of ``split``: :data:`QUANTITIES` and the sample's log, time, strategy, class.

    catalog: parquet path, DataFrame or LazyFrame; split: train, val or test
    (the effective split, as training sees it; ``split_cfg`` a
    :class:`~mimic_core.curation.splits.SplitConfig`); kept_only: only the
    samples curation kept (the ones training uses). Returns the DataFrame, or
    with ``with_info`` (DataFrame, :class:`~mimic_core.curation.splits.SplitInfo`).
    """
    if split not in SPLITS:
        raise ConfigError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    df, info = assign_splits(read_goal_catalog(catalog), split_cfg)
    df = df.sort("log", "t_ns")
    turn = future_turn(df, horizon_s)
    df = df.with_columns(pl.Series("turn_8s_deg", turn, dtype=pl.Float64).fill_nan(None))
    sel = df.filter(pl.col("split") == split)
    if kept_only:
        sel = sel.filter(pl.col("keep"))
    extra = [pl.col(c) if c in sel.columns else pl.lit(None, pl.Utf8).alias(c) for c in ("goal_strategy", "behavior")]
    weight = pl.col("weight") if "weight" in sel.columns else pl.lit(1.0).alias("weight")
    out = sel.select(
        "log",
        "t_ns",
        *extra,
        weight,
        pl.col("goal_d").cast(pl.Float64).alias("goal_d_m"),
        (pl.arctan2(pl.col("goal_sin"), pl.col("goal_cos")) * (180.0 / math.pi)).alias("goal_bearing_deg"),
        pl.col("v").cast(pl.Float64).fill_nan(None).alias("speed_mps"),
        (pl.col("w").cast(pl.Float64).fill_nan(None) * (180.0 / math.pi)).alias("yaw_rate_dps"),
        "turn_8s_deg",
        "goal_cos",
        "goal_sin",
    )
    return (out, info) if with_info else out


def _quantiles(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if not len(x):
        return {"n": 0}
    q = np.quantile(x, QUANTILES)
    out = {"n": int(len(x)), "mean": round(float(x.mean()), 4) + 0.0, "min": round(float(x.min()), 4) + 0.0}
    out.update({f"p{int(round(p * 100)):02d}": round(float(v), 4) + 0.0 for p, v in zip(QUANTILES, q)})
    out["max"] = round(float(x.max()), 4) + 0.0
    return out


def _share(mask: np.ndarray, valid: np.ndarray) -> float | None:
    n = int(valid.sum())
    return round(float((mask & valid).sum()) / n, 4) if n else None


def distribution_summary(df: pl.DataFrame) -> dict[str, Any]:
    """Quantiles of each of :data:`QUANTITIES` (and of the magnitudes of the signed ones) and key shares.

    shares: of goals with |bearing| over 45 and 90 degrees (to the side, behind),
    farther than 6 m and 12 m, nearer than 2 m; of samples with |yaw rate|
    over 20 deg/s and |8 s heading change| over 30 and 60 degrees. Each share
    is over the samples where the quantity is known.
    """
    col = {
        c: (df[c].cast(pl.Float64).fill_null(np.nan).to_numpy() if c in df.columns and df.height else np.zeros(0))
        for c in QUANTITIES
    }
    out: dict[str, Any] = {"samples": int(df.height)}
    for c in QUANTITIES:
        out[c] = _quantiles(col[c])
        if c != "goal_d_m" and c != "speed_mps":
            out[f"abs_{c}"] = _quantiles(np.abs(col[c]))
    d, b = col["goal_d_m"], np.abs(col["goal_bearing_deg"])
    w, turn = np.abs(col["yaw_rate_dps"]), np.abs(col["turn_8s_deg"])
    fd, fb, fw, ft = np.isfinite(d), np.isfinite(b), np.isfinite(w), np.isfinite(turn)
    with np.errstate(invalid="ignore"):
        out["shares"] = {
            "bearing_abs_gt_45deg": _share(b > 45, fb),
            "bearing_abs_gt_90deg": _share(b > 90, fb),
            "goal_d_gt_6m": _share(d > 6, fd),
            "goal_d_gt_12m": _share(d > 12, fd),
            "goal_d_lt_2m": _share(d < 2, fd),
            "yaw_rate_abs_gt_20dps": _share(w > 20, fw),
            "turn_8s_abs_gt_30deg": _share(turn > 30, ft),
            "turn_8s_abs_gt_60deg": _share(turn > 60, ft),
        }
    return out


def training_goal_summary(goals: pl.DataFrame, split_info: SplitInfo | None = None) -> dict[str, Any]:
    """:func:`distribution_summary` of :func:`training_goals`' frame, with the goal strategies' shares and
    goal distances, the samples' logs and (given its :class:`~mimic_core.curation.splits.SplitInfo`) the
    split scheme."""
    out = distribution_summary(goals)
    out["logs"] = int(goals["log"].n_unique()) if goals.height else 0
    strategies = {}
    if goals.height and "goal_strategy" in goals.columns:
        for name in sorted(goals["goal_strategy"].drop_nulls().unique().to_list()):
            part = goals.filter(pl.col("goal_strategy") == name)
            strategies[name] = {
                "share": round(part.height / goals.height, 4),
                "goal_d_m": _quantiles(part["goal_d_m"].to_numpy().astype(np.float64)),
                "abs_goal_bearing_deg": _quantiles(np.abs(part["goal_bearing_deg"].to_numpy())),
            }
    out["goal_strategies"] = strategies
    if split_info is not None:
        out["split_scheme"] = split_info.to_dict()
    return out


__all__ = [
    "LABELS",
    "QUANTITIES",
    "TURN_HORIZON_S",
    "distribution_summary",
    "future_turn",
    "read_goal_catalog",
    "training_goal_summary",
    "training_goals",
]
