"""Speed of re-rendering: milliseconds per forward-warped 256x256 frame (goal: <= 3 ms).

A simulated 480x270 frame with its logged depth becomes a coloured cloud;
it is re-rendered 0.4 m to the left into the 256x256 output camera:

- ``expand.warp_256.median``: the numba kernels (project, soft z-buffer,
  crack removal), source = the frame resized to 256x256 (65k points);
- ``expand.warp_256.median.reference``: a straightforward torch scatter
  z-buffer (``scatter_reduce`` amin + gather) on the same cloud, one torch
  thread (with two, torch's pool fights numba's threads in the same process
  and the reference becomes tens of times slower, which would flatter us);
- ``expand.warp_256_filled.median``: the same plus hole filling;
- ``expand.warp_native_fused.median``: what ``mimic expand`` does per frame by
  default: native-resolution cloud (130k points) plus 3 fused neighbours, with filling.

Whole expansions (``--whole``, the issue's reference case): ``mimic expand CATALOG --out EXP --workers 2``
on the demo's two sample logs (``recordings/sample/catalog.parquet`` from ``scripts/demo.sh``; made in
a temporary folder with the demo's simulate + curate steps when it is missing):

- ``expand.whole.s_per_sample``: wall seconds per written sample (goal <= 0.2 s);
- ``expand.whole.s_per_sample.reference``: decoding, from the same logs in the same run, the camera
  frames those samples' histories use (one JPEG decode per distinct frame, one process): the least
  any expansion reading these logs must do;
- ``expand.whole.mb_per_sample`` (goal <= 0.5 MB), ``expand.whole.coverage`` (goal >= 0.9) and
  the counts of written and skipped samples.

JIT compilation happens before timing (``warm_up``). Run: ``python benchmarks/bench_expand.py [--whole [CATALOG]]``.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

import cv2


def _time(fn, n: int) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts)


def main(repeats: int = 30) -> None:
    import torch

    from mimic_core.expansion.cloud import frame_cloud
    from mimic_core.expansion.depth import DepthMap
    from mimic_core.expansion.synth import WindowSynth, ego_offset_transform
    from mimic_core.expansion.warp import forward_warp, splat, warm_up, warp_reference_torch
    from mimic_core.io import open_log
    from mimic_core.sim.simulate import SimConfig, simulate_log

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.mcap"
        simulate_log(path, SimConfig(seconds=3.0, seed=2, width=480, height=270))
        with open_log(path) as log:
            k = 30
            rgb, depth = log.frames.image(k), log.frames.depth(k)
            cam, mount = log.camera, log.mount
            tgt = cam.scaled(256, 256)
            T = ego_offset_transform(mount, 0.4, 0.0, 0.03)
            small = cv2.resize(rgb, (256, 256), interpolation=cv2.INTER_AREA)
            dsmall = cv2.resize(depth, (256, 256), interpolation=cv2.INTER_NEAREST)
            c256 = frame_cloud(small, DepthMap.from_depth(dsmall, "log"), tgt)
            warm_up()
            splat(c256, T, tgt)
            forward_warp(c256, T, tgt)
            warp_reference_torch(c256, T, tgt)
            ours = _time(lambda: splat(c256, T, tgt), repeats)
            ref = _time(lambda: warp_reference_torch(c256, T, tgt), max(5, repeats // 3))
            filled = _time(lambda: forward_warp(c256, T, tgt), repeats)
            synth = WindowSynth(log)
            synth.render_frame(k, 0.4, 0.0, 0.03)
            fused = _time(lambda: synth.render_frame(k, 0.4, 0.0, 0.03), max(5, repeats // 3))
    rows = [
        {"figure": "expand.warp_256.median", "value": round(ours, 3), "unit": "ms", "points": len(c256)},
        {
            "figure": "expand.warp_256.median.reference",
            "value": round(ref, 3),
            "unit": "ms",
            "what": "torch scatter_reduce(amin) z-buffer + gather, same cloud, 1 thread",
        },
        {"figure": "expand.warp_256.speedup", "value": round(ref / ours, 2), "unit": "x"},
        {"figure": "expand.warp_256_filled.median", "value": round(filled, 3), "unit": "ms"},
        {
            "figure": "expand.warp_native_fused.median",
            "value": round(fused, 3),
            "unit": "ms",
            "what": "480x270 cloud + 3 fused neighbour clouds (cached) -> 256x256, filled",
        },
    ]
    for r in rows:
        print(json.dumps(r))


def whole(catalog: Path | None = None, workers: int = 2) -> None:
    """Time ``mimic expand`` on the sample logs (see the module docstring)."""
    import subprocess
    import sys

    import numpy as np
    import polars as pl

    from mimic_core.expansion.warp import warm_up
    from mimic_core.io import open_log

    root = Path(__file__).resolve().parent.parent
    catalog = catalog or root / "recordings" / "sample" / "catalog.parquet"
    with tempfile.TemporaryDirectory() as d:
        if not catalog.is_file():
            sample = Path(d) / "sample"
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "mimic_viz.cli",
                    "simulate",
                    str(sample),
                    "--logs",
                    "2",
                    "--seconds",
                    "60",
                    "--seed",
                    "0",
                ],
                check=True,
                capture_output=True,
            )
            catalog = sample / "catalog.parquet"
            subprocess.run(
                [sys.executable, "-m", "mimic_viz.cli", "curate", str(sample), "--out", str(catalog)],
                check=True,
                capture_output=True,
            )
        warm_up()
        out = Path(d) / "EXP"
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "mimic_viz.cli",
                "expand",
                str(catalog),
                "--out",
                str(out),
                "--workers",
                str(workers),
                "--json",
            ],
            check=True,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        res = json.loads(proc.stdout)
        idx = pl.read_parquet(out / "index.parquet").filter(pl.col("status") == "ok")
        size = sum((out / p).stat().st_size for p in idx["path"])
        # the reference: decode each distinct history frame of the written samples once
        t0 = time.perf_counter()
        for (log_name,), grp in idx.group_by("log"):
            frames = set()
            for p in grp["path"]:
                with np.load(out / p) as z:
                    frames.update(int(f) for f in z["frames"])
            with open_log(catalog.parent / log_name) as log:
                for k in sorted(frames):
                    log.frames.image(k)
        ref = time.perf_counter() - t0
    n = max(res["ok"], 1)
    rows = [
        {
            "figure": "expand.whole.s_per_sample",
            "value": round(wall / n, 4),
            "unit": "s",
            "workers": workers,
            "wall_s": round(wall, 2),
            "written": res["ok"],
            "skipped": res["skipped"],
            "skip_reasons": res["skip_reasons"],
        },
        {
            "figure": "expand.whole.s_per_sample.reference",
            "value": round(ref / n, 4),
            "unit": "s",
            "what": "decoding the written samples' distinct history frames from the logs, one process",
        },
        {"figure": "expand.whole.mb_per_sample", "value": round(size / n / 1e6, 4), "unit": "MB"},
        {
            "figure": "expand.whole.coverage",
            "value": res["coverage"],
            "unit": "fraction",
            "amplitudes": res["amplitudes"],
        },
    ]
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    import sys

    args = sys.argv[1:]
    if "--whole" in args:
        rest = args[args.index("--whole") + 1 :]
        whole(Path(rest[0]) if rest and not rest[0].startswith("-") else None)
    else:
        main()
