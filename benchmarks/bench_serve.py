"""Web UI benchmark (`mimic serve`): a frame change with every layer on, and a "what if" re-synthesis.

On a simulated 16 s, 20 Hz, 640x360 log with depth (made once under
recordings/bench/, then reused), served by :class:`mimic_viz.web.WebApp`
with its catalog, hand-made policy files (the test suite's, so the modes
layer has something to draw) and every layer on, with a websocket client
connected over loopback the way a browser is:

* ``serve.frame_change.median``: from ``app.set_frame(i)`` to the last byte
  of the scene update arriving at the client (the cloud of about 65k points,
  the image, the pose, the lines, the panel), over frames not seen before
  (nothing cached). Goal: <= 50 ms. Reference in the same run: viser
  sending the same cloud and image as freshly added nodes, arrays made
  beforehand (the transport's floor).
* ``serve.frame_change.build.median``: the part spent building and queuing
  the update in ``set_frame``, and ``.build.cpu_median`` its CPU time (what
  it costs when the machine is not shared; not goals).
* ``serve.whatif.seconds.median``: one "what if" of a window: perturb, re-render
  the current view, draw the panel images (a new window each time, its clouds
  not cached). Goal: <= 1 s. With ``--checkpoint``-style policy runs: the
  ``tiny`` preset, untrained, re-rendering its 4 history views
  (``serve.whatif_policy.seconds.median``). Reference: the expansion's
  ``WindowSynth.render_history`` of the same window (all 16 history views).

With ``--clients N``: N browsers scrubbing at once and one asking "what
if" against one ``mimic serve`` (frame change p50 / p95, errors, the
server's memory over the run; see ``benchmarks/_serve_clients.py``).

Usage: python benchmarks/bench_serve.py [--frames 20] [--windows 4]
       python benchmarks/bench_serve.py --clients 5 [--minutes 2] [--think-ms 100]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np
from _common import ROOT, figure, quiet_log, timer

WIDTH, HEIGHT = 640, 360
#: pixels sampled for the cloud: every 3rd of 640 x 360; with the pixels without depth left out, about 65k points
CLOUD_PIXELS = WIDTH * HEIGHT // 3
IDLE_S = 0.15  # an update is over when nothing more arrives for this long


def _make_log() -> Path:
    return quiet_log(f"serve_16s_{WIDTH}x{HEIGHT}", 16.0, 2, WIDTH, HEIGHT, "serve.make_log.seconds")


def _policy_files(log: Path, out: Path):
    """The test suite's hand-made PREDICTIONS / SAMPLES / errors / anchors (tests/viz/vizhelpers.py)."""
    spec = importlib.util.spec_from_file_location("vizhelpers", ROOT / "tests" / "viz" / "vizhelpers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["vizhelpers"] = module
    spec.loader.exec_module(module)
    inputs, _frames = module.write_policy_files(log, out)
    return inputs


class Listener:
    """A websocket client of the viser server that records when each message arrives and its size."""

    def __init__(self, port: int):
        import viser
        from websockets.sync.client import connect

        self.ws = connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None, compression=None
        )
        self.arrivals: list[tuple[float, int]] = []
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for msg in self.ws:
                self.arrivals.append((timer(), len(msg)))
        except Exception:  # noqa: BLE001 - the server closed the connection
            return

    def settle(self) -> int:
        """Wait until the server has been quiet for IDLE_S; the number of messages so far."""
        while True:
            n = len(self.arrivals)
            time.sleep(IDLE_S)
            if len(self.arrivals) == n:
                return n

    def last_arrival_after(self, start: int, t0: float) -> tuple[float, int]:
        """(seconds from t0 to the last message since index ``start``, bytes since then)."""
        got = self.arrivals[start:]
        if not got:
            return float("nan"), 0
        return got[-1][0] - t0, sum(n for _, n in got)

    def close(self) -> None:
        self.ws.close()


def bench_frames(app, listener: Listener, frames: list[int]):
    delivered, built, cpu, sizes, points = [], [], [], [], []
    for i in frames:
        start = listener.settle()
        t0, c0 = timer(), time.thread_time()
        built.append(app.set_frame(i))
        cpu.append(time.thread_time() - c0)
        listener.settle()
        dt, nbytes = listener.last_arrival_after(start, t0)
        delivered.append(dt)
        sizes.append(nbytes)
        points.append(len(app.layers.nodes["cloud"].points))
    return delivered, built, cpu, int(np.median(points)), int(np.median(sizes))


