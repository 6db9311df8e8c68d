"""`bench_serve.py --clients N`: N browsers scrubbing and one asking "what if", against one `mimic serve`.

The server is ``mimic serve`` itself (a subprocess: its RSS is its own) on a
simulated 30 s, 20 Hz, 320x180 log with depth (made once under
recordings/bench/) with ``--checkpoint`` a randomly initialised policy of the
``tiny`` preset. The clients are :class:`mimic_viz.web.wsclient.ViserClient` s
in this process, speaking viser's protocol over loopback as a browser tab
does (each gets a session of its own on the server):

* N scrubbers: each moves its frame slider to a random frame, waits until its
  page says that frame (the frame summary arrives in the same atomic update
  as the cloud, the image and the pose), pauses ``--think-ms``, again.
  ``serve.clients.frame_change.p50`` / ``.p95``: from sending the slider's
  value to that update arriving, after the warm-up. Goal: p95 <= 100 ms.
* one what-if client: moves to a window the expansion perturbs, clicks
  "Re-synthesise this window", waits for the answer, again on the next
  window (``serve.clients.whatif.seconds.median``, not a goal here).
* ``serve.clients.errors``: updates that never came (10 s; a what-if 60 s),
  what-ifs answered with an error, connections lost, tracebacks on the
  server's stderr. Goal: 0.
* ``serve.clients.rss_mb``: the server's resident memory after the warm-up
  and at the end (``growth_pct``; goal: within 10 % over 10 minutes).

Usage: python benchmarks/bench_serve.py --clients 5 [--minutes 2] [--think-ms 100]
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np
from _common import ROOT, figure, quiet_log, timer

WIDTH, HEIGHT, SECONDS = 320, 180, 30.0
FRAME_TIMEOUT_S = 10.0
WHATIF_TIMEOUT_S = 60.0
#: the first part of the run, not timed: imports, first clouds, the expansion's kernels compiled
WARMUP_S = 20.0


def _make_log() -> Path:
    return quiet_log(
        f"serve_clients_{SECONDS:g}s_{WIDTH}x{HEIGHT}", SECONDS, 3, WIDTH, HEIGHT, "serve.clients.make_log.seconds"
    )


def _whatif_frames(log: Path) -> tuple[int, list[int]]:
    """(frames in the web UI, frame indices whose window the expansion perturbs, every 10th checked)."""
    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.synth import WindowSynth
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lg = open_log(log)
        try:
            t = lg.frames.t_ns
            synth = WindowSynth(lg)
            ok = []
            for i in range(0, len(t), 10):
                try:
                    synth.perturb(int(t[i]), PerturbConfig(alpha=0.5))
                    ok.append(i)
                except WindowSkipped:
                    pass
            return len(t), ok
        finally:
            lg.close()


def _rss_mb(pid: int) -> float:
    """Resident memory of process ``pid``, MB (Linux /proc)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


class Server:
    """``mimic serve LOG --checkpoint CKPT`` on a free loopback port, its stderr kept in a file."""

    def __init__(self, log: Path, checkpoint: Path, err_path: Path):
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.err_path = err_path
        self._err = open(err_path, "w")  # noqa: SIM115 - open as long as the server runs; closed in stop()
        env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "2")}
        cmd = [sys.executable, "-m", "mimic_viz.cli", "serve", str(log), "--checkpoint", str(checkpoint)]
        self.proc = subprocess.Popen(
            cmd + ["--port", str(port)], stdout=subprocess.DEVNULL, stderr=self._err, env=env, cwd=ROOT
        )
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            m = re.search(r"at http://127\.0\.0\.1:(\d+)", err_path.read_text())
            if m:
                self.port = int(m.group(1))
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"mimic serve exited: {err_path.read_text()[-2000:]}")
            time.sleep(0.2)
        raise RuntimeError("mimic serve did not start in 120 s")

    def rss_mb(self) -> float:
        return _rss_mb(self.proc.pid)

    def stop(self) -> str:
        """Stop it (SIGTERM, as Ctrl-C would); what it said on stderr."""
        self.proc.terminate()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self._err.close()
        return self.err_path.read_text()


class Tally:
    """What the clients measured, shared by their threads."""

    def __init__(self):
        self.lock = threading.Lock()
        self.frame_ms: list[float] = []
        self.whatif_s: list[float] = []
        self.errors: dict[str, int] = {}
        self.changes = 0
        self.timed = False  # past the warm-up

    def error(self, kind: str) -> None:
        with self.lock:
            self.errors[kind] = self.errors.get(kind, 0) + 1


def _scrubber(port: int, frames: int, seed: int, think_s: float, stop: threading.Event, tally: Tally) -> None:
    from mimic_viz.web.wsclient import ViserClient

    rng = np.random.default_rng(seed)
    try:
        client = ViserClient(port)
    except OSError:
        tally.error("connect")
        return
    try:
        slider = client.wait_ready()
        current = 0
        while not stop.is_set():
            i = int(rng.integers(0, frames - 1))
            i += i >= current  # never the frame shown: that sends nothing back
            seq = client.html_seq
            t0 = timer()
            client.set_value(slider, i)
            try:
                _, t1, _ = client.wait_html(rf"frame {i + 1} / ", after=seq, timeout_s=FRAME_TIMEOUT_S)
            except TimeoutError:
                tally.error("closed" if client.closed else "frame_timeout")
                if client.closed:
                    return
                continue
            current = i
            with tally.lock:
                tally.changes += 1
                if tally.timed:
                    tally.frame_ms.append(1e3 * (t1 - t0))
            stop.wait(think_s)
    except Exception:  # noqa: BLE001 - counted, the run goes on
        tally.error("client")
    finally:
        client.close()


