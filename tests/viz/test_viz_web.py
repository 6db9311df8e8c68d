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
