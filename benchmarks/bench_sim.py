"""Benchmark of the simulator: render rate and log-writing time (JSON lines on stdout).

Figures:
- ``sim.render.fps``: frames/s of RGB + depth + semantics + JPEG encode at 480x270
  along a real drive (day lighting);
- ``sim.render.fps.night``: the same at night (street lights, headlight);
- ``sim.log.seconds_per_60s``: wall seconds to write a 60 s log end to end
  (protobuf layout, depth and semantics on), extrapolated from ``--log-seconds``.

Usage: python benchmarks/bench_sim.py [--frames 100] [--log-seconds 15]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2


def _emit(figure: str, value: float, unit: str, **extra) -> None:
    print(json.dumps({"figure": figure, "value": round(value, 3), "unit": unit, **extra}), flush=True)


def bench_render(frames: int, lighting: str) -> float:
    from mimic_core.geometry import coco_front_camera
    from mimic_core.sim.render import Renderer
    from mimic_core.sim.scene import Scene
    from mimic_core.sim.simulate import SimConfig, build, default_mount, true_pose

    scene, traj = build(SimConfig(seconds=frames / 20 + 1, seed=3))
    scene = scene.with_lighting(lighting) if lighting != scene.lighting else scene
    r = Renderer(coco_front_camera(480, 270), default_mount())
    r.render(scene, true_pose(traj, 0), int(traj.t_ns[0]))  # JIT / caches
    t = time.perf_counter()
    for k in range(frames):
        rgb, depth, sem = r.render(scene, true_pose(traj, k), int(traj.t_ns[k]))
        cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
    return frames / (time.perf_counter() - t)


def bench_log(seconds: float) -> float:
    from mimic_core.sim.simulate import SimConfig, simulate_log

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        simulate_log(Path(d) / "b.mcap", SimConfig(seconds=seconds, seed=4))
        return (time.perf_counter() - t) * 60.0 / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--log-seconds", type=float, default=15.0)
    a = ap.parse_args()
    _emit("sim.render.fps", bench_render(a.frames, "day"), "frames/s", size="480x270", goal=">= 20")
    _emit("sim.render.fps.night", bench_render(a.frames, "night"), "frames/s", size="480x270")
    _emit("sim.log.seconds_per_60s", bench_log(a.log_seconds), "s", goal="<= 60",
          what=f"simulate_log, protobuf, depth+semantic, extrapolated from {a.log_seconds:g} s")


if __name__ == "__main__":
    main()
