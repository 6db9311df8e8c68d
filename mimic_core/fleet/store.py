"""Where a fleet index keeps its parts, and the one way to read it back.

Layout of ``FLEET_DIR``::

    index.json                       format, settings, and per log: key, root, hash, rows, warnings
    frames/log=<quoted key>/part.parquet   one log's frames (FRAME_COLUMNS + tag columns)

The ``log=`` folder names are hive-style for other tools, with the key
percent-quoted (a key is a relative path, ``robot1/2026-05-01/log_000.mcap``,
and its slashes must not nest folders). Readers never parse the folder name:
every part carries its ``log`` column, and :func:`scan_index` reads the parts
without hive partitioning.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from urllib.parse import quote

import polars as pl

from mimic_core.errors import LogError
from mimic_core.fleet.schema import INDEX_FORMAT

INDEX_JSON = "index.json"
FRAMES_DIR = "frames"
PART_NAME = "part.parquet"


def part_path(fleet_dir: str | os.PathLike, key: str) -> Path:
    """The parquet part of the log keyed ``key``."""
    return Path(fleet_dir) / FRAMES_DIR / f"log={quote(key, safe='')}" / PART_NAME


def read_manifest(fleet_dir: str | os.PathLike) -> dict:
    """``index.json`` of a fleet index; a :class:`~mimic_core.errors.LogError` naming the folder if it is none."""
    d = Path(fleet_dir)
    p = d / INDEX_JSON
    if not p.is_file():
        raise LogError(d, f"not a fleet index (no {INDEX_JSON}; make one with mimic index)")
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise LogError(p, f"unreadable fleet index manifest ({e})") from None
    if doc.get("format") != INDEX_FORMAT:
        raise LogError(p, f"not a {INDEX_FORMAT} manifest (format {doc.get('format')!r})")
    return doc


def scan_index(fleet_dir: str | os.PathLike) -> pl.LazyFrame:
    """Every frame of the index as one lazy scan (filters and projections push down to the parts)."""
    doc = read_manifest(fleet_dir)
    parts = [part_path(fleet_dir, k) for k, e in sorted(doc.get("logs", {}).items()) if e.get("rows")]
    parts = [p for p in parts if p.is_file()]
    if not parts:
        raise LogError(Path(fleet_dir), "the fleet index has no frames (every log failed or none was indexed)")
    return pl.scan_parquet(parts, hive_partitioning=False)


__all__ = ["FRAMES_DIR", "INDEX_JSON", "PART_NAME", "part_path", "read_manifest", "scan_index"]
