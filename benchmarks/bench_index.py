"""Fleet index benchmark: hours of log indexed per minute on two cores, beside `mimic curate` on the same logs.

The input: simulated logs with depth and semantic images (made once under
recordings/bench/, in worker processes; their making is not timed). Indexing
counts everything: opening, decoding state, decoding every JPEG at 1/8 scale
for brightness, reading and measuring depth + semantics at the scene rate,
tags, writing the parts and the manifest. The reference is
:func:`mimic_core.curation.curate` on the same logs with the same workers
(state only, no pixels). Also: the index's size per hour of log, as a share of
the logs' bytes (goal <= 1 %), and a re-run that skips every log.

The floor (``index.hours_per_minute.decode_floor``): only reading what the index has to look at, in the
same worker processes, with nothing measured: the state (as curation reads it), every JPEG decoded at 1/8
scale, and the depth and semantic images of the frames measured at the scene rate. No indexer that
measures every frame's pixels can be faster than this on the same machine.

Usage: python benchmarks/bench_index.py [--logs 4] [--seconds 300] [--size 160x90] [--workers 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import warnings
from pathlib import Path

from _common import ROOT, figure, timer


def _bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def _decode_only(path: Path) -> int:
    """Read what the index reads from one log, measuring nothing: the number of images decoded."""
    import cv2
    import numpy as np

    from mimic_core.fleet.measure import MeasureConfig, scene_frames
    from mimic_core.io.log import Log

    with Log(path) as log:
        log.trajectory  # noqa: B018 (the state, decoded and cleaned as curation does)
        fr = log.frames
        t_ns = np.asarray(fr.t_ns, np.int64)
        for k in range(len(t_ns)):
            cv2.imdecode(np.frombuffer(fr.encoded(k).data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8)
        scene = scene_frames(t_ns, MeasureConfig().scene_hz)
        for k in scene:
            fr.depth(int(k))
            fr.semantic(int(k))
    return len(t_ns) + 2 * len(scene)


def _decode_floor(logs: list[Path], workers: int) -> float:
    """Seconds to :func:`_decode_only` every log with ``workers`` forked processes."""
    import multiprocessing as mp

    t0 = timer()
    with mp.get_context("fork").Pool(workers) as pool:
        pool.map(_decode_only, logs)
    return timer() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from mimic_core.curation import curate
    from mimic_core.fleet.index import build_index
    from mimic_core.parsing import parse_size
    from mimic_core.sim.simulate import simulate_logs

    w, h = parse_size(args.size)
    logs = ROOT / "recordings" / "bench" / f"index_{args.logs}x{int(args.seconds)}s_{w}x{h}"
    t0 = timer()
    simulate_logs(logs, args.logs, args.seconds, seed=11, size=(w, h), lighting="mixed", workers=args.workers)
    figure("index.simulate.seconds", timer() - t0, "s", what="making (or finding) the benchmark logs (not a goal)")
    hours = args.logs * args.seconds / 3600.0
    log_bytes = _bytes(logs)
    what = f"{args.logs} x {args.seconds / 60:g} min simulated logs, {w}x{h} JPEG + depth + semantics at 20 Hz"
    tmp = Path(tempfile.mkdtemp(prefix="bench_index_"))
    try:
        t0 = timer()
        res = curate([logs], tmp / "catalog.parquet", workers=args.workers)
        dt_cur = timer() - t0
        assert len(res.processed) == args.logs, res.failed
        t0 = timer()
        idx = build_index([logs], tmp / "idx", workers=args.workers)
        dt = timer() - t0
        assert len(idx.indexed) == args.logs, idx.failed
        figure(
            "index.hours_per_minute",
            hours / (dt / 60.0),
            "h/min",
            what=f"{what}, {args.workers} worker processes; goal >= 60",
            seconds=round(dt, 3),
        )
        figure(
            "index.hours_per_minute.reference",
            hours / (dt_cur / 60.0),
            "h/min",
            what=f"mimic curate (curation.curate) on the same logs, {args.workers} worker processes",
            seconds=round(dt_cur, 3),
        )
        dt_floor = _decode_floor(sorted(logs.rglob("*.mcap")), args.workers)
        figure(
            "index.hours_per_minute.decode_floor",
            hours / (dt_floor / 60.0),
            "h/min",
            what="only reading and decoding what the index looks at (state, every JPEG at 1/8, depth + "
            f"semantics at the scene rate), measuring nothing, {args.workers} worker processes: the ceiling",
            seconds=round(dt_floor, 3),
        )
        size = _bytes(tmp / "idx")
        figure(
            "index.size_share_of_logs",
            100.0 * size / log_bytes,
            "%",
            what=f"index bytes / log bytes ({size} / {log_bytes}); goal <= 1",
            index_mb_per_hour=round(size / 1e6 / hours, 3),
        )
        t0 = timer()
        again = build_index([logs], tmp / "idx", workers=args.workers)
        assert len(again.skipped) == args.logs
        figure("index.rerun_unchanged.seconds", timer() - t0, "s", what="re-running: every log skipped by content hash")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
