"""A recording in Rerun's web viewer (headless Chromium): every view of the default blueprint shows data.

Serves a ``mimic view --save`` recording with ``rerun --serve-web`` on loopback, opens it in Debian's
Chromium through playwright (software rendering), and checks the screenshot view by view, the 3-D world
view in particular. The screenshot is kept under ``recordings/rerun-web/`` for a person to look at.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from webviewer import CHROMIUM_ARGS, MIN_COLOURED, chromium_path, coloured_share, served, view_boxes

from mimic_viz import style
from mimic_viz.rerun import Output, view_logs
from mimic_viz.rerun.blueprint import view_regions
from mimic_viz.rerun.registry import WORLD_VIEW

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")

SHOTS = Path(__file__).resolve().parents[2] / "recordings" / "rerun-web"
#: The software renderer needs tens of seconds for the first frame on a busy machine.
LOAD_TIMEOUT_S = 150.0
VIEWPORT = {"width": 1280, "height": 800}


def test_every_view_of_the_default_blueprint_draws_data(sim_log, catalog, tmp_path):
    if chromium_path() is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium); CI installs it")
    playwright = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    rrd = tmp_path / "web.rrd"
    (res,) = view_logs([sim_log], Output(save=rrd), catalog=catalog)
    regions = view_regions(tuple(res.rows))
    assert WORLD_VIEW.title in regions
    SHOTS.mkdir(parents=True, exist_ok=True)
    shot = SHOTS / "default_blueprint.png"
    shares: dict[str, float] = {}
    with served(rrd) as url, playwright.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(url, timeout=60_000)
            t_end = time.monotonic() + LOAD_TIMEOUT_S
            while time.monotonic() < t_end:
                time.sleep(5)
                page.screenshot(path=str(shot), timeout=120_000)
                rgb = _read_rgb(shot)
                boxes = view_boxes(rgb, regions, WORLD_VIEW.title, style.VIEWER_BACKGROUND.rgb)
                shares = {t: coloured_share(rgb, b) for t, b in boxes.items()}
                if shares and min(shares.values()) >= MIN_COLOURED:
                    break
        finally:
            browser.close()
    assert shares, f"the 3-D view never appeared; see {shot}"
    blank = {t: round(s, 4) for t, s in shares.items() if s < MIN_COLOURED}
    assert not blank, f"views without data after {LOAD_TIMEOUT_S:.0f} s: {blank}; see {shot}"


def _read_rgb(path: Path) -> np.ndarray:
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1].copy()


def test_an_h264_camera_shows_its_frame_in_the_web_viewer(sim_log, tmp_path):
    """Rerun's web viewer decodes the H.264 camera (WebCodecs, in headless Chromium too) and shows the frame
    the cursor is on: two recordings of different stretches open at their last frames, which differ."""
    if chromium_path() is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium); CI installs it")
    playwright = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")
    from mimic_viz.rerun.layers import LayerOptions

    SHOTS.mkdir(parents=True, exist_ok=True)
    crops = []
    for name, (start, end) in (("early", (0.0, 1.5)), ("late", (2.5, 4.0))):
        rrd = tmp_path / f"{name}.rrd"
        view_logs(
            [sim_log], Output(save=rrd), layers="image", start_s=start, end_s=end, opts=LayerOptions(video="h264")
        )
        shot = SHOTS / f"h264_{name}.png"
        with served(rrd) as url, playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(url, timeout=60_000)
                crop, t_end = None, time.monotonic() + LOAD_TIMEOUT_S
                while time.monotonic() < t_end:
                    time.sleep(5)
                    page.screenshot(path=str(shot), timeout=120_000)
                    rgb = _read_rgb(shot)
                    # the camera is the only view: the middle of the viewport, between the side panels
                    h, w = rgb.shape[:2]
                    box = (int(0.3 * w), int(0.2 * h), int(0.7 * w), int(0.6 * h))
                    sub = rgb[box[1] : box[3], box[0] : box[2]].astype(np.int16)
                    if sub.std() > 25 and coloured_share(rgb, box) > 0.02:  # a street, not the loading dots
                        crop = sub
                        break
            finally:
                browser.close()
        assert crop is not None, f"the H.264 camera never showed a frame after {LOAD_TIMEOUT_S:.0f} s; see {shot}"
        crops.append(crop)
    assert np.abs(crops[0] - crops[1]).mean() > 5, "the two recordings' last frames look the same"
