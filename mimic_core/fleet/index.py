"""Build a fleet index: every camera frame of many logs, measured and tagged, one parquet part per log.

:func:`build_index` finds the logs (:func:`~mimic_core.io.discover.find_logs_keyed`:
a log is keyed by its path under the folder it was found in), measures each
(:func:`~mimic_core.fleet.measure.measure_log`), joins the nearest catalog
sample, marks the tags (:func:`~mimic_core.fleet.tags.mark_tags`) and writes the
log's part atomically, through :func:`~mimic_core.parallel.map_logs` (so local
worker processes or Ray run the logs, as in curation). The layout is
:mod:`mimic_core.fleet.store`'s; ``index.json`` is written last, atomically.

Running it again:

- a log whose content hash, the index's settings (measurement, tag table
  version, columns) and the catalogs are unchanged is skipped;
- a log whose only change is the catalogs gets its catalog columns joined
  again (its frames are not measured again);
- the index holds exactly the logs given this run: a log indexed before but
  not given now is dropped from the manifest and its part removed (index a
  fleet's folder to keep all of it);
- a log that fails to open or read is listed in the manifest with its one-line
  error (and no part); the others are indexed; a damaged log that reads is
  indexed with what the reader recovered from (``log.issues``) in its
  ``log_warnings`` column and its manifest entry;
- a saved closed-loop drive (``mimic closed-loop --save-logs``) has its outcome in
  its manifest entry's ``closed_loop`` (:func:`~mimic_core.fleet.closed_loop.drive_outcome`;
  null for other logs); an entry from an index made before that is read from the
  log again (its frames are not measured again).

Catalog join: the catalog's rows of a log are those whose ``log`` names it
(a key, or an older catalog's bare file name: the index key ends with it, as
:func:`~mimic_core.io.discover.key_matches` reads it) and, where the catalog
has ``log_hash``, whose hash is the log's (two robots' ``log_000.mcap`` in a
bare-named catalog stay apart); each frame takes the nearest sample within
:data:`CATALOG_TOLERANCE_S`.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np
import polars as pl

from mimic_core.errors import ConfigError, LogError, MimicError
from mimic_core.fleet.closed_loop import drive_outcome
from mimic_core.fleet.events import events, is_one_log, one_log_spans
from mimic_core.fleet.measure import MEASURE_VERSION, MeasureConfig, measure_log
from mimic_core.fleet.schema import FRAME_COLUMNS, FRAME_SCHEMA, INDEX_FORMAT
from mimic_core.fleet.store import FRAMES_DIR, INDEX_JSON, PART_NAME, part_path
from mimic_core.fleet.tags import TAGS, TAGS_VERSION, mark_tags
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_core.io.discover import find_logs_keyed
from mimic_core.io.hashing import content_hash
from mimic_core.parallel import Backend, map_logs

#: a frame takes the catalog sample nearest it within this (s): the 5 Hz samples are 0.2 s apart
CATALOG_TOLERANCE_S = 0.25
CATALOG_COLUMNS = ("behavior", "abnormal", "abnormal_kind")


def index_settings(cfg: MeasureConfig | None = None) -> dict:
    """What the parts depend on besides the log and the catalogs (a change re-indexes every log)."""
    cfg = cfg or MeasureConfig()
    return {
        "measure": cfg.to_dict(),
        "measure_version": MEASURE_VERSION,
        "tags_version": TAGS_VERSION,
        "tags": [t.name for t in TAGS],
        "columns": list(FRAME_COLUMNS),
    }


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def catalog_hash(path: str | os.PathLike) -> str:
    """sha256 (16 hex digits) of a catalog file's bytes."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 22), b""):
                h.update(block)
    except OSError as e:
        raise LogError(path, f"unreadable catalog ({e.strerror or e})") from None
    return h.hexdigest()[:16]


@dataclass
class IndexResult:
    """What :func:`build_index` did. Logs are named by key."""

    fleet_dir: Path
    indexed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    rejoined: list[str] = field(default_factory=list)  # catalog columns joined again, not re-measured
    failed: list[tuple[str, str]] = field(default_factory=list)  # (key, one-line reason)
    removed: list[str] = field(default_factory=list)  # indexed before, not given now
    warnings: dict[str, list[str]] = field(default_factory=dict)  # key -> what the reader recovered from
    frames: int = 0  # every frame of the index (this run's and the skipped logs')
    hours: float = 0.0
    tags: dict[str, dict[str, float]] = field(default_factory=dict)  # tag -> {"events": n, "hours": h}
    drives: int = 0  # closed-loop drives of the index (logs with a closed_loop outcome)
    written: bool = False

    @property
    def nothing_indexed(self) -> bool:
        """Every log failed: nothing was written (an index already there was left as it was)."""
        return bool(self.failed) and not (self.indexed or self.skipped or self.rejoined)


