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
