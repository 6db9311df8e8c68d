"""Benchmark of the simulator: render rate and log-writing time (JSON lines on stdout).

Figures (each the median of ``--repeat`` runs, with the runs and the machine's
load average alongside, since the machine is shared):

- ``sim.render.fps``: frames/s of RGB + depth + semantics + JPEG encode at 480x270
  along a real drive (day lighting), numba kernels (the default path);
- ``sim.render.fps.reference``: the same through the plain-numpy reference renderer
  (``tests/sim/reference_render.py``), measured in the same run (fewer frames);
- ``sim.render.fps.night``: the default path at night (street lights, headlight);
- ``sim.log.seconds_per_60s``: wall seconds to write a 60 s log end to end
  (protobuf layout, depth and semantics on), extrapolated from ``--log-seconds``;
- ``sim.log.seconds_per_60s.training``: the same for the logs a training run
  needs (``--camera-hz 5``, the policy's rate; 240x135, the training size),
  with ``ratio`` = the 20 Hz 480x270 figure of the same run over it;
- ``sim.logs.seconds_per_60s.workers2``: per 60 s of log when two logs are written at
  once (``simulate_logs(workers=2)``) at the training settings, and its ``ratio`` to
  the 20 Hz 480x270 one-at-a-time figure.

Usage: python benchmarks/bench_sim.py [--frames 100] [--log-seconds 15] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "sim"))  # reference_render: the numpy reference of the kernels


def _emit(figure: str, runs: list[float], unit: str, **extra) -> None:
    rec = {
        "figure": figure,
        "value": round(statistics.median(runs), 3),
        "unit": unit,
        "runs": [round(r, 3) for r in runs],
        **extra,
    }
    print(json.dumps(rec), flush=True)


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def bench_render(frames: int, lighting: str, reference: bool = False) -> float:
    from reference_render import reference_render_images

    from mimic_core.geometry import coco_front_camera
    from mimic_core.sim.scene_render import SceneRenderer
    from mimic_core.sim.simulate import SimConfig, build, default_mount, encode_jpeg, true_pose

    scene, traj = build(SimConfig(seconds=frames / 20 + 1, seed=3))
    scene = scene.with_lighting(lighting) if lighting != scene.lighting else scene
    r = SceneRenderer(coco_front_camera(480, 270), default_mount())

    def frame_images(k: int):
        if reference:
            return reference_render_images(r, scene, true_pose(traj, k), int(traj.t_ns[k]))
        return r.render_images(scene, true_pose(traj, k), int(traj.t_ns[k]))

    frame_images(0)  # JIT / caches
    t = time.perf_counter()
    for k in range(frames):
        rgb, depth, sem = frame_images(k)
        encode_jpeg(rgb, 85)
    return frames / (time.perf_counter() - t)


def bench_log(seconds: float, camera_hz: int = 20, size: tuple[int, int] = (480, 270)) -> float:
    from mimic_core.sim.simulate import SimConfig, simulate_log

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        simulate_log(
            Path(d) / "b.mcap", SimConfig(seconds=seconds, seed=4, camera_hz=camera_hz, width=size[0], height=size[1])
        )
        return (time.perf_counter() - t) * 60.0 / seconds


def bench_logs_parallel(seconds: float, workers: int = 2) -> float:
    from mimic_core.sim.simulate import simulate_logs

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        simulate_logs(d, workers, seconds, seed=4, size=(240, 135), camera_hz=5, workers=workers)
        return (time.perf_counter() - t) * 60.0 / (seconds * workers)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--log-seconds", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure (the median is reported)")
    a = ap.parse_args()
    n = max(1, a.repeat)
    load0 = _load()
    _emit(
        "sim.render.fps",
        [bench_render(a.frames, "day") for _ in range(n)],
        "frames/s",
        size="480x270",
        goal=">= 20",
        load_avg=_load(),
    )
    _emit(
        "sim.render.fps.reference",
        [bench_render(max(a.frames // 4, 10), "day", reference=True) for _ in range(n)],
        "frames/s",
        size="480x270",
        what="the same frames through the numpy reference renderer",
        load_avg=_load(),
    )
    _emit(
        "sim.render.fps.night",
        [bench_render(a.frames, "night") for _ in range(n)],
        "frames/s",
        size="480x270",
        load_avg=_load(),
    )
    full = [bench_log(a.log_seconds) for _ in range(n)]
    _emit(
        "sim.log.seconds_per_60s",
        full,
        "s",
        goal="<= 60",
        what=f"simulate_log, protobuf, depth+semantic, extrapolated from {a.log_seconds:g} s",
        load_avg_start=load0,
        load_avg=_load(),
    )
    training = [bench_log(a.log_seconds, camera_hz=5, size=(240, 135)) for _ in range(n)]
    _emit(
        "sim.log.seconds_per_60s.training",
        training,
        "s",
        size="240x135",
        camera_hz=5,
        ratio=round(statistics.median(full) / statistics.median(training), 2),
        goal="ratio >= 2",
        load_avg=_load(),
    )
    par = [bench_logs_parallel(a.log_seconds) for _ in range(n)]
    _emit(
        "sim.logs.seconds_per_60s.workers2",
        par,
        "s",
        size="240x135",
        camera_hz=5,
        workers=2,
        ratio=round(statistics.median(full) / statistics.median(par), 2),
        load_avg=_load(),
    )


if __name__ == "__main__":
    main()