# -- one log --------------------------------------------------------------------------------------------------


def _catalog_rows(catalogs: Iterable[str | os.PathLike], key: str, log_hash: str) -> pl.DataFrame | None:
    """The catalog samples of the log ``key`` (t_ns + CATALOG_COLUMNS), from every catalog, or None."""
    want = PurePosixPath(key).parts
    parts = []
    for c in catalogs:
        lf = pl.scan_parquet(Path(c))
        names = lf.collect_schema().names()
        if "log" not in names or "t_ns" not in names:
            raise LogError(c, "not a catalog (no log and t_ns columns)")
        logs = lf.select(pl.col("log").unique()).collect()["log"].to_list()
        mine = [lg for lg in logs if lg and _ends_with(want, str(lg))]
        if not mine:
            continue
        sel = lf.filter(pl.col("log").is_in(mine))
        if "log_hash" in names:
            sel = sel.filter(pl.col("log_hash") == log_hash)
        cols = [pl.col("t_ns").cast(pl.Int64)]
        for col in CATALOG_COLUMNS:
            dtype = FRAME_SCHEMA[col]
            cols.append(pl.col(col).cast(dtype) if col in names else pl.lit(None, dtype).alias(col))
        parts.append(sel.select(cols).collect())
    rows = pl.concat(parts) if parts else None
    return rows.sort("t_ns") if rows is not None and rows.height else None


def _ends_with(key_parts: tuple[str, ...], name: str) -> bool:
    """Whether a catalog's log ``name`` (a key or a bare file name) names the log keyed ``key_parts``."""
    have = PurePosixPath(name.replace("\\", "/")).parts
    return 0 < len(have) <= len(key_parts) and tuple(key_parts[len(key_parts) - len(have) :]) == have


def _join_catalog(frames: pl.DataFrame, rows: pl.DataFrame | None) -> pl.DataFrame:
    """``frames`` with CATALOG_COLUMNS from the nearest catalog sample (null without one)."""
    frames = frames.drop([c for c in CATALOG_COLUMNS if c in frames.columns])
    if rows is None:
        return frames.with_columns(pl.lit(None, FRAME_SCHEMA[c]).alias(c) for c in CATALOG_COLUMNS)
    joined = frames.sort("t_ns").join_asof(
        rows.rename({"t_ns": "_cat_t"}),
        left_on="t_ns",
        right_on="_cat_t",
        strategy="nearest",
        tolerance=int(CATALOG_TOLERANCE_S * 1e9),
        check_sortedness=False,
    )
    return joined.drop("_cat_t")


def _tag_summary(part: pl.DataFrame) -> dict[str, list[float]]:
    """tag -> [events, seconds] of one log's part (from its tag columns)."""
    out = {}
    one_log = is_one_log(part)
    for t in TAGS:
        if one_log:
            start, end = one_log_spans(part["t_ns"].to_numpy(), part[t.name].to_numpy(), t.merge_gap_s)
            out[t.name] = [len(start), float(np.sum((end - start) / 1e9))]
            continue
        ev = events(part, pl.col(t.name), name=t.name, merge_gap_s=t.merge_gap_s)
        out[t.name] = [ev.height, float(ev["duration_s"].sum()) if ev.height else 0.0]
    return out


def index_log(
    path: str | os.PathLike,
    key: str | None = None,
    *,
    root: str | os.PathLike | None = None,
    log_hash: str | None = None,
    catalogs: Iterable[str | os.PathLike] = (),
    cfg: MeasureConfig | None = None,
) -> pl.DataFrame:
    """One log's frames table: :data:`~mimic_core.fleet.schema.FRAME_COLUMNS` then one Boolean column per tag."""
    return _index_log(path, key, root=root, log_hash=log_hash, catalogs=catalogs, cfg=cfg)[0]


