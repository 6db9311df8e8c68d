"""Curation benchmark: hours of 20 Hz log curated per minute, one process and with workers.

Curation reads state, not pixels, so no image is decoded; everything else
(opening, CRC checks, decoding odometry and GPS, the pipeline, writing the
catalog) is counted. The input is the 10-minute 480x270 benchmark log of
bench_io.py, linked under several names so that each is curated separately.

Usage: python benchmarks/bench_curate.py [--copies 6] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import warnings
from pathlib import Path

from _common import ROOT, figure, timer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from mimic_core.curation import curate
    from mimic_core.io import open_log
    from mimic_core.io.synthetic import write_synthetic_log

    src = ROOT / "recordings" / "bench" / "io_10min_480x270.mcap"
    if not src.exists():
        write_synthetic_log(src, seconds=600, width=480, height=270, fps=20.0, jpeg_quality=90, seed=1)
    with open_log(src) as log:
        hours_each = log.duration_s / 3600.0
    tmp = Path(tempfile.mkdtemp(prefix="bench_curate_"))
    try:
        logs = tmp / "logs"
        logs.mkdir()
        for i in range(args.copies):
            try:
                os.link(src, logs / f"log_{i:03d}.mcap")
            except OSError:
                shutil.copy(src, logs / f"log_{i:03d}.mcap")
        hours = hours_each * args.copies
        for workers in (1, args.workers):
            out = tmp / f"catalog_{workers}.parquet"
            t0 = timer()
            res = curate([logs], out, workers=workers)
            dt = timer() - t0
            assert len(res.processed) == args.copies, res.failed
            figure(
                f"curate.hours_per_minute.workers{workers}",
                hours / (dt / 60.0),
                "h/min",
                what=f"{args.copies} x {hours_each * 60:.0f} min logs of 20 Hz state + 480x270 JPEG, "
                f"{workers} process(es); goal >= 10",
                seconds=round(dt, 3),
            )
        t0 = timer()
        res = curate([logs], tmp / "catalog_1.parquet", workers=1)
        figure(
            "curate.rerun_unchanged.seconds", timer() - t0, "s", what="re-running: every log skipped by content hash"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
