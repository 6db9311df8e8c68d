"""Viewer benchmark: `mimic view --save` against Rerun's own MCAP converter, and the recording's size per layer.

In one run:

* speed, on a 10-minute Foxglove-protobuf log with only camera (480x270 JPEG,
  20 Hz), calibration, odometry and GPS, like a user's (mimic_core.io.synthetic,
  the same file as bench_io.py's, made once in recordings/bench/):
  ``view.image_pose_gps.seconds`` is ``mimic view LOG --save OUT.rrd --layers
  image,pose,gps`` as a subprocess (Python start-up, imports, reading, writing
  the .rrd); the reference is ``rerun mcap convert LOG -o OUT.rrd``, whole
  command against whole command. Goal: ratio <= 1.5. The same two commands on a
  6-second log of the same kind give each one's fixed start-up cost (``mimic``:
  Python, NumPy and Rerun's SDK imported; ``rerun``: a native binary), and
  ``view.image_pose_gps.marginal_ratio`` compares what is left, the cost of the
  log's data itself.
* size, on a simulated log with depth and semantics (mimic_core.sim, 480x270,
  ``--sim-seconds`` long, made once): bytes per log minute of each default
  layer recorded alone, of the default recording, and of the log itself
  (goal: the default recording at most 0.25x the log: the camera as H.264,
  depth and semantics at 5 Hz, depth at half size), the same with every
  frame and pixel and the JPEGs passed through; and the seconds per log
  minute of the default layers.

Usage: python benchmarks/bench_view.py [--minutes 10] [--sim-seconds 30] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from _common import ROOT, figure, timer

BENCH = ROOT / "recordings" / "bench"
#: The layers a recording of the simulated log holds by default (the policy layers need its files).
SIZE_LAYERS = ("image", "depth", "semantic", "pose", "gps", "future", "cloud", "series", "labels")
#: The speed comparison passes the JPEGs through, as ``rerun mcap convert`` does (H.264 re-encodes each frame).
JPEG = ("--video", "jpeg")
EVERY_FRAME_AND_PIXEL = ("--aux-every", "1", "--depth-stride", "1")
LAYERS_SPEED = "image,pose,gps"


def _protobuf_log(minutes: float) -> Path:
    from mimic_core.io.synthetic import write_synthetic_log

    path = BENCH / f"io_{minutes:g}min_480x270.mcap"  # for 10 minutes, the same log as bench_io.py's
    if not path.exists():
        t0 = timer()
        write_synthetic_log(path, seconds=minutes * 60, width=480, height=270, fps=20.0, jpeg_quality=90, seed=1)
        figure("view.make_log.seconds", timer() - t0, "s", what="writing the speed log (not a goal)")
    return path


def _sim_log(seconds: float) -> Path:
    from mimic_core.sim.simulate import simulate_logs

    folder = BENCH / f"view_sim_{seconds:g}s"
    path = folder / "log_000.mcap"
    if not path.exists():
        t0 = timer()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simulate_logs(folder, 1, seconds, seed=3, size=(480, 270))
        figure("view.make_sim_log.seconds", timer() - t0, "s", what="simulating the size log (not a goal)")
    return path


def _run(cmd: list[str], cpu: list | None = None) -> float:
    """Wall seconds of ``cmd``; its CPU seconds (user + system, every thread) appended to ``cpu`` if given."""
    # Both commands write hundreds of MB: the previous one's dirty pages are flushed first, not during this one.
    os.sync()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = timer()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt = timer() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{r.stderr[-2000:]}")
    if cpu is not None:
        cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the speed log")
    ap.add_argument("--sim-seconds", type=float, default=30.0, help="length of the simulated size log")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each command; the best is reported")
    args = ap.parse_args()
    log = _protobuf_log(args.minutes)
    short = _protobuf_log(0.1)
    sim = _sim_log(args.sim_seconds)
    rerun = str(Path(sys.executable).with_name("rerun"))
    mimic = [sys.executable, "-m", "mimic_viz.cli"]
    with tempfile.TemporaryDirectory(dir=BENCH) as tmp:
        out = Path(tmp)
        ours, ref, ours_cpu, ref_cpu = [], [], [], []
        for _ in range(args.repeat):  # alternated, so machine noise hits both alike
            ref.append(_run([rerun, "mcap", "convert", str(log), "-o", str(out / "ref.rrd")], ref_cpu))
            ours.append(
                _run(
                    [*mimic, "view", str(log), "--save", str(out / "ours.rrd"), "--layers", "image,pose,gps", *JPEG],
                    ours_cpu,
                )
            )
        o, r = min(ours), min(ref)
        # CPU seconds beside the wall time: on a shared machine they vary less, and say how much of the wall
        # time ran on a second core (both commands write the .rrd on a thread of their own)
        figure(
            "view.image_pose_gps.seconds",
            o,
            "s",
            what="mimic view --save --layers image,pose,gps (subprocess)",
            rrd_mb=round((out / "ours.rrd").stat().st_size / 1e6, 1),
            log_minutes=args.minutes,
            cpu_s=round(min(ours_cpu), 3),
        )
        figure(
            "view.image_pose_gps.seconds.reference",
            r,
            "s",
            what="rerun mcap convert LOG -o OUT.rrd",
            rrd_mb=round((out / "ref.rrd").stat().st_size / 1e6, 1),
            cpu_s=round(min(ref_cpu), 3),
        )
        figure(
            "view.image_pose_gps.ratio",
            o / r,
            "x",
            what="ours / rerun mcap convert, whole commands (goal <= 1.5)",
            cpu_ratio=round(min(ours_cpu) / min(ref_cpu), 3),
        )
        ours0, ref0 = [], []
        for _ in range(max(3, args.repeat)):
            ref0.append(_run([rerun, "mcap", "convert", str(short), "-o", str(out / "ref0.rrd")]))
            ours0.append(
                _run(
                    [*mimic, "view", str(short), "--save", str(out / "ours0.rrd"), "--layers", "image,pose,gps", *JPEG]
                )
            )
        o0, r0 = min(ours0), min(ref0)
        figure(
            "view.image_pose_gps.fixed_seconds", o0, "s", what="mimic view --save on a 6 s log: start-up and imports"
        )
        figure("view.image_pose_gps.fixed_seconds.reference", r0, "s", what="rerun mcap convert on the 6 s log")
        figure(
            "view.image_pose_gps.marginal_ratio",
            (o - o0) / (r - r0),
            "x",
            what="ours / rerun mcap convert, each less its 6 s-log time: the cost of the log's data",
        )

        minutes = args.sim_seconds / 60.0
        log_bytes = sim.stat().st_size
        figure("view.size.log.bytes_per_log_minute", log_bytes / minutes, "B/min", what="the simulated log itself")
        for layer in SIZE_LAYERS:
            path = out / f"{layer}.rrd"
            _run([*mimic, "view", str(sim), "--save", str(path), "--layers", layer])
            figure(
                f"view.size.{layer}.bytes_per_log_minute",
                path.stat().st_size / minutes,
                "B/min",
                what=f"a recording of the {layer} layer alone",
            )
        path = out / "image_jpeg.rrd"
        _run([*mimic, "view", str(sim), "--save", str(path), "--layers", "image", *JPEG])
        figure(
            "view.size.image_jpeg.bytes_per_log_minute",
            path.stat().st_size / minutes,
            "B/min",
            what="the image layer alone with --video jpeg (the log's JPEGs passed through)",
        )
        t = _run([*mimic, "view", str(sim), "--save", str(out / "default.rrd")])
        size = (out / "default.rrd").stat().st_size
        figure(
            "view.size.default.bytes_per_log_minute",
            size / minutes,
            "B/min",
            what="a recording of the default layers (the camera as H.264, depth and semantics at 5 Hz, depth at "
            "half size as 16-bit PNG)",
        )
        figure("view.size.default.ratio_to_log", size / log_bytes, "x", what="default recording / log (goal <= 0.25)")
        t_full = _run(
            [
                *mimic,
                "view",
                str(sim),
                "--save",
                str(out / "full.rrd"),
                *JPEG,
                "--aux-every",
                "1",
                "--depth-stride",
                "1",
            ]
        )
        figure(
            "view.size.every_frame_jpeg.ratio_to_log",
            (out / "full.rrd").stat().st_size / log_bytes,
            "x",
            what="the default layers with every depth frame and pixel and the JPEGs passed through (before H.264)",
            seconds_per_log_minute=round(t_full / minutes, 3),
        )
        figure(
            "view.default_layers.seconds_per_log_minute",
            t / minutes,
            "s/min",
            what="mimic view --save, default layers, on the simulated log (subprocess)",
        )


if __name__ == "__main__":
    main()
