"""Curate logs into a dataset catalog: one row per 5 Hz sample, as parquet.

``curate_log`` runs the pipeline on one log; ``curate`` runs it over many
(optionally in worker processes), skips logs already in the catalog with the
same content hash, settings and rules version (:data:`RULES_VERSION`),
reports and skips logs that fail to read, and writes the catalog atomically
(nothing when every log failed, so a catalog already there is kept). What the reader recovered from in a log
(``log.issues``: truncation, bad chunks, ...) is issued as a
:class:`~mimic_core.errors.LogWarning` while it is curated, wherever it runs,
and kept in the catalog's ``log_issues`` column. Reading the catalog back is a lazy polars scan,
so it scales to thousands of logs.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, overload

import numpy as np
import polars as pl

from mimic_core.curation import samples
from mimic_core.curation.config import CurationConfig
from mimic_core.curation.motion import estimate_motion
from mimic_core.curation.truth import truth_at
from mimic_core.errors import LogError, MimicError, NoCameraError
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_core.io.discover import find_logs_keyed
from mimic_core.io.hashing import content_hash
from mimic_core.io.truth import has_truth, read_truth
from mimic_core.io.windows import WINDOW_S, TrajectoryWindows, Window, continuing_turns
from mimic_core.parallel import Backend, map_logs

if TYPE_CHECKING:
    from mimic_core.io.log import Log

CATALOG_COLUMNS = (
    "log",
    "log_root",
    "log_hash",
    "config_hash",
    "rules_version",
    "t_ns",
    "frame",
    "segment",
    "x",
    "y",
    "yaw",
    "v",
    "w",
    "behavior",
    "abnormal",
    "abnormal_kind",
    "window_abnormal",
    "full_window",
    "keep",
    "weight",
    "goal_strategy",
    "goal_x",
    "goal_y",
    "goal_d",
    "goal_cos",
    "goal_sin",
    "split",
    "log_duration_s",
    "log_distance_m",
    "log_issues",
    "truth_behavior",
    "truth_abnormal",
    "truth_abnormal_kind",
    "camera",
)

#: column dtypes (what ``curate_log`` produces); a catalog without rows is written with these, so that
#: reading it (stats, audit) and adding logs to it later work as on any other catalog
_STR, _I64, _F64, _BOOL = pl.Utf8, pl.Int64, pl.Float64, pl.Boolean
CATALOG_SCHEMA: dict[str, pl.DataType | type[pl.DataType]] = {
    "log": _STR,
    "log_root": _STR,
    "log_hash": _STR,
    "config_hash": _STR,
    "rules_version": _STR,
    "t_ns": _I64,
    "frame": _I64,
    "segment": pl.Int32,
    "x": _F64,
    "y": _F64,
    "yaw": _F64,
    "v": _F64,
    "w": _F64,
    "behavior": _STR,
    "abnormal": _BOOL,
    "abnormal_kind": _STR,
    "window_abnormal": _BOOL,
    "full_window": _BOOL,
    "keep": _BOOL,
    "weight": _F64,
    "goal_strategy": _STR,
    "goal_x": _F64,
    "goal_y": _F64,
    "goal_d": _F64,
    "goal_cos": _F64,
    "goal_sin": _F64,
    "split": _STR,
    "log_duration_s": _F64,
    "log_distance_m": _F64,
    "log_issues": pl.List(pl.Utf8),
    "truth_behavior": _STR,
    "truth_abnormal": _BOOL,
    "truth_abnormal_kind": _STR,
    "camera": _STR,
}


def config_hash(cfg: CurationConfig) -> str:
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


#: The version of curation's rules (behaviour classes, abnormal masks, goals, balancing) as code, not
#: settings: a log curated under another version is curated again, as one curated with other settings is.
#: Raise it with every change to what a log's rows come out as. 1: catalogs without the column (null);
#: 2: the spin-in-place mask reads the yaw rate as its median magnitude over +-0.1 s, signed by its mean
#: (a spin out and back no longer cancels), the fleet index's ``turn_rate``.
RULES_VERSION = "2"

#: columns a catalog written before logs were keyed by their path (and their root recorded), before the
#: camera of its samples was recorded (null: the log's default camera), or before the rules had a version,
#: lacks; reading and adding to such a catalog fill them with nulls
LATER_COLUMNS = ("log_root", "camera", "rules_version")


def split_of(log_name: str, cfg: CurationConfig) -> str:
    """train/val/test by a stable hash of the log's key (same log, same split, everywhere; a flat folder's
    keys are file names, so its splits are those of catalogs keyed by file name)."""
    u = int(hashlib.sha256(f"{cfg.seed}:{log_name}".encode()).hexdigest()[:12], 16) / float(1 << 48)
    a, b, _ = cfg.split
    return "train" if u < a else ("val" if u < a + b else "test")


def _seed_for(log_hash: str, cfg: CurationConfig) -> int:
    return int(hashlib.sha256(f"{cfg.seed}:{log_hash}".encode()).hexdigest()[:15], 16)


def curate_log(
    path: str | os.PathLike,
    cfg: CurationConfig | None = None,
    *,
    log_hash: str | None = None,
    roles: dict | None = None,
    key: str | None = None,
    root: str | os.PathLike | None = None,
    window_s: float = WINDOW_S,
) -> pl.DataFrame:
    """One log's samples as a DataFrame with :data:`CATALOG_COLUMNS` (weights filled by ``curate``).

    key: the log's key (:func:`~mimic_core.io.discover.find_logs_keyed`; default its file name);
    root: the folder it was found under (default its folder). The trajectory and the truth are read
    ``window_s`` seconds of log time at a time (:mod:`~mimic_core.io.windows`), so that memory is
    bounded by the window and the samples, not by the log's length; a log no longer than that is
    read whole.
    """
    cfg = cfg or CurationConfig()
    path = Path(path)
    key = key or path.name
    root = str(Path(root).resolve() if root is not None else path.resolve().parent)
    log_hash = log_hash or content_hash(path)
    with open_log(path, roles=roles, camera=cfg.camera) as log:
        windows = TrajectoryWindows(log, window_s)
        outline = windows.outline
        if not log.has_camera:
            raise NoCameraError(path, "has no camera image topic; curation needs camera frames")
        if len(outline) < 2:
            raise MimicError(f"{path}: no usable trajectory (odometry, pose or GPS) to curate")
        frame_t = log.frames.t_ns
        camera = log.camera_name if cfg.camera is not None else None  # null: the log's default camera
        fidx, seg = samples.sample_grid(frame_t, outline.t_ns, outline.segment, cfg.sample_hz)
        t_ns = frame_t[fidx]
        local = _LocalColumns(len(fidx), has_truth(log))
        for window in windows:
            # The truth is read window by window too, after the window's state: the decoded truth is never
            # held beside the whole state (prefetch would keep every message, some 100 MB for an hour).
            local.fill(window, t_ns, seg, cfg, log)
        issues = [i.message for i in log.issues]
    duration_s, distance_m = outline.duration_s, outline.distance_m
    del windows, outline  # the whole log's pose times: not needed past here
    n = len(fidx)

    def same(value: str | None) -> pl.Series:  # one text in every row
        return pl.repeat(value, n, dtype=pl.Utf8, eager=True)

    behavior, kinds = local.behavior, local.kinds
    abnormal = np.array([k is not None for k in kinds], bool)
    full = samples.full_window(seg, cfg)
    window_abn = samples.window_touches(abnormal, cfg)
    rng = np.random.default_rng(_seed_for(log_hash, cfg))
    goal = samples.goals(fidx, seg, local.x, local.y, local.yaw, cfg, rng)
    keep = samples.balance(behavior, full & ~abnormal & (behavior != "reversing"), cfg, rng)
    cols = {
        "log": same(key),
        "log_root": same(root),
        "log_hash": same(log_hash),
        "config_hash": same(config_hash(cfg)),
        "rules_version": same(RULES_VERSION),
        "t_ns": t_ns.astype(np.int64),
        "frame": fidx.astype(np.int64),
        "segment": seg.astype(np.int32),
        "x": local.x,
        "y": local.y,
        "yaw": local.yaw,
        "v": local.v,
        "w": local.w,
        "behavior": behavior.astype(str),
        "abnormal": abnormal,
        "abnormal_kind": pl.Series(list(kinds), dtype=pl.Utf8),
        "window_abnormal": window_abn,
        "full_window": full,
        "keep": keep,
        "weight": np.zeros(n),
        **{k: (v_.astype(str) if k == "goal_strategy" else v_) for k, v_ in goal.items()},
        "split": same(split_of(key, cfg)),
        "log_duration_s": np.full(n, duration_s),
        "log_distance_m": np.full(n, distance_m),
        "log_issues": pl.Series([issues], dtype=pl.List(pl.Utf8)).gather(np.zeros(n, np.int64)),
        "truth_behavior": pl.Series(list(local.truth_behavior), dtype=pl.Utf8),
        "truth_abnormal": pl.Series(list(local.truth_abnormal), dtype=pl.Boolean),
        "truth_abnormal_kind": pl.Series(list(local.truth_kind), dtype=pl.Utf8),
        "camera": same(camera),
    }
    return pl.DataFrame(cols).select(CATALOG_COLUMNS)


class _LocalColumns:
    """The sample columns that need the full-rate trajectory around each sample (state, cleaned heading,
    behaviour, abnormal kind, truth), filled a trajectory window at a time; arrays (S,)."""

    def __init__(self, n: int, with_truth: bool) -> None:
        self.x, self.y, self.yaw, self.v, self.w = (np.full(n, np.nan) for _ in range(5))
        self.behavior = np.full(n, "straight", dtype=object)
        self.kinds = np.full(n, None, dtype=object)
        self.truth_behavior = np.full(n, None, dtype=object)
        self.truth_abnormal = np.full(n, None, dtype=object)
        self.truth_kind = np.full(n, None, dtype=object)
        self.with_truth = with_truth
        #: (sample index, segment, cleaned heading) of the last sample of the window before: a heading is
        #: unwrapped from where its window's trajectory starts, so a later window's is shifted by whole
        #: turns to continue it
        self._last: tuple[int, int, float] | None = None

    def fill(self, window: Window, t_ns: np.ndarray, seg: np.ndarray, cfg: CurationConfig, log: Log) -> None:
        """Fill the samples at ``t_ns`` (S,) of segments ``seg`` (S,) that belong to ``window``."""
        idx = np.flatnonzero(window.holds(t_ns))
        traj = window.trajectory
        if not len(idx) or len(traj) < 2:
            return
        motion = estimate_motion(traj)
        t0 = traj.t_ns[0]
        t_s = motion.t_s
        tq = (t_ns[idx] - t0) / 1e9
        st = traj.states_at(t_ns[idx])
        yaw = np.interp(tq, t_s, motion.yaw)
        if self._last is not None:
            j, s, before = self._last
            again = np.interp((t_ns[j] - t0) / 1e9, t_s, motion.yaw)  # the same sample, seen from this window
            yaw = np.where(seg[idx] == s, yaw + continuing_turns(before, float(again)), yaw)
        self.x[idx], self.y[idx], self.v[idx], self.w[idx], self.yaw[idx] = st["x"], st["y"], st["v"], st["w"], yaw
        self._last = (int(idx[-1]), int(seg[idx[-1]]), float(yaw[-1]))
        v = np.where(np.isfinite(traj.v), traj.v, 0.0)
        self.behavior[idx] = samples.classify(tq, t_s, v, motion, cfg)
        gaps_s = [((a - t0) / 1e9, (b - t0) / 1e9) for a, b in traj.gaps]
        self.kinds[idx] = samples.abnormal_kinds(tq, motion, gaps_s, cfg.abnormal_margin_s)
        if self.with_truth:
            # truth_at looks at the nearest truth frame and those within the abnormal margin: a second more
            # than that margin of truth either side of the window (its JSON is most of curation's time)
            reach = int((cfg.abnormal_margin_s + 1.0) * 1e9)
            lo = None if window.start_ns is None else window.start_ns - reach
            hi = None if window.end_ns is None else window.end_ns + reach
            truth = read_truth(log, lo, hi)
            if truth is not None:
                tb, ta, tk = truth_at(t_ns[idx], truth, cfg.abnormal_margin_s)
                self.truth_behavior[idx], self.truth_abnormal[idx], self.truth_kind[idx] = tb, ta, tk


@overload
def assign_weights(df: pl.DataFrame) -> pl.DataFrame: ...
@overload
def assign_weights(df: pl.LazyFrame) -> pl.LazyFrame: ...
def assign_weights(df: pl.DataFrame | pl.LazyFrame) -> pl.DataFrame | pl.LazyFrame:
    """Inverse class frequency among kept samples, normalised to mean 1; dropped samples weigh 0.

    Lazy in, lazy out (eager in, eager out). The class counts are gathered first (a small query over
    ``keep`` and ``behavior``), so the weights are one mapped column: no join holds the catalog.
    """
    lf = df.lazy()
    counts = lf.filter(pl.col("keep")).group_by("behavior").agg(pl.len().alias("n")).collect()
    total, classes = int(counts["n"].sum()), counts.height
    per_class = {b: total / (classes * n) for b, n in counts.iter_rows()}
    weight = (
        pl.when(pl.col("keep"))
        .then(pl.col("behavior").replace_strict(per_class, default=0.0, return_dtype=pl.Float64))
        .otherwise(0.0)
        .cast(pl.Float64)
    )
    out = lf.with_columns(weight.alias("weight")).select(CATALOG_COLUMNS)
    return out.collect() if isinstance(df, pl.DataFrame) else out


@dataclass
class CurateResult:
    """What :func:`curate` did; logs named by their keys (paths under the folders they were found in)."""

    catalog: Path
    processed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (log, one-line reason)
    rows: int = 0
    issues: dict[str, list[str]] = field(default_factory=dict)  # log curated now -> what was recovered in it
    #: whether ``catalog`` was written: not when every log failed (:attr:`nothing_curated`)
    written: bool = False

    @property
    def nothing_curated(self) -> bool:
        """Every log failed (none curated, none unchanged): the run wrote nothing, and a catalog already at
        ``catalog`` was left as it was."""
        return bool(self.failed) and not self.processed and not self.skipped


def _curate_one(args) -> pl.DataFrame:
    """Worker of :func:`curate`: one log's rows.

    A failure is reported, and the log's warnings are brought back to the caller, by
    :func:`~mimic_core.parallel.map_logs`.
    """
    found, cfg, log_hash = args
    return curate_log(found.path, cfg, log_hash=log_hash, key=found.key, root=found.root)


def curate(
    inputs: Iterable[str | os.PathLike],
    out: str | os.PathLike,
    cfg: CurationConfig | None = None,
    *,
    workers: int = 1,
    progress: Callable[[str], None] | None = None,
    backend: str | Backend | None = None,
) -> CurateResult:
    """Curate many logs into ``out`` (parquet); see module docstring.

    backend: where the per-log work runs (:func:`~mimic_core.parallel.map_logs`: ``process``, ``ray``, a
    :class:`~mimic_core.parallel.Backend`; default: worker processes when ``workers > 1``).
    """
    cfg = cfg or CurationConfig()
    out = Path(out)
    # Logs are keyed by their path under the folder they were found in: same-named logs of two robots
    # stay apart, and two logs with one key are refused (find_logs_keyed).
    logs = find_logs_keyed(inputs)
    res = CurateResult(out)
    chash = config_hash(cfg)
    existing = None
    known: dict[str, str] = {}
    #: (file name, hash) -> the bare-name key an older catalog gave a log now found under a longer key
    bare: dict[tuple[str, str], str] = {}
    if out.exists():
        existing = scan_catalog(out)
        names = set(existing.collect_schema().names())
        if set(CATALOG_COLUMNS) - set(LATER_COLUMNS) <= names:
            existing = with_later_columns(existing)
            current = (pl.col("config_hash") == chash) & (pl.col("rules_version") == RULES_VERSION)
            seen = existing.filter(current).select("log", "log_hash").unique().collect()
            known = dict(seen.iter_rows())
            every = existing.select("log", "log_hash").unique().collect()
            bare = {(k, h): k for k, h in every.iter_rows() if k and "/" not in k}
        else:
            existing = None  # an older layout: rebuild
    todo = []
    superseded: set[str] = set()  # rows keyed by a bare file name, of logs now keyed by their path
    for found in logs:
        try:
            h = content_hash(found.path)
        except MimicError as e:
            res.failed.append((found.key, str(e)))
            if progress:
                progress(found.key)
            continue
        old = bare.get((found.path.name, h)) if found.key != found.path.name else None
        if old is not None:  # curated before logs had keys: its rows go, the log is curated again under its key
            superseded.add(old)
        if known.get(found.key) == h:
            res.skipped.append(found.key)
            if progress:
                progress(found.key)
        else:
            todo.append((found, cfg, h))
    frames: list[pl.DataFrame] = []
    for o in map_logs(_curate_one, todo, workers, name=lambda job: str(job[0].path), backend=backend):
        key = o.item[0].key
        if o.ok:
            res.processed.append(key)
            frames.append(o.value)
            if o.value.height and o.value["log_issues"][0].len():
                res.issues[key] = o.value["log_issues"][0].to_list()
        else:
            res.failed.append((key, o.error or "failed"))
        if progress:
            progress(key)
    if res.nothing_curated:  # a failed run writes nothing: no empty catalog, and an earlier one is kept whole
        return res
    # Keep earlier rows of logs not redone now; rows of redone or now-failing logs are replaced/dropped.
    # Lazily: the old catalog is streamed through, never loaded whole.
    drop = sorted(set(res.processed) | {n for n, _ in res.failed} | superseded)
    parts = [existing.filter(~pl.col("log").is_in(drop))] if existing is not None else []
    # Each log's rows come in time order, so new logs alone, in key order, are the catalog's order
    # already: only rows kept from an earlier catalog make the (whole-catalog) sort necessary.
    frames.sort(key=lambda df: df["log"][0] if df.height else "")
    parts.extend(df.lazy() for df in frames)
    if parts:
        catalog = assign_weights(pl.concat(parts, how="vertical_relaxed"))
        if existing is not None:
            catalog = catalog.sort("log", "t_ns")
    else:
        catalog = pl.LazyFrame(schema=CATALOG_SCHEMA)
    with atomic_write(out) as tmp:
        catalog.sink_parquet(tmp)
    res.written = True
    res.rows = pl.scan_parquet(out).select(pl.len()).collect().item()
    return res


def catalog_cameras(df: pl.DataFrame) -> dict[str, str]:
    """log -> the camera its samples were curated from, for the logs curated with a named one (``--camera``;
    the others, and every log of a catalog older than the ``camera`` column, use the log's default camera)."""
    if "camera" not in df.columns:
        return {}
    named = df.select("log", "camera").filter(pl.col("camera").is_not_null()).unique(subset="log", keep="first")
    return dict(named.iter_rows())


def with_later_columns(lf: pl.LazyFrame) -> pl.LazyFrame:
    """A catalog scan with the :data:`LATER_COLUMNS` an older catalog lacks, as nulls, in catalog order."""
    names = lf.collect_schema().names()
    missing = [pl.lit(None, dtype=CATALOG_SCHEMA[c]).alias(c) for c in LATER_COLUMNS if c not in names]
    return (lf.with_columns(missing) if missing else lf).select(CATALOG_COLUMNS)


def catalog_log_roots(catalog: str | os.PathLike) -> list[Path]:
    """Where a catalog's logs were found when it was made (its ``log_root`` values, those still there),
    then the catalog's own folder: the default roots to look for its logs under."""
    p = Path(catalog)
    roots: list[Path] = []
    lf = scan_catalog(p)
    if "log_root" in lf.collect_schema().names():
        for r in lf.select(pl.col("log_root").drop_nulls().unique()).collect()["log_root"].sort().to_list():
            if Path(r).is_dir():
                roots.append(Path(r))
    parent = p.resolve().parent
    if parent not in roots:
        roots.append(parent)
    return roots


def scan_catalog(path: str | os.PathLike) -> pl.LazyFrame:
    """The catalog as a lazy polars scan (filters and aggregations push down)."""
    p = Path(path)
    if not p.exists():
        raise LogError(p, "no such catalog")
    try:
        lf = pl.scan_parquet(p)
        lf.collect_schema()
        return lf
    except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
        raise LogError(p, f"not a parquet catalog ({type(e).__name__}: {str(e).splitlines()[0]})") from None
