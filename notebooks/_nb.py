"""Shared set-up of the notebooks: which log to use and where outputs go.

``MIMIC_NB_LOGS`` (a folder of logs) and ``MIMIC_NB_OUT`` (an output folder)
override the defaults; without them a notebook simulates two short logs into
``recordings/notebooks/`` (skipped when already there) and writes there too.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def setup(seconds: float = 20.0) -> tuple[Path, Path]:
    warnings.simplefilter("ignore")  # recovered log damage is reported in `mimic info`, not here
    logs = Path(os.environ.get("MIMIC_NB_LOGS", ROOT / "recordings" / "notebooks"))
    out = Path(os.environ.get("MIMIC_NB_OUT", logs / "out"))
    out.mkdir(parents=True, exist_ok=True)
    if not sorted(logs.glob("*.mcap")):
        from mimic_core.sim.simulate import simulate_logs

        simulate_logs(logs, 2, seconds, seed=7)
    if not (logs / "catalog.parquet").exists() and "MIMIC_NB_CATALOG" not in os.environ:
        from mimic_viz.cli import main

        main(["curate", str(logs), "--out", str(logs / "catalog.parquet")])
    return logs, out


def catalog_path(logs: Path) -> Path:
    return Path(os.environ.get("MIMIC_NB_CATALOG", logs / "catalog.parquet"))
