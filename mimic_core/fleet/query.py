"""Queries over a fleet index: frames by a tag expression or full SQL, their events, and a policy's errors per tag.

A query is one of two forms:

- full SQL (polars SQL) when the text starts with ``SELECT`` or ``WITH``, over one table named ``frames``
  (every column of :data:`~mimic_core.fleet.schema.FRAME_COLUMNS` and one Boolean column per tag):
  ``SELECT log, count(*) AS n FROM frames WHERE night GROUP BY log``;
- else a condition on a frame, the ``WHERE`` clause of ``SELECT * FROM frames``:
  ``crossing_street and night and pedestrian_crossing_ahead``, ``person_ahead_m < 2 and not night``
  (SQL, so ``and`` / ``or`` / ``not`` in any case, comparisons, ``is null``, parentheses).

:func:`run_query` checks the query against the index's columns (a query that does not parse says where, a
column that does not exist names those that do: a :class:`QueryError`) and returns it lazily, so filters and
projections push down to the index's parquet parts. :func:`query_events` turns the hit frames into events
(runs per log, merged over short gaps; :func:`~mimic_core.fleet.events.events`). :func:`match_error_logs`,
:func:`join_errors` and :func:`errors_by_tag` place a policy's per-sample errors (``mimic eval --per-sample``)
on the index's frames (by log key, the errors' ``log`` possibly a bare file name; the nearest frame in
time) and give the table of error and failure rate per tag.
"""

from __future__ import annotations

import difflib
import hashlib
import os
import re
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.errors import MimicError
from mimic_core.fleet.events import events
from mimic_core.fleet.schema import FRAME_COLUMNS
from mimic_core.fleet.store import INDEX_JSON, read_manifest, scan_index
from mimic_core.fleet.tags import TAGS
from mimic_core.io.atomic import atomic_write
from mimic_core.io.discover import key_matches, resolve_log_keys

#: the one table a query reads
TABLE = "frames"
#: rows per row group of the consolidated copy (:func:`open_frames`): filters skip whole groups by their stats
COMPACT_ROW_GROUP = 65_536
#: a frame counts for at most this long (a longer gap between two frames of a log is not driving time)
MAX_FRAME_SPAN_S = 1.0
#: columns of :func:`errors_by_tag`'s table
TAG_ERROR_COLUMNS = (
    "tag",
    "samples",
    "mean",
    "median",
    "p90",
    "failure_rate",
    "failures",
    "fleet_hours",
    "fleet_km",
)
#: the row of :func:`errors_by_tag` over every sample placed (not a tag)
ALL_ROW = "(all)"

_SQL_START = re.compile(r"^\s*(select|with)\b", re.I)
_POSITION = re.compile(r"(?:at Line: (\d+), Column: (\d+))|(?:line (\d+), column (\d+))", re.I)


class QueryError(MimicError):
    """A query that does not parse, or names a column the index does not have; one line that says where."""


def is_sql(text: str) -> bool:
    """Whether ``text`` is a full SQL query (starts with ``SELECT`` or ``WITH``), not a condition."""
    return bool(_SQL_START.match(text))


def to_sql(text: str) -> str:
    """The SQL of a query: full SQL as given, a condition as ``SELECT * FROM frames WHERE <condition>``."""
    text = text.strip().rstrip(";").strip()
    if not text:
        raise QueryError("query: empty (give a condition such as 'night and crossing_street', or SQL)")
    return text if is_sql(text) else f"SELECT * FROM {TABLE} WHERE {text}"


#: changes whenever the consolidated copy's layout does (its order, its row groups)
COMPACT_VERSION = "s1"
#: the folder of the index that holds :func:`open_frames`' consolidated copy of the parts
COMPACT_DIR = ".query"