def bench_reference(app, listener: Listener, frames: list[int]) -> list[float]:
    """The same clouds and images sent as new nodes with arrays made beforehand: viser's own cost."""
    scene = app.scene
    made = [(scene.cloud(i), scene.image(i)) for i in frames]
    fov, aspect = scene.camera_fov
    out = []
    for (pts, cols), img in made:
        start = listener.settle()
        t0 = timer()
        with app.server.atomic():
            app.server.scene.add_point_cloud("/reference/cloud", pts, cols, point_size=0.05, precision="float32")
            app.server.scene.add_camera_frustum("/reference/frustum", fov=fov, aspect=aspect, image=img, format="jpeg")
        listener.settle()
        out.append(listener.last_arrival_after(start, t0)[0])
    app.server.scene.remove_by_name("/reference")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20, help="frame changes timed")
    ap.add_argument("--windows", type=int, default=4, help="what-if windows timed")
    ap.add_argument("--clients", type=int, default=0, help="scrubbing clients at once (and one what-if client)")
    ap.add_argument("--minutes", type=float, default=2.0, help="with --clients: how long (10 for the goal)")
    ap.add_argument("--think-ms", type=float, default=100.0, help="with --clients: pause after each frame change")
    args = ap.parse_args()
    if args.clients:
        from _serve_clients import run_clients

        run_clients(args.clients, args.minutes, args.think_ms)
        return

    from mimic_core.curation import curate
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_viz.web import ServeOptions, WebApp
    from mimic_viz.web.layers import LAYER_KEYS

    log = _make_log()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            catalog = curate([log], tmp / "catalog.parquet").catalog
        policy = _policy_files(log, tmp / "policy")
        with WebApp(log, ServeOptions(catalog=catalog, policy=policy, port=0, max_points=CLOUD_PIXELS)) as app:
            for key in LAYER_KEYS:
                app.set_layer(key, True)
            listener = Listener(app.port)
            try:
                rng = np.random.default_rng(0)
                n = len(app.scene)
                frames = [int(f) for f in rng.choice(np.arange(1, n), size=min(args.frames, n - 1), replace=False)]
                delivered, built, cpu, points, nbytes = bench_frames(app, listener, frames)
                reference = bench_reference(app, listener, frames)
            finally:
                listener.close()
            figure(
                "serve.frame_change.median",
                1e3 * float(np.median(delivered)),
                "ms",
                what="set_frame to the last byte at a loopback websocket client, every layer on, nothing cached",
                goal_ms=50,
                points=points,
                bytes=nbytes,
                frames=len(frames),
                p90_ms=round(1e3 * float(np.percentile(delivered, 90)), 2),
            )
            figure(
                "serve.frame_change.median.reference",
                1e3 * float(np.median(reference)),
                "ms",
                what="viser add_point_cloud + add_camera_frustum of the same cloud and image, made beforehand",
            )
            figure(
                "serve.frame_change.build.median",
                1e3 * float(np.median(built)),
                "ms",
                what="building and queuing the update inside set_frame (not a goal)",
            )
            figure(
                "serve.frame_change.build.cpu_median",
                1e3 * float(np.median(cpu)),
                "ms",
                what="CPU time of the calling thread in set_frame: the build without waiting for a shared CPU",
            )

            # what if: windows the expansion perturbs, none seen before
            scene = app.scene
            candidates = [i for i in range(0, len(scene), 10) if _expandable(app, i, PerturbConfig(alpha=0.5))]
            chosen = candidates[:: max(1, len(candidates) // max(1, args.windows))][: args.windows]
            times, full = [], []
            app.set_frame(chosen[-1] + 5)
            t0 = timer()
            app.what_if(0.5)  # the first in a process also imports the expansion and compiles its kernels
            figure(
                "serve.whatif.first.seconds",
                timer() - t0,
                "s",
                what="the first what-if of a process (imports, kernel compilation, then one window; not a goal)",
            )
            cpu_w = []
            for i in chosen:
                app.set_frame(i)
                t0, c0 = timer(), time.thread_time()
                app.what_if(0.5)
                times.append(timer() - t0)
                cpu_w.append(time.thread_time() - c0)
            for i in chosen:
                synth = app._whatif.synth
                t0 = timer()
                synth.render_history(synth.perturb(int(scene.t_ns[i]), PerturbConfig(alpha=-0.5)))
                full.append(timer() - t0)
            figure(
                "serve.whatif.seconds.median",
                float(np.median(times)),
                "s",
                goal_s=1.0,
                windows=len(chosen),
                cpu_s=round(float(np.median(cpu_w)), 3),
                what="perturb the window, re-render the current view, draw both panel images (clouds not cached)",
                size=f"{app._whatif.synth.cfg.size[0]}x{app._whatif.synth.cfg.size[1]}",
            )
            figure(
                "serve.whatif.seconds.median.reference",
                float(np.median(full)),
                "s",
                what="WindowSynth.render_history of the same windows: all 16 history views (clouds cached)",
            )
        ckpt = _tiny_checkpoint(tmp / "ckpt")
        with WebApp(log, ServeOptions(checkpoint=ckpt, port=0)) as app:
            ptimes, pcpu = [], []
            for i in chosen:
                app.set_frame(i)
                t0, c0 = timer(), time.thread_time()
                res = app.what_if(0.5)
                ptimes.append(timer() - t0)
                pcpu.append(time.thread_time() - c0)
            figure(
                "serve.whatif_policy.seconds.median",
                float(np.median(ptimes)),
                "s",
                goal_s=1.0,
                cpu_s=round(float(np.median(pcpu)), 3),
                what=f"the same with the tiny policy: {res.views_rendered} views re-rendered, then the model",
            )


def _expandable(app, i: int, pcfg) -> bool:
    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.synth import WindowSynth

    if not hasattr(_expandable, "synth"):
        _expandable.synth = WindowSynth(app.log)
    try:
        _expandable.synth.perturb(int(app.scene.t_ns[i]), pcfg)
        return True
    except WindowSkipped:
        return False


def _tiny_checkpoint(path: Path) -> Path:
    import torch

    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    return save_checkpoint(path, MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400), load_pretrained=False))


if __name__ == "__main__":
    main()
