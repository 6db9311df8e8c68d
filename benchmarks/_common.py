"""Shared helpers of the benchmark scripts: JSON-line figures and timing."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def figure(name: str, value: float, unit: str, what: str | None = None, **extra) -> None:
    """Print one figure as a JSON line (see the README, Benchmarks)."""
    rec = {"figure": name, "value": round(float(value), 4), "unit": unit}
    if what:
        rec["what"] = what
    rec.update(extra)
    print(json.dumps(rec), flush=True)


def timer() -> float:
    return time.perf_counter()
