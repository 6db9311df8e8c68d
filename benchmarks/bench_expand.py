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

JIT compilation happens before timing (``warm_up``). Run: ``python benchmarks/bench_expand.py``.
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
        {"figure": "expand.warp_256.median.reference", "value": round(ref, 3), "unit": "ms",
         "what": "torch scatter_reduce(amin) z-buffer + gather, same cloud, 1 thread"},
        {"figure": "expand.warp_256.speedup", "value": round(ref / ours, 2), "unit": "x"},
        {"figure": "expand.warp_256_filled.median", "value": round(filled, 3), "unit": "ms"},
        {"figure": "expand.warp_native_fused.median", "value": round(fused, 3), "unit": "ms",
         "what": "480x270 cloud + 3 fused neighbour clouds (cached) -> 256x256, filled"},
    ]
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