def _index_digest(fleet_dir: Path) -> str:
    """A digest of the index as it is now: its ``index.json`` (``mimic index`` rewrites it last, after the
    parts, on every run), its bytes and time."""
    p = fleet_dir / INDEX_JSON
    st = p.stat()
    h = hashlib.sha256(p.read_bytes())
    h.update(f"{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:16]


def open_frames(fleet_dir: str | os.PathLike, *, compact: bool = True) -> pl.LazyFrame:
    """Every frame of the index, lazily, sorted by log and time: through a consolidated copy of its parts
    when ``compact``.

    One parquet part per log is what the index writes (:func:`~mimic_core.fleet.store.scan_index` reads
    them); opening thousands of parts costs about a millisecond each on every query, more than the query.
    So the first query after the index changed writes the parts once into one file,
    ``FLEET_DIR/.query/frames-<version>-<digest>.parquet`` (digest: of ``index.json``, which every indexing run
    rewrites after its parts), and every query reads that. A stale copy is removed when a new one is
    written; an index folder that cannot be written to is read part by part.
    """
    d = Path(fleet_dir)
    if not compact:
        return scan_index(d).sort("log", "t_ns")
    read_manifest(d)  # not an index: the one-line error
    digest = _index_digest(d)
    cache = d / COMPACT_DIR / f"frames-{COMPACT_VERSION}-{digest}.parquet"
    if not cache.is_file():
        parts = scan_index(d)  # no frames: the one-line error
        try:
            cache.parent.mkdir(exist_ok=True)
            # streamed, not sorted in memory: scan_index reads the parts in key order (Python's and polars'
            # string order are both by code point) and each part is sorted by time, so the copy is sorted by
            # (log, t_ns) as it is written, in memory of a few row groups whatever the fleet's size
            with atomic_write(cache) as tmp:
                parts.sink_parquet(tmp, row_group_size=COMPACT_ROW_GROUP, maintain_order=True)
        except OSError:
            return parts
        for old in cache.parent.glob("frames-*.parquet"):
            if old != cache:
                old.unlink(missing_ok=True)
    return pl.scan_parquet(cache)


def tag_names(schema: pl.Schema | dict) -> list[str]:
    """The tag columns of a frames table's schema: its Boolean columns that are not :data:`FRAME_COLUMNS`."""
    return [c for c, t in dict(schema).items() if c not in FRAME_COLUMNS and t == pl.Boolean]


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [""])[0]


def _where(text: str, sql: str, message: str) -> str:
    """`` at column N`` of the user's text (the condition's own columns for a condition), when polars said."""
    m = _POSITION.search(message)
    if not m:
        return " (at the end)" if "found: EOF" in message else ""
    col = int(m.group(2) or m.group(4))
    if sql != text.strip().rstrip(";").strip():  # a condition: its column within the WHERE clause
        col -= len(sql) - len(text.strip().rstrip(";").strip())
    return f" at column {max(col, 1)}"


def _problem(message: str) -> str:
    msg = re.sub(r"^sql parser error:\s*", "", message)
    msg = _POSITION.sub("", msg).replace("SQL at ,", "").strip().rstrip(",:")
    msg = re.sub(r"\s+at$", "", msg)
    return msg.replace("Expected: ", "expected ").replace(", found: ", ", found ")