def _index_log(
    path: str | os.PathLike,
    key: str | None = None,
    *,
    root: str | os.PathLike | None = None,
    log_hash: str | None = None,
    catalogs: Iterable[str | os.PathLike] = (),
    cfg: MeasureConfig | None = None,
) -> tuple[pl.DataFrame, list[str], dict | None]:
    """:func:`index_log`'s table, what the reader recovered from in the log, and its closed-loop outcome
    (:func:`~mimic_core.fleet.closed_loop.drive_outcome`; None if it is not a drive)."""
    path = Path(path)
    key = key or path.name
    root = Path(root) if root is not None else path.resolve().parent
    log_hash = log_hash or content_hash(path)
    with open_log(path) as log:
        if not log.has_camera:
            raise LogError(path, "has no camera image topic; the index has one row per camera frame")
        df = measure_log(log, cfg)
        drive = drive_outcome(log)
        issues = [i.message for i in log.issues]
    n = df.height
    df = df.with_columns(
        pl.lit(key, pl.Utf8).alias("log"),
        pl.lit(str(root), pl.Utf8).alias("log_root"),
        pl.lit(log_hash, pl.Utf8).alias("log_hash"),
        pl.Series("log_warnings", [issues], dtype=pl.List(pl.Utf8)).gather(np.zeros(n, np.int64)),
    )
    df = _join_catalog(df, _catalog_rows(catalogs, key, log_hash))
    df = df.select(pl.col(c).cast(FRAME_SCHEMA[c]) for c in FRAME_COLUMNS)
    if not df["t_ns"].is_sorted():  # frames come in log-time order: this is for the odd log
        df = df.sort("t_ns")
    return mark_tags(df), issues, drive


#: rows per row group of an index part: an hour-long log's 72 000 frames are encoded a quarter at a time
PART_ROW_GROUP = 16384


def _write_part(out: Path, key: str, df: pl.DataFrame) -> None:
    p = part_path(out, key)
    with atomic_write(p) as tmp:
        df.write_parquet(tmp, metadata={"format": INDEX_FORMAT, "log": key}, row_group_size=PART_ROW_GROUP)


def _index_one(job: tuple) -> dict:
    """Worker of :func:`build_index`: index (or only re-join) one log, write its part; its summary."""
    path, key, root, log_hash, cfg, catalogs, out, rejoin_only = job
    out = Path(out)
    if rejoin_only:
        df = pl.read_parquet(part_path(out, key))
        cat = _catalog_rows(catalogs, key, log_hash)
        tags = [t.name for t in TAGS]
        df = _join_catalog(df, cat).select(*FRAME_COLUMNS, *tags).sort("t_ns")
        df = df.with_columns(pl.col(c).cast(FRAME_SCHEMA[c]) for c in CATALOG_COLUMNS)
        drive = _read_drive(path)
    else:
        df, warn, drive = _index_log(path, key, root=root, log_hash=log_hash, catalogs=catalogs, cfg=cfg)
    _write_part(out, key, df)
    if rejoin_only:
        warn = df["log_warnings"][0].to_list() if df.height else []
    t = df["t_ns"].to_numpy()
    return {
        "rows": df.height,
        "warnings": warn,
        "duration_s": (int(t.max()) - int(t.min())) / 1e9 if df.height > 1 else 0.0,
        "tags": _tag_summary(df),
        "closed_loop": drive,
    }


def _read_drive(path: str | os.PathLike) -> dict | None:
    """A log's closed-loop outcome, read without measuring it (an older index's entry lacks it)."""
    with open_log(path) as log:
        return drive_outcome(log)


# -- many logs ----------------------------------------------------------------------------------------------------


def _old_manifest(out: Path) -> dict:
    p = out / INDEX_JSON
    if not p.is_file():
        return {}
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return {}  # unreadable: rebuild
    return doc if doc.get("format") == INDEX_FORMAT else {}


