"""Shared helpers of the benchmark scripts: JSON-line figures, timing, a quiet simulated log."""

from __future__ import annotations

import json
import sys
import time
import warnings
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


def quiet_log(name: str, seconds: float, seed: int, width: int, height: int, figure_name: str) -> Path:
    """``recordings/bench/<name>.mcap``: a simulated log without the real-log quirks (no parking, reversing,
    spins, heading flips or GPS jumps; GPS noise kept), made once; ``figure_name``: the figure its making
    time is reported as."""
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    path = ROOT / "recordings" / "bench" / f"{name}.mcap"
    if not path.exists():
        t0 = timer()
        quiet = QuirkConfig.clean()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simulate_log(path, SimConfig(seconds=seconds, seed=seed, width=width, height=height, quirks=quiet))
        figure(figure_name, timer() - t0, "s", what="simulating the benchmark log (not a goal)")
    return path