def _unknown_column(name: str, columns: list[str], tags: list[str]) -> str:
    close = difflib.get_close_matches(name, columns, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    others = [c for c in columns if c not in tags]
    tag_list = ", ".join(tags) if tags else "none"
    return f"no column {name!r}{hint}; tags: {tag_list}; other columns: {', '.join(others)}"


def run_query(fleet_dir: str | os.PathLike, text: str, *, frames: pl.LazyFrame | None = None) -> pl.LazyFrame:
    """The query ``text`` (module docstring) over the index at ``fleet_dir`` (or the lazy ``frames`` given), lazy.

    Checked before it is returned: a :class:`QueryError` of one line if it does not parse (where), names a
    column the index lacks (the columns it has), or is not a query the SQL engine runs.
    """
    lf = open_frames(fleet_dir) if frames is None else frames
    sql = to_sql(text)
    schema = lf.collect_schema()
    columns = list(schema.names())
    ctx = pl.SQLContext({TABLE: lf}, allow_file_reads=False, allow_file_writes=False)
    try:
        out = ctx.execute(sql, eager=False)
        out.collect_schema()
    except pl.exceptions.ColumnNotFoundError as e:
        m = re.search(r'column "([^"]+)"', str(e)) or re.search(r"column '?([\w.]+)'?", str(e))
        name = m.group(1) if m else _first_line(e)
        raise QueryError(f"query {text.strip()!r}: {_unknown_column(name, columns, tag_names(schema))}") from None
    except (pl.exceptions.SQLInterfaceError, pl.exceptions.SQLSyntaxError, pl.exceptions.PolarsError) as e:
        msg = str(e).strip().replace("\n", " ")
        first = _first_line(e)
        raise QueryError(f"query {text.strip()!r}: {_problem(first)}{_where(text, sql, msg)}") from None
    return out


def collect_query(lf: pl.LazyFrame, text: str) -> pl.DataFrame:
    """Collect a query's lazy result; an error the engine meets only then (a type mismatch) is a
    :class:`QueryError` of one line."""
    try:
        return lf.collect()
    except pl.exceptions.PolarsError as e:
        raise QueryError(f"query {text.strip()!r}: {_first_line(e)}") from None


def query_hits(
    fleet_dir: str | os.PathLike, text: str, *, top: int | None = None, columns: list[str] | None = None
) -> pl.DataFrame:
    """The query's rows (of a condition: the hit frames, sorted by log and time), the first ``top`` only
    when given, ``columns`` only when given (those the result has)."""
    lf = run_query(fleet_dir, text)  # a condition keeps open_frames' order: by log and time
    if columns is not None:
        have = lf.collect_schema().names()
        lf = lf.select([c for c in columns if c in have])
    if top is not None:
        lf = lf.head(top)
    return collect_query(lf, text)


def query_events(
    fleet_dir: str | os.PathLike,
    text: str,
    *,
    name: str | None = None,
    merge_gap_s: float = 1.0,
    min_duration_s: float = 0.0,
    peak: str | pl.Expr | None = None,
    top: int | None = None,
) -> pl.DataFrame:
    """The query's hit frames as events (:data:`~mimic_core.fleet.events.EVENT_COLUMNS`): runs of hit frames
    per log, merged over gaps up to ``merge_gap_s``, at least ``min_duration_s`` long. ``peak``: a SQL
    expression (or polars expression) over the frame's columns whose smallest value is the event's peak frame
    (``person_ahead_m``; ``-speed`` for the fastest); without it, a query that is one tag's name peaks where
    the tag does (:data:`~mimic_core.fleet.tags.TAGS`), any other at the run's middle frame. ``top``: the
    longest ``top`` events only (longest first). ``name``: the events' ``name`` (default: the query's text).
    """
    lf = run_query(fleet_dir, text)
    have = lf.collect_schema().names()
    missing = [c for c in ("log", "t_ns", "frame") if c not in have]
    if missing:
        raise QueryError(f"query {text.strip()!r}: events need the columns log, t_ns and frame; it lacks {missing}")
    cols = [pl.col("log"), pl.col("t_ns"), pl.col("frame")]
    if peak is None:
        tag = next((t for t in TAGS if t.name == text.strip()), None)
        peak = tag.peak if tag is not None and tag.peak is not None and not is_sql(text) else None
    if isinstance(peak, str):
        try:
            peak_expr = pl.sql_expr(peak)
        except pl.exceptions.PolarsError as e:
            raise QueryError(f"--peak {peak!r}: {_problem(_first_line(e))}") from None
        cols.append(peak_expr.alias("_peak"))
    elif peak is not None:
        cols.append(peak.alias("_peak"))
    schema = lf.collect_schema()
    lf = lf.select(cols)
    try:
        lf.collect_schema()
    except pl.exceptions.ColumnNotFoundError as e:
        m = re.search(r'column "([^"]+)"', str(e))
        missing_name = m.group(1) if m else _first_line(e)
        raise QueryError(f"--peak {peak!r}: {_unknown_column(missing_name, have, tag_names(schema))}") from None
    hits = collect_query(lf, text)
    ev = events(
        hits,
        pl.lit(True),
        name=name if name is not None else text.strip(),
        merge_gap_s=merge_gap_s,
        min_duration_s=min_duration_s,
        peak=pl.col("_peak") if peak is not None else None,
    )
    if top is not None:
        ev = ev.sort("duration_s", "log", "start_ns", descending=[True, False, False]).head(top)
    return ev


def event_tags(fleet_dir: str | os.PathLike, ev: pl.DataFrame, *, frames: pl.LazyFrame | None = None) -> pl.Series:
    """Per event of ``ev`` (:data:`~mimic_core.fleet.events.EVENT_COLUMNS`), the tags true on at least one
    of its frames (``start_ns`` .. ``end_ns`` of its log), in the index's column order (the tag table's):
    a ``List(String)`` Series named ``tags``, one entry per row of ``ev``."""
    lf = frames if frames is not None else open_frames(fleet_dir)
    tags = tag_names(lf.collect_schema())
    out: list[list[str]] = [[] for _ in range(ev.height)]
    if ev.height and tags:
        keys = ev["log"].unique().to_list()
        df = lf.filter(pl.col("log").is_in(keys)).select("log", "t_ns", *tags).collect()
        starts, ends = ev["start_ns"].to_list(), ev["end_ns"].to_list()
        for (key,), part in df.partition_by("log", as_dict=True, maintain_order=False).items():
            part = part.sort("t_ns")
            t = part["t_ns"].to_numpy()
            flags = part.select(tags).to_numpy().astype(bool)  # (F, n_tags); a null tag reads False
            for j in np.flatnonzero((ev["log"] == key).to_numpy()).tolist():
                a = int(np.searchsorted(t, starts[j], "left"))
                b = int(np.searchsorted(t, ends[j], "right"))
                if b > a:
                    on = np.flatnonzero(np.any(flags[a:b], axis=0))
                    out[j] = [tags[k] for k in on.tolist()]
    return pl.Series("tags", out, dtype=pl.List(pl.String))


def with_frame_spans(frames: pl.LazyFrame, *, presorted: bool = False) -> pl.LazyFrame:
    """``frames`` (``log``, ``t_ns``, ``dist_m``) with ``span_s``: the time each frame stands for (to the next
    frame of its log, the last one its previous interval, at most :data:`MAX_FRAME_SPAN_S`), and ``span_m``:
    the distance driven meanwhile (same rule; 0 where ``dist_m`` is null or the span is a gap). Sorted by log
    and time; ``presorted``: they are already (:func:`open_frames`' are), so no sort."""
    lf = frames if presorted else frames.sort("log", "t_ns")
    lf = lf.with_columns(pl.col("log").rle_id().alias("_lid"))  # a log's frames are one run: compare numbers
    same_next = pl.col("_lid").shift(-1) == pl.col("_lid")
    same_prev = pl.col("_lid").shift(1) == pl.col("_lid")
    dt = (
        pl.when(same_next)
        .then(pl.col("t_ns").shift(-1) - pl.col("t_ns"))
        .when(same_prev)
        .then(pl.col("t_ns") - pl.col("t_ns").shift(1))
        .otherwise(0)
    )
    dd = (
        pl.when(same_next)
        .then(pl.col("dist_m").shift(-1) - pl.col("dist_m"))
        .when(same_prev)
        .then(pl.col("dist_m") - pl.col("dist_m").shift(1))
    )
    span = (dt / 1e9).clip(0.0, MAX_FRAME_SPAN_S)
    lf = lf.with_columns(span.alias("span_s"), dd.fill_null(0.0).abs().alias("span_m"))
    gap = pl.col("span_s") >= MAX_FRAME_SPAN_S
    return lf.with_columns(pl.when(gap).then(0.0).otherwise(pl.col("span_m")).alias("span_m")).drop("_lid")


def match_error_logs(error_logs: list[str], keys: list[str]) -> tuple[dict[str, list[str]], list[str]]:
    """Each per-sample errors file's ``log`` -> the index's log keys it may name: the key itself, else the keys
    that end with it (an older file's bare file name: several logs of one name in different folders are told
    apart by time in :func:`join_errors`), else the longest key it ends with (an absolute path).

    Returns (matched: the error log -> its candidate keys, not found).
    """
    key_set = set(keys)
    by_name: dict[str, list[str]] = {}
    for k in keys:
        by_name.setdefault(k.rsplit("/", 1)[-1], []).append(k)
    matched: dict[str, list[str]] = {}
    missing: list[str] = []
    for e in dict.fromkeys(error_logs):
        norm = str(e).replace("\\", "/")
        if norm in key_set:
            matched[e] = [norm]
            continue
        name = norm.rsplit("/", 1)[-1]
        suffix_of = [k for k in by_name.get(name, []) if key_matches(norm, k)]  # the error's path ends with k
        if suffix_of:
            most = max(len(k.split("/")) for k in suffix_of)
            matched[e] = sorted(k for k in suffix_of if len(k.split("/")) == most)
            continue
        ends_with = sorted(k for k in by_name.get(name, []) if key_matches(k, norm))  # k ends with the error's
        if ends_with:
            matched[e] = ends_with
        else:
            missing.append(e)
    return matched, missing


def join_errors(
    frames: pl.LazyFrame | pl.DataFrame,
    errors: pl.DataFrame,
    *,
    keys: dict[str, list[str]],
    tolerance_s: float = 0.25,
    columns: list[str] | None = None,
    presorted: bool = False,
) -> tuple[pl.DataFrame, int]:
    """Each per-sample error row (``errors``: ``log``, ``t_ns``, ...) with the columns of its nearest frame in
    ``frames`` (``log`` key, ``t_ns``, and ``columns``, default all) within ``tolerance_s``, among the logs
    its ``log`` may name (``keys``: :func:`match_error_logs`). Rows with no frame that near are left out, and
    so are rows that land in two logs at once (a bare file name, two logs of that name over the same time).
    The frame's time is ``frame_t_ns``; the row's log key is ``log``, the errors file's name for it
    ``error_log``. ``presorted``: ``frames`` are sorted by log and time already. Returns (the joined rows,
    how many were ambiguous)."""
    lf = frames.lazy()
    if columns is not None:
        lf = lf.select(list(dict.fromkeys(["log", "t_ns", *columns])))
    # the logs as integers (runs of the sorted frames), so that the as-of join groups by a number, not a string
    right = (
        (lf if presorted else lf.sort("log", "t_ns"))
        .with_columns(pl.col("t_ns").alias("frame_t_ns"))
        .with_columns(pl.col("log").rle_id().alias("_lid"))
        .collect()
    )
    ids = right.filter(pl.col("_lid") != pl.col("_lid").shift(1).fill_null(-1)).select("log", "_lid")
    pairs = [(e, k) for e, ks in keys.items() for k in ks]
    mapping = pl.DataFrame(
        {"error_log": [e for e, _ in pairs], "log": [k for _, k in pairs]},
        schema={"error_log": pl.String, "log": pl.String},
    ).join(ids, on="log", how="inner")
    left = (
        errors.lazy()
        .with_row_index("_row")
        .rename({"log": "error_log"})
        .join(mapping.lazy(), on="error_log", how="inner")
        .sort("_lid", "t_ns")
    )
    drop = [c for c in right.columns if c not in ("log", "t_ns", "_lid") and c in errors.columns]
    joined = (
        left.join_asof(
            right.lazy().drop("log", *drop),
            on="t_ns",
            by="_lid",
            strategy="nearest",
            tolerance=int(tolerance_s * 1e9),
            check_sortedness=False,
        )
        .filter(pl.col("frame_t_ns").is_not_null())
        .with_columns(pl.len().over("_row").alias("_n"))
        .drop("_lid")
        .collect()
    )
    ambiguous = joined.filter(pl.col("_n") > 1)["_row"].n_unique()
    return joined.filter(pl.col("_n") == 1).sort("_row").drop("_row", "_n"), ambiguous


def hit_frames(
    fleet_dir: str | os.PathLike,
    frames: pl.LazyFrame,
    query: str | None,
    columns: list[str],
    *,
    what: str = "joining",
) -> pl.LazyFrame:
    """``frames``' ``columns`` (in their order) with ``_hit``: whether the frame is one of the query's hits
    (every frame without a query). A condition is marked on each frame as it is read; full SQL must give its
    rows' ``log`` and ``t_ns`` (else a :class:`QueryError` saying ``what`` needs them)."""
    base = frames.select(columns)
    if query is not None and not is_sql(query):  # a condition: marked on each frame as it is read
        cond = query.strip().rstrip(";").strip()
        cols = ", ".join(f'"{c}"' for c in columns)
        return run_query(fleet_dir, f"SELECT {cols}, coalesce(({cond}), false) AS _hit FROM {TABLE}", frames=frames)
    if query is not None:
        hits = run_query(fleet_dir, query, frames=frames)
        have = hits.collect_schema().names()
        if "log" not in have or "t_ns" not in have:
            raise QueryError(f"query {query.strip()!r}: {what} needs its rows' log and t_ns")
        return base.join(
            hits.select("log", "t_ns").unique().with_columns(pl.lit(True).alias("_hit")),
            on=["log", "t_ns"],
            how="left",
            maintain_order="left",
        ).with_columns(pl.col("_hit").fill_null(False))
    return base.with_columns(pl.lit(True).alias("_hit"))


def errors_by_tag(
    fleet_dir: str | os.PathLike,
    errors: pl.DataFrame,
    *,
    query: str | None = None,
    metric: str = "minADE_1s",
    fail_above: float = 1.0,
    tolerance_s: float = 0.25,
    frames: pl.LazyFrame | None = None,
) -> tuple[pl.DataFrame, pl.DataFrame, dict]:
    """A policy's error and failure rate per tag (:data:`TAG_ERROR_COLUMNS`, one row per tag, worst failure
    rate first, then :data:`ALL_ROW`): for each tag, the samples whose nearest frame carries it, the mean /
    median / 90th percentile of ``metric`` (metres), the share of them above ``fail_above`` (failure rate),
    and the hours and km of the fleet that carry the tag (how much of it there is to learn from).
    ``query``: only the samples whose nearest frame is one of the query's hits, and only the hit frames'
    hours and km.

    ``errors``: a per-sample errors table (:func:`~mimic_core.eval.per_sample.read_per_sample`). Returns
    (the table, the samples placed on frames: :func:`join_errors`' rows with the tags, what was placed:
    ``{"samples", "placed", "logs_not_found", "ambiguous", "unplaced", ...}``).
    """
    if metric not in errors.columns:
        raise QueryError(f"--metric {metric!r}: not a column of the errors file ({', '.join(errors.columns)})")
    lf = open_frames(fleet_dir) if frames is None else frames
    schema = lf.collect_schema()
    tags = tag_names(schema)
    if frames is None:
        keys = [k for k, e in read_manifest(fleet_dir).get("logs", {}).items() if e.get("rows")]
    else:
        keys = lf.select("log").unique().collect()["log"].to_list()
    matched, missing = match_error_logs(errors["log"].unique().to_list(), keys)
    base = hit_frames(fleet_dir, lf, query, ["log", "t_ns", "frame", "dist_m", *tags], what="joining errors")
    presorted = frames is None  # open_frames' are
    spans = with_frame_spans(base, presorted=presorted).collect()
    err_cols = [c for c in ("sample_id", "log", "t_ns", metric) if c in errors.columns]
    joined, ambiguous = join_errors(
        spans.lazy().drop("span_s", "span_m", "dist_m"),
        errors.select(err_cols),
        keys=matched,
        tolerance_s=tolerance_s,
        presorted=True,  # with_frame_spans sorted them
    )
    placed = joined.height
    joined = joined.filter(pl.col("_hit")).drop("_hit")
    value = pl.col(metric)
    ok = joined.filter(value.is_not_null() & value.is_not_nan())

    def stats(df: pl.DataFrame, tag: str) -> dict:
        v = df[metric]
        n = df.height
        fails = int((v > fail_above).sum()) if n else 0
        return {
            "tag": tag,
            "samples": n,
            "mean": v.mean() if n else None,
            "median": v.median() if n else None,
            "p90": v.quantile(0.9) if n else None,
            "failure_rate": fails / n if n else None,
            "failures": fails,
        }

    rows = [stats(ok.filter(pl.col(t).fill_null(False)), t) for t in tags]
    rows.append(stats(ok, ALL_ROW))
    hit_spans = spans.filter(pl.col("_hit"))
    amounts = hit_spans.select(
        *[(pl.col("span_s") * pl.col(t).fill_null(False)).sum().alias(f"{t}/h") for t in tags],
        *[(pl.col("span_m") * pl.col(t).fill_null(False)).sum().alias(f"{t}/km") for t in tags],
        pl.col("span_s").sum().alias(f"{ALL_ROW}/h"),
        pl.col("span_m").sum().alias(f"{ALL_ROW}/km"),
    )
    for r in rows:
        r["fleet_hours"] = float(amounts[f"{r['tag']}/h"][0]) / 3600.0
        r["fleet_km"] = float(amounts[f"{r['tag']}/km"][0]) / 1000.0
    table = pl.DataFrame(
        rows,
        schema={
            "tag": pl.String,
            "samples": pl.Int64,
            "mean": pl.Float64,
            "median": pl.Float64,
            "p90": pl.Float64,
            "failure_rate": pl.Float64,
            "failures": pl.Int64,
            "fleet_hours": pl.Float64,
            "fleet_km": pl.Float64,
        },
    ).select(TAG_ERROR_COLUMNS)
    body = table.filter(pl.col("tag") != ALL_ROW).sort(
        "failure_rate", "samples", descending=[True, True], nulls_last=True
    )
    table = pl.concat([body, table.filter(pl.col("tag") == ALL_ROW)])
    info = {
        "samples": errors.height,
        "placed": placed,
        "in_query": ok.height,
        "logs_not_found": missing,
        "ambiguous": ambiguous,
        "unplaced": errors.height - placed - ambiguous,
        "metric": metric,
        "fail_above": fail_above,
        "tags": tags,
    }
    return table, ok, info


def worst_hits(joined: pl.DataFrame, metric: str, *, tag: str | None = None, top: int = 5) -> pl.DataFrame:
    """The ``top`` rows of a :func:`join_errors` table with the largest ``metric`` (of the tag ``tag`` only
    when given), worst first."""
    df = joined if tag is None else joined.filter(pl.col(tag).fill_null(False))
    df = df.filter(pl.col(metric).is_not_null() & pl.col(metric).is_not_nan())
    return df.sort(metric, descending=True).head(top)


def log_paths(
    fleet_dir: str | os.PathLike, keys: list[str], roots: list[str | os.PathLike] | None = None
) -> dict[str, Path]:
    """The files of the logs keyed ``keys``: under ``roots`` when given (a moved tree), else under the folder
    each was indexed under (the index's ``root``), found by
    :func:`~mimic_core.io.discover.resolve_log_keys`. Keys not found are left out."""
    if roots:
        return resolve_log_keys(keys, roots)
    logs = read_manifest(fleet_dir).get("logs", {})
    found: dict[str, Path] = {}
    by_root: dict[str, list[str]] = {}
    for k in keys:
        root = (logs.get(k) or {}).get("root")
        if root:
            by_root.setdefault(str(root), []).append(k)
    for root, ks in by_root.items():
        found.update(resolve_log_keys(ks, [root]))
    return found


def events_with_errors(ev: pl.DataFrame, placed: pl.DataFrame, metric: str) -> pl.DataFrame:
    """``ev`` (events) with ``samples``, ``mean_<metric>`` and ``max_<metric>``: the placed samples
    (:func:`errors_by_tag`'s second table) whose frame lies in the event, worst (largest max) first."""
    spans = ev.with_row_index("_event").select("_event", "log", "start_ns", "end_ns").sort("log", "start_ns")
    inside = (
        placed.select("log", pl.col("frame_t_ns").alias("t"), metric)
        .sort("log", "t")
        .join_asof(spans, left_on="t", right_on="start_ns", by="log", strategy="backward", check_sortedness=False)
        .filter(pl.col("_event").is_not_null() & (pl.col("t") <= pl.col("end_ns")))
        .group_by("_event")
        .agg(
            pl.len().cast(pl.Int64).alias("samples"),
            pl.col(metric).mean().alias(f"mean_{metric}"),
            pl.col(metric).max().alias(f"max_{metric}"),
        )
    )
    out = ev.with_row_index("_event").join(inside, on="_event", how="left").drop("_event")
    out = out.with_columns(pl.col("samples").fill_null(0))
    return out.sort(f"max_{metric}", descending=True, nulls_last=True, maintain_order=True)


def log_first_frames(frames: pl.LazyFrame, keys: list[str]) -> dict[str, int]:
    """The time of each log's first indexed frame (``keys`` only): what "seconds into the log" counts from."""
    if not keys:
        return {}
    df = frames.filter(pl.col("log").is_in(keys)).group_by("log").agg(pl.col("t_ns").min()).collect()
    return dict(zip(df["log"].to_list(), df["t_ns"].to_list()))


__all__ = [
    "ALL_ROW",
    "COMPACT_DIR",
    "COMPACT_ROW_GROUP",
    "MAX_FRAME_SPAN_S",
    "TABLE",
    "TAG_ERROR_COLUMNS",
    "QueryError",
    "collect_query",
    "errors_by_tag",
    "event_tags",
    "events_with_errors",
    "hit_frames",
    "is_sql",
    "join_errors",
    "log_first_frames",
    "log_paths",
    "match_error_logs",
    "open_frames",
    "query_events",
    "query_hits",
    "run_query",
    "tag_names",
    "to_sql",
    "with_frame_spans",
    "worst_hits",
]
