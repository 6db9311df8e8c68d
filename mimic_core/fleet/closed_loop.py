"""Closed-loop drives in a fleet index: each drive's outcome, and failure rate per tag (:func:`failures_by_tag`).

A drive saved by ``mimic closed-loop --save-logs`` is an MCAP log
(:mod:`mimic_core.eval.closed_loop.logs`) that ``mimic index`` indexes like any
other; :func:`drive_outcome` reads its outcome (metadata
``mimic.closed_loop.outcome``, else the ``/closed_loop/outcome`` message) and
the index keeps it in the log's manifest entry under ``closed_loop``
(null for a log that is not a drive).

:func:`failures_by_tag` joins the outcomes with the frames' tags: per tag, the
drives that met it (at least one frame carries it), how many of those failed
(outcome not ``reached``) and the failure rate; and the failures *at* the tag:
drives whose failure (the outcome's time, the end of the drive) falls inside
one of the tag's events or at most ``window_s`` (default
:data:`AT_WINDOW_S`) after it ended, that is, a frame carrying the tag lies in
the ``window_s`` before the failure, split by :data:`FAILURE_KINDS`.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np
import polars as pl

from mimic_core.fleet.query import ALL_ROW, QueryError, hit_frames, open_frames, tag_names
from mimic_core.fleet.store import read_manifest
from mimic_core.io.layout import OUTCOME_TOPIC, SCENE_TOPIC
from mimic_core.io.log import Log

#: a failure counts "at" a tag when a frame carrying the tag lies this long (s) or less before it
AT_WINDOW_S = 3.0
#: how a drive fails: its outcome, a collision split by what was hit
FAILURE_KINDS = ("collision_person", "collision_obstacle", "left_walkable", "stalled", "time_out")
#: columns of :func:`failures_by_tag`'s table (then one ``at_<kind>`` column per :data:`FAILURE_KINDS`)
TAG_FAILURE_COLUMNS = ("tag", "drives", "failed", "failure_rate", "failed_at", "at_rate")


def failure_kind(outcome: str, detail: str | None) -> str | None:
    """The :data:`FAILURE_KINDS` entry of an outcome (None for ``reached``)."""
    if outcome == "reached":
        return None
    if outcome == "collision":
        return "collision_person" if detail == "person" else "collision_obstacle"
    return outcome


def drive_outcome(log: Log) -> dict[str, Any] | None:
    """The closed-loop outcome of an open log, or None when it is not a saved closed-loop drive:
    ``{"outcome", "detail", "kind", "end_ns", "start_ns", "time_s", "interventions", "policy"}``
    (``end_ns``: log time of the outcome, the drive's end; ``start_ns``: of its start)."""
    meta = log.metadata.get("mimic.closed_loop.outcome")
    ids = [c.id for c in log.channels if c.topic == OUTCOME_TOPIC]
    if meta is None and not ids:
        return None
    outcome: str | None = meta.get("outcome") if meta else None
    detail: str | None = meta.get("detail") if meta else None
    end_ns = int(meta["end_ns"]) if meta and meta.get("end_ns") else None
    if outcome is None or end_ns is None:  # a log saved before end_ns was in the metadata: the outcome message
        for m in log.file.iter_messages(ids):
            doc = json.loads(bytes(m.data))
            outcome = outcome or doc.get("outcome")
            detail = detail if meta else doc.get("detail")
            end_ns = int(m.log_time)
            break
    if outcome is None or end_ns is None:
        return None
    if detail in ("None", ""):
        detail = None
    start = [c.id for c in log.channels if c.topic == SCENE_TOPIC]
    start_ns = next((int(m.log_time) for m in log.file.iter_messages(start)), None)
    info = log.metadata.get("mimic.closed_loop") or {}
    return {
        "outcome": outcome,
        "detail": detail,
        "kind": failure_kind(outcome, detail),
        "end_ns": end_ns,
        "start_ns": start_ns,
        "time_s": float(meta["time_s"]) if meta and meta.get("time_s") else None,
        "interventions": int(meta["interventions"]) if meta and meta.get("interventions") else 0,
        "policy": info.get("policy"),
    }


def index_drives(fleet_dir: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """The index's closed-loop drives: log key -> :func:`drive_outcome`'s entry (logs with frames only)."""
    logs = read_manifest(fleet_dir).get("logs", {})
    return {k: e["closed_loop"] for k, e in logs.items() if e.get("rows") and e.get("closed_loop")}


def failures_by_tag(
    fleet_dir: str | os.PathLike,
    *,
    query: str | None = None,
    window_s: float = AT_WINDOW_S,
    frames: pl.LazyFrame | None = None,
) -> tuple[pl.DataFrame, pl.DataFrame, dict[str, Any]]:
    """Closed-loop failure rate per tag over the index's drives (module docstring): one row per tag
    (:data:`TAG_FAILURE_COLUMNS`, then ``at_<kind>`` per :data:`FAILURE_KINDS`), worst failure rate first,
    then :data:`~mimic_core.fleet.query.ALL_ROW` (every drive with a hit frame). ``query``: only the query's
    hit frames count (a drive meets a tag on them; a failure is at a tag through them).

    Returns (the table, the drives: one row per drive with its outcome, ``tags`` met and ``tags_at``
    (the tags its failure is at), info: ``{"drives", "logs_not_drives", "window_s", "tags"}``). An index
    without a closed-loop drive is a :class:`~mimic_core.fleet.query.QueryError`.
    """
    if window_s < 0:
        raise QueryError(f"the window before a failure must be >= 0 s, got {window_s}")
    drives = index_drives(fleet_dir)
    logs = read_manifest(fleet_dir).get("logs", {})
    if not drives:
        raise QueryError(
            f"{fleet_dir}: no closed-loop drive in the index (index the logs of mimic closed-loop --save-logs; "
            "an index made before drives were recognised needs mimic index again)"
        )
    lf = open_frames(fleet_dir) if frames is None else frames
    tags = tag_names(lf.collect_schema())
    base = hit_frames(fleet_dir, lf, query, ["log", "t_ns", *tags])
    df = base.filter(pl.col("log").is_in(list(drives))).sort("log", "t_ns").collect()
    win = int(round(window_s * 1e9))
    rows: list[dict[str, Any]] = []
    by_log = {k: part for (k,), part in df.partition_by("log", as_dict=True).items()}
    for key in sorted(drives):
        d = drives[key]
        part = by_log.get(key)
        if part is None:
            continue
        hit = part["_hit"].to_numpy().astype(bool)
        t = part["t_ns"].to_numpy()
        flags = part.select(tags).to_numpy().astype(bool) if tags else np.zeros((part.height, 0), bool)
        failed = d["kind"] is not None
        end = int(d["end_ns"])
        near = hit & (t <= end) & (t >= end - win)
        met = flags[hit].any(axis=0) if hit.any() else np.zeros(len(tags), bool)
        at = flags[near].any(axis=0) if failed and near.any() else np.zeros(len(tags), bool)
        rows.append(
            {
                "log": key,
                "outcome": d["outcome"],
                "detail": d["detail"],
                "kind": d["kind"],
                "failed": failed,
                "end_ns": end,
                "end_s": (end - int(t.min())) / 1e9,
                "in_query": bool(hit.any()),
                "at_query": bool(failed and near.any()),
                "tags": [g for g, on in zip(tags, np.asarray(met, bool)) if on],
                "tags_at": [g for g, on in zip(tags, np.asarray(at, bool)) if on],
            }
        )
    drive_table = pl.DataFrame(
        rows,
        schema={
            "log": pl.String,
            "outcome": pl.String,
            "detail": pl.String,
            "kind": pl.String,
            "failed": pl.Boolean,
            "end_ns": pl.Int64,
            "end_s": pl.Float64,
            "in_query": pl.Boolean,
            "at_query": pl.Boolean,
            "tags": pl.List(pl.String),
            "tags_at": pl.List(pl.String),
        },
    )

    def row(name: str, met: pl.Series, at: pl.Series) -> dict[str, Any]:
        sel = drive_table.filter(met)
        n, nf = sel.height, int(sel["failed"].sum())
        at_rows = drive_table.filter(at & drive_table["failed"])
        out = {
            "tag": name,
            "drives": n,
            "failed": nf,
            "failure_rate": nf / n if n else None,
            "failed_at": at_rows.height,
            "at_rate": at_rows.height / n if n else None,
        }
        for k in FAILURE_KINDS:
            out[f"at_{k}"] = int((at_rows["kind"] == k).sum())
        return out

    table_rows = [row(g, drive_table["tags"].list.contains(g), drive_table["tags_at"].list.contains(g)) for g in tags]
    table_rows.append(row(ALL_ROW, drive_table["in_query"], drive_table["at_query"]))
    schema: dict[str, Any] = {
        "tag": pl.String,
        "drives": pl.Int64,
        "failed": pl.Int64,
        "failure_rate": pl.Float64,
        "failed_at": pl.Int64,
        "at_rate": pl.Float64,
        **{f"at_{k}": pl.Int64 for k in FAILURE_KINDS},
    }
    table = pl.DataFrame(table_rows, schema=schema)
    body = table.filter(pl.col("tag") != ALL_ROW).sort(
        "failure_rate", "drives", descending=[True, True], nulls_last=True, maintain_order=True
    )
    table = pl.concat([body, table.filter(pl.col("tag") == ALL_ROW)])
    info = {
        "drives": len(drives),
        "logs_not_drives": sorted(k for k, e in logs.items() if e.get("rows") and not e.get("closed_loop")),
        "window_s": window_s,
        "tags": tags,
    }
    return table, drive_table, info


__all__ = [
    "AT_WINDOW_S",
    "FAILURE_KINDS",
    "TAG_FAILURE_COLUMNS",
    "drive_outcome",
    "failure_kind",
    "failures_by_tag",
    "index_drives",
]
