"""Reading saved .rrd files back in tests: entities, row counts, timelines, static flags."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def rrd_summary(path) -> dict[str, dict]:
    """entity path -> {"rows": temporal rows, "static": bool, "timelines": set, "columns": set}."""
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for ch in RrdReader(str(path)).stream().collect().stream():
        e = out.setdefault(ch.entity_path, {"rows": 0, "static": False, "timelines": set(), "columns": set()})
        if ch.is_static:
            e["static"] = True
        else:
            e["rows"] += ch.num_rows
        e["timelines"].update(ch.timeline_names)
        e["columns"].update(ch.to_record_batch().schema.names)
    return out


def rerun_cli() -> str:
    return str(Path(sys.executable).with_name("rerun"))


def rrd_verify(path) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)


def rrd_rows(path, entity: str, column: str) -> list[tuple[int | None, object]]:
    """Every row of one entity's component column: (frame, value as Python), in frame order (static: frame None)."""
    return [(f, v) for _, f, v in rrd_timed_rows(path, entity, column)]


def rrd_timed_rows(path, entity: str, column: str) -> list[tuple[int, int | None, object]]:
    """Every row of one entity's component column: (log_time ns, frame, value as Python), in log time order
    (static: time 0, frame None)."""
    from rerun.chunk import RrdReader

    rows = []
    for ch in RrdReader(str(path)).stream().collect().stream():
        if ch.entity_path != entity:
            continue
        rb = ch.to_record_batch()
        if column not in rb.schema.names:
            continue
        frames = [None] * rb.num_rows if ch.is_static else rb.column("frame").to_pylist()
        times = [0] * rb.num_rows if ch.is_static else rb.column("log_time").cast("int64").to_pylist()
        rows += [(t, f, v) for t, f, v in zip(times, frames, rb.column(column).to_pylist())]
    rows.sort(key=lambda r: r[0])
    return rows


def rrd_index_ranges(path) -> dict[str, tuple[int, int]]:
    """timeline -> (min, max) over every temporal row of every entity (timestamps as int64 ns)."""
    from rerun.chunk import RrdReader

    out: dict[str, tuple[int, int]] = {}
    for ch in RrdReader(str(path)).stream().collect().stream():
        if ch.is_static:
            continue
        rb = ch.to_record_batch()
        for name in ch.timeline_names:
            values = [v for v in rb.column(name).cast("int64").to_pylist() if v is not None]
            if values:
                lo, hi = out.get(name, (min(values), max(values)))
                out[name] = (min(lo, *values), max(hi, *values))
    return out