def build_index(
    inputs: Iterable[str | os.PathLike] | str | os.PathLike,
    out: str | os.PathLike,
    *,
    catalogs: Iterable[str | os.PathLike] = (),
    workers: int = 1,
    backend: str | Backend | None = None,
    progress: Callable[[str], None] | None = None,
    cfg: MeasureConfig | None = None,
) -> IndexResult:
    """Index the logs ``inputs`` name into the folder ``out`` (see the module docstring).

    catalogs: ``mimic curate`` catalogs to join; workers/backend: as :func:`~mimic_core.parallel.map_logs`;
    progress(key) is called as each log is done (skipped ones included); cfg: how frames are measured.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: the index is a folder, and this is a file")
    found = find_logs_keyed(inputs)
    cats = [Path(c) for c in catalogs]
    for c in cats:
        if not c.is_file():
            raise LogError(c, "no such catalog")
    cat_info = [{"path": str(c.resolve()), "hash": catalog_hash(c)} for c in cats]
    cats_hash = _digest([c["hash"] for c in cat_info])
    settings = index_settings(cfg)
    s_hash = _digest(settings)
    old = _old_manifest(out)
    old_logs = old.get("logs", {}) if old.get("settings_hash") == s_hash else {}
    res = IndexResult(out)
    entries: dict[str, dict] = {}
    todo = []
    for f in found:
        try:
            h = content_hash(f.path)
        except MimicError as e:
            res.failed.append((f.key, str(e)))
            entries[f.key] = {"root": str(f.root), "hash": None, "rows": 0, "warnings": [], "error": str(e)}
            if progress:
                progress(f.key)
            continue
        prev: dict = old_logs.get(f.key) or {}
        same = bool(prev) and prev.get("hash") == h and not prev.get("error") and bool(prev.get("rows"))
        same = same and part_path(out, f.key).is_file()
        if same and prev.get("catalogs") == cats_hash:
            res.skipped.append(f.key)
            entries[f.key] = {**prev, "root": str(f.root)}
            if "closed_loop" not in prev:  # indexed before drives were recognised
                try:
                    entries[f.key]["closed_loop"] = _read_drive(f.path)
                except MimicError:
                    entries[f.key]["closed_loop"] = None
            if progress:
                progress(f.key)
            continue
        todo.append((f.path, f.key, f.root, h, cfg, [str(c) for c in cats], str(out), bool(same)))
    for o in map_logs(_index_one, todo, workers, name=lambda job: str(job[0]), backend=backend):
        path, key, root, h, *_rest, rejoin_only = o.item
        if o.ok:
            (res.rejoined if rejoin_only else res.indexed).append(key)
            v = o.value
            assert v is not None  # an outcome that is ok has its value
            entries[key] = {
                "root": str(root),
                "hash": h,
                "rows": v["rows"],
                "duration_s": v["duration_s"],
                "warnings": v["warnings"],
                "error": None,
                "catalogs": cats_hash,
                "tags": v["tags"],
                "closed_loop": v["closed_loop"],
            }
            if v["warnings"]:
                res.warnings[key] = v["warnings"]
        else:
            res.failed.append((key, o.error or "failed"))
            entries[key] = {"root": str(root), "hash": h, "rows": 0, "warnings": [], "error": o.error}
            part_path(out, key).unlink(missing_ok=True)
        if progress:
            progress(key)
    if res.nothing_indexed:
        return res
    res.removed = sorted(set(old.get("logs", {})) - set(entries))
    for key in res.removed:
        shutil.rmtree(part_path(out, key).parent, ignore_errors=True)
    for key, entry in entries.items():  # a failed log keeps no part from before
        if entry.get("error"):
            shutil.rmtree(part_path(out, key).parent, ignore_errors=True)
    doc = {
        "format": INDEX_FORMAT,
        "settings": settings,
        "settings_hash": s_hash,
        "tags_version": TAGS_VERSION,
        "catalogs": cat_info,
        "layout": f"{FRAMES_DIR}/log=<quoted key>/{PART_NAME}",
        "logs": {k: {"key": k, **entries[k]} for k in sorted(entries)},
    }
    with atomic_write(out / INDEX_JSON) as tmp:
        tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
    res.written = True
    _totals(res, doc)
    return res


def _totals(res: IndexResult, doc: dict) -> None:
    """Frames, hours and per-tag events and hours of the whole index, from its manifest."""
    tags: dict[str, dict[str, float]] = {t.name: {"events": 0, "hours": 0.0} for t in TAGS}
    for e in doc["logs"].values():
        res.frames += int(e.get("rows") or 0)
        res.drives += int(bool(e.get("rows") and e.get("closed_loop")))
        res.hours += float(e.get("duration_s") or 0.0) / 3600.0
        for name, (n, secs) in (e.get("tags") or {}).items():
            if name in tags:
                tags[name]["events"] += int(n)
                tags[name]["hours"] += float(secs) / 3600.0
    res.tags = tags


__all__ = ["CATALOG_TOLERANCE_S", "IndexResult", "build_index", "catalog_hash", "index_log", "index_settings"]
