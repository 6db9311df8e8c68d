"""Viewer benchmark: `mimic view --save` against Rerun's own MCAP converter, whole command vs whole command.

On a 10-minute, 20 Hz, 480x270 log with depth and semantics (made once with
mimic_core.io.synthetic into recordings/bench/, then reused), in one run:

* ``view.image_pose_gps.seconds``: ``mimic view LOG --save OUT.rrd --layers image,pose,gps``
  as a subprocess (Python start-up, imports, reading, writing the .rrd);
  reference ``rerun mcap convert LOG -o OUT.rrd`` (the whole log, as a user
  would run it), and a second reference restricted to the same topics
  (camera, calibration, odometry, GPS) with ``-y``. Goal: ratio <= 2.
* ``view.all_layers.seconds_per_log_minute``: the same command with ``--layers all``.

Usage: python benchmarks/bench_view.py [--minutes 10] [--repeat 1]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import ROOT, figure, timer


def _make_log(minutes: float) -> Path:
    from mimic_core.io.synthetic import write_synthetic_log

    path = ROOT / "recordings" / "bench" / f"view_{minutes:g}min_480x270.mcap"
    if not path.exists():
        t0 = timer()
        write_synthetic_log(path, seconds=minutes * 60, width=480, height=270, fps=20.0, depth=True,
                            semantic=True, jpeg_quality=90, seed=1)
        figure("view.make_log.seconds", timer() - t0, "s", what="writing the benchmark log (not a goal)")
    return path


def _run(cmd: list[str]) -> float:
    t0 = timer()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt = timer() - t0
    if r.returncode != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{r.stderr[-2000:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=1, help="runs of each command; the best is reported")
    args = ap.parse_args()
    log = _make_log(args.minutes)
    rerun = str(Path(sys.executable).with_name("rerun"))
    mimic = [sys.executable, "-m", "mimic_viz.cli"]
    with tempfile.TemporaryDirectory(dir=ROOT / "recordings" / "bench") as tmp:
        out = Path(tmp)
        ours, ref_all, ref_same, every = [], [], [], []
        for _ in range(args.repeat):
            ref_all.append(_run([rerun, "mcap", "convert", str(log), "-o", str(out / "ref.rrd")]))
            ref_same.append(_run([rerun, "mcap", "convert", str(log), "-y", "image$", "-y", "calibration$",
                                  "-y", "odometry$", "-y", "^/gps", "-o", str(out / "ref_same.rrd")]))
            ours.append(_run([*mimic, "view", str(log), "--save", str(out / "ours.rrd"),
                              "--layers", "image,pose,gps"]))
            every.append(_run([*mimic, "view", str(log), "--save", str(out / "all.rrd"), "--layers", "all"]))
        mb = {p: (out / p).stat().st_size / 1e6 for p in ("ref.rrd", "ref_same.rrd", "ours.rrd", "all.rrd")}
    o, ra, rs, ev = min(ours), min(ref_all), min(ref_same), min(every)
    figure("view.image_pose_gps.seconds", o, "s", what="mimic view --save --layers image,pose,gps (subprocess)",
           rrd_mb=round(mb["ours.rrd"], 1), log_minutes=args.minutes)
    figure("view.image_pose_gps.seconds.reference", ra, "s", what="rerun mcap convert, whole log",
           rrd_mb=round(mb["ref.rrd"], 1))
    figure("view.image_pose_gps.seconds.reference_same_topics", rs, "s",
           what="rerun mcap convert -y (camera, calibration, odometry, GPS only)", rrd_mb=round(mb["ref_same.rrd"], 1))
    figure("view.image_pose_gps.ratio", o / ra, "x", what="ours / whole-log converter (goal <= 2)")
    figure("view.image_pose_gps.ratio_same_topics", o / rs, "x", what="ours / converter on the same topics")
    figure("view.all_layers.seconds", ev, "s", what="mimic view --save --layers all", rrd_mb=round(mb["all.rrd"], 1))
    figure("view.all_layers.seconds_per_log_minute", ev / args.minutes, "s/min",
           what="every layer on (depth + semantic every frame, cloud every 10th frame)")


if __name__ == "__main__":
    main()
