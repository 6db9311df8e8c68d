"""Rerun's web viewer in headless Chromium for the browser tests: serve a .rrd on loopback, screenshot it,
and find each blueprint view's region in the screenshot.

The viewer draws into one canvas (no DOM per view), so views are located from pixels: the 3-D view is the
only area painted in :data:`mimic_viz.style.VIEWER_BACKGROUND`, and the other views lie where the blueprint's
shares put them relative to it (:func:`mimic_viz.rerun.blueprint.view_regions`).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

CHROMIUM_ARGS = [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
#: Height of a view's title bar in the viewer (CSS pixels at scale 1).
TITLE_BAR_PX = 28
#: A view counts as drawn when this share of its central pixels is coloured (saturation and value > 60/255):
#: the recording's data is drawn in colour, the viewer's chrome, grid and axes are grey.
MIN_COLOURED = 0.01


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout_s} s")


@contextmanager
def served(rrd: Path):
    """``rerun --serve-web`` of ``rrd`` bound to 127.0.0.1; yields the URL that opens it in a browser."""
    web, grpc = free_port(), free_port()
    rerun = str(Path(sys.executable).with_name("rerun"))
    # Its own process group: the `rerun` entry point runs the viewer binary as a child, which a signal to the
    # entry point alone leaves running (busy, holding its ports) after the test.
    proc = subprocess.Popen(
        [rerun, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port", str(grpc), str(rrd)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        _wait_for_port(web, 30)
        _wait_for_port(grpc, 30)
        yield f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    finally:
        _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to the server's whole process group, SIGKILL to what is left after 10 s."""
    for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            continue
        try:  # the entry point is gone; its child may still be exiting
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.5)


def chromium_path() -> str | None:
    return shutil.which("chromium")


def view_boxes(rgb: np.ndarray, regions: dict, world_title: str, world_rgb) -> dict[str, tuple[int, int, int, int]]:
    """Pixel boxes (x0, y0, x1, y1) of the views in a screenshot ``rgb`` (H, W, 3) uint8.

    ``regions``: the views' fractions of the viewport; ``world_title`` the 3-D view's title and
    ``world_rgb`` its background colour, which gives the viewport's scale and offset. Empty when the 3-D
    view is not on screen yet.
    """
    ys, xs = np.nonzero(np.all(rgb == np.asarray(world_rgb, np.uint8), axis=-1))
    if not len(xs):
        return {}
    px0, py0, px1, py1 = xs.min(), ys.min() - TITLE_BAR_PX, xs.max() + 1, ys.max() + 1
    fx0, fy0, fx1, fy1 = regions[world_title]
    w, h = (px1 - px0) / (fx1 - fx0), (py1 - py0) / (fy1 - fy0)
    x0, y0 = px0 - fx0 * w, py0 - fy0 * h
    return {
        t: (int(x0 + a * w), int(y0 + b * h), int(x0 + c * w), int(y0 + d * h)) for t, (a, b, c, d) in regions.items()
    }


def coloured_share(rgb: np.ndarray, box: tuple[int, int, int, int]) -> float:
    """Share of coloured pixels in the middle of ``box`` (its title bar and margins left out)."""
    import cv2

    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    sub = rgb[int(y0 + 0.25 * h) : int(y1 - 0.1 * h), int(x0 + 0.15 * w) : int(x1 - 0.15 * w)]
    if not sub.size:
        return 0.0
    hsv = cv2.cvtColor(np.ascontiguousarray(sub), cv2.COLOR_RGB2HSV)
    return float(((hsv[..., 1] > 60) & (hsv[..., 2] > 60)).mean())
