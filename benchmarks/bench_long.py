"""Hour-long logs: `mimic info`, `view --save`, `serve`, `curate` and `index` on a 60-minute log.

The logs are simulated (:mod:`mimic_core.sim`, ``mimic simulate``'s own writer: fisheye JPEG 20 Hz,
calibration, depth and semantics 20 Hz, odometry 20 Hz, GPS 5 Hz, ``/sim/truth``) at a small size
(``--size``, 160x90 by default) so an hour takes minutes to make: one ``--minutes`` long, one
``--short-minutes`` long and one of 6 s (the commands' start-up cost). With ``--keep DIR`` they are
made once in DIR and reused; without, in a temporary folder removed at the end.

Every command runs as a subprocess of its own; its peak resident memory (``ru_maxrss``), CPU
seconds (user + system, every thread) and wall seconds are that process's, from ``wait4``.

* ``long.info.seconds``: ``mimic info LOG --json`` on the long log. Goal: < 1 s.
* ``long.view.peak_rss_mb``: ``mimic view LOG --save OUT.rrd`` (the default layers) on the long
  log. Goal: <= 600 MB; ``long.view.rss_ratio``: the same over the short log's. Goal: <= 1.2 (memory
  bounded by a window, not by the log's length).
* ``long.view_speed.*``: ``mimic view LOG --save OUT.rrd --layers image,pose,gps --video jpeg``
  against ``rerun mcap convert LOG -o OUT.rrd`` of the same topics (``-y``: camera, calibration,
  odometry, GPS), as ``bench_view.py`` compares them: the CPU seconds of each less its 6 s-log
  cost on the short log (goal: ours at most 1.0x), and of the whole commands on the long log (goal:
  at most 1.5x). ``long.import_rerun`` is what ``import rerun`` alone costs, beside.
* ``long.serve.open_seconds``: from starting ``mimic serve LOG`` to a loopback websocket client
  (:class:`mimic_viz.web.wsclient.ViserClient`, as a browser) having the page with its first
  frame. Goal: < 3 s. ``long.serve.frame_change.median``: moving the frame slider to a frame not
  seen before, to the frame's summary arriving at the client. Goal: <= 50 ms.
* ``long.curate.peak_rss_mb``: ``mimic curate LOG --out CAT.parquet``; ``long.curate.rss_ratio``
  the long log's over the short log's. Goal: <= 1.2.
* ``long.index.peak_rss_mb``: ``mimic index LOG --out DIR --workers 1`` (one row per camera frame,
  the scene measured in depth and semantics); ``long.index.rss_ratio`` the long log's over the
  short log's. Goal: <= 1.2, as for curation.

Usage: python benchmarks/bench_long.py [--minutes 60] [--short-minutes 10] [--size 160x90] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _common import ROOT, figure, timer

#: The topics of a simulated log that the speed comparison records (``--layers image,pose,gps`` reads them).
SPEED_TOPICS = ("^/camera/front/image$", "^/camera/front/calibration$", "^/robot/odometry$", "^/gps/fix$")
SPEED_LAYERS = ("--layers", "image,pose,gps", "--video", "jpeg")
MIMIC = [sys.executable, "-m", "mimic_viz.cli"]
RERUN = str(Path(sys.executable).with_name("rerun"))


@dataclass
class Run:
    """One finished subprocess: wall and CPU seconds, peak resident memory (MB)."""

    wall_s: float
    cpu_s: float
    rss_mb: float


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


#: GNU time: a small C parent, so a child's peak RSS is its own. A child forked from this benchmark would start
#: with the benchmark's RSS counted in its ``ru_maxrss`` (Linux records the old image's peak at exec).
GNU_TIME = "/usr/bin/time" if Path("/usr/bin/time").exists() else None


def run(cmd: list[str]) -> Run:
    """Run ``cmd`` to its end; its own wall time, CPU time and peak RSS (GNU time's, else ``wait4``'s)."""
    os.sync()  # the previous command's dirty pages are flushed before this one, not during it
    with tempfile.TemporaryFile() as err, tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        full = [GNU_TIME, "-q", "-f", "%M %U %S", "-o", tf.name, *cmd] if GNU_TIME else cmd
        t0 = timer()
        p = subprocess.Popen(full, stdout=subprocess.DEVNULL, stderr=err, env=_env(), cwd=ROOT)
        _, status, ru = os.wait4(p.pid, 0)
        wall = timer() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{err.read().decode()[-3000:]}")
        if GNU_TIME:
            kb, user, system = tf.read().split()[-3:]
            return Run(wall, float(user) + float(system), int(kb) / 1024.0)
    return Run(wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0)


def best(cmd: list[str], repeat: int) -> Run:
    """The run of least CPU time out of ``repeat`` (the machine may be shared)."""
    return min((run(cmd) for _ in range(repeat)), key=lambda r: r.cpu_s)


def make_log(folder: Path, minutes: float, size: tuple[int, int]) -> Path:
    """A simulated log ``minutes`` long (made once in ``folder``; the simulator skips a complete one)."""
    from mimic_core.sim.simulate import simulate_logs

    out = folder / f"sim_{minutes:g}min_{size[0]}x{size[1]}"
    t0 = timer()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate_logs(out, 1, minutes * 60.0, seed=7, size=size)
    if not res[0].skipped:
        figure(
            f"long.make_log_{minutes:g}min.seconds",
            timer() - t0,
            "s",
            what="simulating the log (not a goal)",
            mb=round(res[0].path.stat().st_size / 1e6, 1),
        )
    return res[0].path


def bench_info(logs: dict[str, Path], minutes: float, repeat: int) -> None:
    r = {k: best([*MIMIC, "info", str(p), "--json"], repeat) for k, p in logs.items()}
    figure(
        "long.info.seconds",
        r["long"].wall_s,
        "s",
        what=f"mimic info --json on the {minutes:g}-minute log (subprocess)",
        goal_s=1.0,
        ok=r["long"].wall_s < 1.0,
        cpu_s=round(r["long"].cpu_s, 3),
        rss_mb=round(r["long"].rss_mb, 1),
        short_log_s=round(r["short"].wall_s, 3),
        tiny_log_s=round(r["tiny"].wall_s, 3),
    )


def bench_view_memory(logs: dict[str, Path], out: Path, minutes: float, short: float) -> None:
    r = {k: run([*MIMIC, "view", str(logs[k]), "--save", str(out / f"view_{k}.rrd")]) for k in ("long", "short")}
    figure(
        "long.view.peak_rss_mb",
        r["long"].rss_mb,
        "MB",
        what=f"mimic view --save (default layers) on the {minutes:g}-minute log: peak RSS",
        goal_mb=600,
        ok=r["long"].rss_mb <= 600,
        wall_s=round(r["long"].wall_s, 2),
        cpu_s=round(r["long"].cpu_s, 2),
        rrd_mb=round((out / "view_long.rrd").stat().st_size / 1e6, 1),
    )
    _rss_ratio("view", "mimic view --save", r, minutes, short)


def _rss_ratio(key: str, command: str, r: dict, minutes: float, short: float) -> None:
    """``long.<key>.rss_ratio``: the long log's peak RSS over the short one's (goal <= 1.2: memory bounded
    by a window, not by the log's length)."""
    ratio = r["long"].rss_mb / r["short"].rss_mb
    figure(
        f"long.{key}.rss_ratio",
        ratio,
        "x",
        what=f"peak RSS of {command}, {minutes:g}-minute log / {short:g}-minute log",
        goal=1.2,
        ok=ratio <= 1.2,
        short_rss_mb=round(r["short"].rss_mb, 1),
        short_wall_s=round(r["short"].wall_s, 2),
    )


def bench_view_speed(logs: dict[str, Path], out: Path, minutes: float, short: float, repeat: int) -> None:
    ours, ref = {}, {}
    for k, p in logs.items():
        topics = [a for t in SPEED_TOPICS for a in ("-y", t)]
        ref[k] = best([RERUN, "mcap", "convert", str(p), "-o", str(out / f"ref_{k}.rrd"), *topics], repeat)
        ours[k] = best([*MIMIC, "view", str(p), "--save", str(out / f"ours_{k}.rrd"), *SPEED_LAYERS], repeat)
    for k in logs:
        figure(
            f"long.view_speed.{k}.cpu_s",
            ours[k].cpu_s,
            "s",
            what=f"mimic view --save --layers image,pose,gps --video jpeg, {k} log",
            wall_s=round(ours[k].wall_s, 3),
            rss_mb=round(ours[k].rss_mb, 1),
            reference_cpu_s=round(ref[k].cpu_s, 3),
            reference_wall_s=round(ref[k].wall_s, 3),
            reference_rss_mb=round(ref[k].rss_mb, 1),
        )
    marginal = (ours["short"].cpu_s - ours["tiny"].cpu_s) / (ref["short"].cpu_s - ref["tiny"].cpu_s)
    figure(
        "long.view_speed.marginal_cpu_ratio",
        marginal,
        "x",
        what=f"CPU s of ours / rerun mcap convert on the {short:g}-minute log, each less its 6 s-log CPU s",
        goal=1.0,
        ok=marginal <= 1.0,
        wall_ratio=round((ours["short"].wall_s - ours["tiny"].wall_s) / (ref["short"].wall_s - ref["tiny"].wall_s), 3),
    )
    whole = ours["long"].cpu_s / ref["long"].cpu_s
    figure(
        "long.view_speed.whole_cpu_ratio",
        whole,
        "x",
        what=f"CPU s of the whole commands, ours / rerun mcap convert, on the {minutes:g}-minute log",
        goal=1.5,
        ok=whole <= 1.5,
        wall_ratio=round(ours["long"].wall_s / ref["long"].wall_s, 3),
    )
    py = best([sys.executable, "-c", "pass"], 3)
    rr = best([sys.executable, "-c", "import rerun"], 3)
    figure(
        "long.import_rerun.cpu_s",
        rr.cpu_s - py.cpu_s,
        "s",
        what="import rerun alone, less a bare Python's start (beside, not a goal)",
        wall_s=round(rr.wall_s - py.wall_s, 3),
        python_start_cpu_s=round(py.cpu_s, 3),
        ours_tiny_cpu_s=round(ours["tiny"].cpu_s, 3),
        reference_tiny_cpu_s=round(ref["tiny"].cpu_s, 3),
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _peak_rss_mb(pid: int) -> float:
    """VmHWM of a running process, MB (Linux /proc)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def bench_serve(log: Path, out: Path, minutes: float, frames: int) -> None:
    from mimic_viz.web.wsclient import ViserClient

    port = _free_port()
    err_path = out / "serve.err"
    with open(err_path, "w") as err:
        t0 = timer()
        proc = subprocess.Popen(
            [*MIMIC, "serve", str(log), "--port", str(port)], stdout=subprocess.DEVNULL, stderr=err, env=_env()
        )
        try:
            deadline = time.monotonic() + 120
            while not re.search(r"at http://", err_path.read_text()):
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit(f"mimic serve did not start: {err_path.read_text()[-2000:]}")
                time.sleep(0.02)
            listening = timer() - t0
            with ViserClient(port) as client:
                slider = client.wait_ready(timeout_s=120)
                opened = timer() - t0
                n = _frames_of(client)
                rng = np.random.default_rng(0)
                times = []
                for i in rng.choice(np.arange(1, n), size=min(frames, n - 1), replace=False):
                    seq = client.html_seq
                    t1 = timer()
                    client.set_value(slider, int(i))
                    _, t2, _ = client.wait_html(rf"frame {int(i) + 1} / ", after=seq, timeout_s=30)
                    times.append(t2 - t1)
            rss = _peak_rss_mb(proc.pid)
        finally:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
    figure(
        "long.serve.open_seconds",
        opened,
        "s",
        what=f"mimic serve on the {minutes:g}-minute log: start to a loopback client's page with its first frame",
        goal_s=3.0,
        ok=opened < 3.0,
        listening_s=round(listening, 3),
        peak_rss_mb=round(rss, 1),
    )
    med = 1e3 * float(np.median(times))
    figure(
        "long.serve.frame_change.median",
        med,
        "ms",
        what="frame slider moved to a frame not seen before, to its summary arriving at the client",
        goal_ms=50,
        ok=med <= 50,
        p95_ms=round(1e3 * float(np.percentile(times, 95)), 2),
        frames=len(times),
    )


def _frames_of(client) -> int:
    """Frames in the open log, from the page's ``frame K / N`` summary."""
    from mimic_viz.web.wsclient import FRAME_RE

    for _seq, _t, _u, content in reversed(client.html):
        m = FRAME_RE.search(content)
        if m:
            return int(m.group(2))
    raise SystemExit("the page shows no frame summary")


def bench_memory(command: str, logs: dict[str, Path], args: list[str], minutes: float, short: float) -> None:
    """``long.<key>.peak_rss_mb`` of ``mimic ARGS`` on the long log and ``long.<key>.rss_ratio`` against the
    short one (``key``: the command's name); ``args`` has ``{log}`` and ``{k}`` (which log) to fill in."""
    key = args[0]
    r = {k: run([*MIMIC, *(a.format(log=logs[k], k=k) for a in args)]) for k in ("long", "short")}
    figure(
        f"long.{key}.peak_rss_mb",
        r["long"].rss_mb,
        "MB",
        what=f"{command} on the {minutes:g}-minute log: peak RSS",
        wall_s=round(r["long"].wall_s, 2),
        cpu_s=round(r["long"].cpu_s, 2),
    )
    _rss_ratio(key, command, r, minutes, short)


def main() -> None:
    from mimic_core.parsing import parse_size

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the long log")
    ap.add_argument("--short-minutes", type=float, default=10.0, help="length of the log it is compared with")
    ap.add_argument("--size", default="160x90", help="image size WIDTHxHEIGHT of the simulated logs")
    ap.add_argument("--keep", type=Path, default=None, help="make the logs once in this folder and keep them")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each timed command; the least CPU is reported")
    ap.add_argument("--frames", type=int, default=20, help="frame changes timed in mimic serve")
    ap.add_argument(
        "--only", default="info,view,speed,serve,curate,index", help="what to measure (comma-separated; default all)"
    )
    args = ap.parse_args()
    size = parse_size(args.size)
    only = set(args.only.split(","))
    keep = args.keep
    tmp = None
    if keep is None:
        tmp = Path(tempfile.mkdtemp(prefix="bench_long_"))
    folder = keep or tmp
    try:
        folder.mkdir(parents=True, exist_ok=True)
        logs = {
            "tiny": make_log(folder, 0.1, size),
            "short": make_log(folder, args.short_minutes, size),
            "long": make_log(folder, args.minutes, size),
        }
        lengths = (args.minutes, args.short_minutes)
        with tempfile.TemporaryDirectory(dir=folder) as work:
            out = Path(work)
            if "info" in only:
                bench_info(logs, args.minutes, args.repeat)
            if "view" in only:
                bench_view_memory(logs, out, args.minutes, args.short_minutes)
            if "speed" in only:
                bench_view_speed(logs, out, args.minutes, args.short_minutes, args.repeat)
            if "serve" in only:
                bench_serve(logs["long"], out, args.minutes, args.frames)
            if "curate" in only:
                bench_memory(
                    "mimic curate", logs, ["curate", "{log}", "--out", f"{out}/catalog_{{k}}.parquet"], *lengths
                )
            if "index" in only:
                cmd = ["index", "{log}", "--out", f"{out}/index_{{k}}", "--workers", "1"]
                bench_memory("mimic index --workers 1", logs, cmd, *lengths)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