def _whatif_client(port: int, windows: list[int], stop: threading.Event, tally: Tally) -> None:
    from mimic_viz.web.wsclient import ViserClient

    try:
        client = ViserClient(port)
    except OSError:
        tally.error("connect")
        return
    try:
        slider = client.wait_ready()
        button = client.wait_element("Re-synthesise this window")
        k = 0
        while not stop.is_set():
            i = windows[k % len(windows)]
            k += 1
            seq = client.html_seq
            client.set_value(slider, i)
            try:
                client.wait_html(rf"frame {i + 1} / ", after=seq, timeout_s=FRAME_TIMEOUT_S)
            except TimeoutError:
                tally.error("frame_timeout")
                continue
            seq = client.html_seq
            t0 = timer()
            client.click(button)
            try:
                _, t1, content = client.wait_html(
                    r"re-rendered|skipped|cannot|error|incomplete", after=seq, timeout_s=WHATIF_TIMEOUT_S
                )
            except TimeoutError:
                tally.error("closed" if client.closed else "whatif_timeout")
                if client.closed:
                    return
                continue
            if "re-rendered" not in content:
                tally.error("whatif_failed")
            elif tally.timed:
                with tally.lock:
                    tally.whatif_s.append(t1 - t0)
    except Exception:  # noqa: BLE001 - counted, the run goes on
        tally.error("client")
    finally:
        client.close()


def run_clients(clients: int, minutes: float, think_ms: float) -> None:
    """The benchmark (see the module docstring)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_serve import _tiny_checkpoint

    log = _make_log()
    frames, windows = _whatif_frames(log)
    duration = 60.0 * minutes
    warmup = min(WARMUP_S, 0.25 * duration)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ckpt = _tiny_checkpoint(tmp / "ckpt")
        server = Server(log, ckpt, tmp / "serve.err")
        stop = threading.Event()
        tally = Tally()
        threads = [
            threading.Thread(
                target=_scrubber, args=(server.port, frames, 100 + k, think_ms / 1e3, stop, tally), daemon=True
            )
            for k in range(clients)
        ]
        threads.append(threading.Thread(target=_whatif_client, args=(server.port, windows, stop, tally), daemon=True))
        try:
            t_start = timer()
            for t in threads:
                t.start()
            time.sleep(warmup)
            rss_warm = server.rss_mb()
            tally.timed = True
            samples = [rss_warm]
            while timer() - t_start < duration:
                time.sleep(min(10.0, max(0.0, duration - (timer() - t_start))))
                samples.append(server.rss_mb())
            rss_end = samples[-1]
            stop.set()
            for t in threads:
                t.join(timeout=WHATIF_TIMEOUT_S)
        finally:
            err = server.stop()
    tracebacks = err.count("Traceback")
    if tracebacks:
        tally.errors["server_traceback"] = tracebacks
    ms = np.asarray(tally.frame_ms) if tally.frame_ms else np.full(1, np.nan)
    common = {"clients": clients, "whatif_clients": 1, "minutes": minutes, "log": f"{WIDTH}x{HEIGHT} {SECONDS:g} s"}
    figure(
        "serve.clients.frame_change.p50",
        float(np.percentile(ms, 50)),
        "ms",
        what="slider value sent to the frame's update received, per scrubbing client, after the warm-up",
        changes=len(tally.frame_ms),
        think_ms=think_ms,
        **common,
    )
    figure(
        "serve.clients.frame_change.p95",
        float(np.percentile(ms, 95)),
        "ms",
        goal_ms=100,
        what="the same, 95th percentile",
        max_ms=round(float(np.max(ms)), 1),
        **common,
    )
    figure(
        "serve.clients.whatif.seconds.median",
        float(np.median(tally.whatif_s)) if tally.whatif_s else float("nan"),
        "s",
        what="click to the what-if's summary on the what-if client, while the others scrub (not a goal)",
        whatifs=len(tally.whatif_s),
    )
    figure(
        "serve.clients.errors",
        sum(tally.errors.values()),
        "count",
        goal=0,
        what="updates that never came, failed what-ifs, lost connections, server tracebacks",
        kinds=tally.errors,
    )
    figure(
        "serve.clients.rss_mb",
        rss_end,
        "MB",
        what="the mimic serve process's resident memory at the end (after_warmup: when timing began)",
        after_warmup=round(rss_warm, 1),
        max=round(max(samples), 1),
        growth_pct=round(100.0 * (rss_end - rss_warm) / rss_warm, 2),
        goal_growth_pct=10,
        warmup_s=warmup,
        **common,
    )


__all__ = ["run_clients"]
