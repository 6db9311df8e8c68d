"""The web UI in a real browser: Debian's chromium driven by playwright, WebGL in software (SwiftShader).

Loads the page, waits for the scene, moves the frame slider, and checks
that the 3-D canvas shows something and that what it shows changed. Two
pages at once show two frames, each its own; one is reloaded while its
what-if is being computed. The screenshots are kept in ``recordings/web/``
(git-ignored) for a person to look at.
"""

from __future__ import annotations

import dataclasses
import io
import re
import shutil
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from webhelpers import GatedWhatIf, dismiss_notices, quiet_sim

CHROMIUM = shutil.which("chromium")
ARGS = [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    # software compositing: the first screenshot of a WebGL page is several times faster than through the GPU path
    "--disable-gpu-compositing",
]
OUT = Path(__file__).resolve().parents[2] / "recordings" / "web"

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="needs Debian's chromium (apt install chromium; .ci/run installs it)"
)


@pytest.fixture(scope="module")
def browser_log(tmp_path_factory):
    """A 6 s simulated log at 160x90: enough pixels for a cloud a screenshot can tell apart."""
    from mimic_core.sim.simulate import simulate_log

    path = tmp_path_factory.mktemp("browser") / "log_000.mcap"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(path, quiet_sim(6.0, seed=2, width=160, height=90))
    return path


def canvas_pixels(page) -> np.ndarray:
    """The 3-D canvas as it is drawn now: (H, W, 3) uint8."""
    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def wait_for_scene(page, timeout_s: float = 25.0) -> np.ndarray:
    """The canvas once it shows more than a flat background (software WebGL is slow to start)."""
    deadline = time.monotonic() + timeout_s
    while True:
        px = canvas_pixels(page)
        if px.std() > 12 or time.monotonic() > deadline:
            return px
        time.sleep(0.5)


def open_page(browser, url: str):
    """A page of the UI, loaded: its frame summary shown, the software-WebGL notice closed."""
    page = browser.new_page(viewport={"width": 960, "height": 600})
    page.goto(url)
    page.get_by_text(re.compile(r"frame 1 / \d+")).wait_for(timeout=30_000)
    dismiss_notices(page)
    return page


def test_the_page_shows_the_scene_and_follows_the_slider(browser_log):
    from playwright.sync_api import sync_playwright

    from mimic_viz.web import ServeOptions, WebApp

    OUT.mkdir(parents=True, exist_ok=True)
    with WebApp(browser_log, ServeOptions(port=0)) as app, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = open_page(browser, app.url)
            assert len(app.wait_for_sessions(1)) == 1 and app.session.client_id is not None  # the page's
            before = wait_for_scene(page)
            page.screenshot(path=OUT / "serve_before.png")
            assert before.std() > 12, "the 3-D canvas is blank"

            # click the frame slider's track three quarters of the way along
            track = page.locator(".mantine-Slider-root").first
            box = track.bounding_box()
            page.mouse.click(box["x"] + 0.75 * box["width"], box["y"] + box["height"] / 2)
            deadline = time.monotonic() + 15
            while app.frame < len(app.scene) // 2 and time.monotonic() < deadline:  # app.frame: the page's session
                time.sleep(0.1)
            assert app.frame >= len(app.scene) // 2, f"the server did not follow the slider (frame {app.frame})"
            page.get_by_text(f"frame {app.frame + 1} / {len(app.scene)}").wait_for(timeout=15_000)
            time.sleep(1.0)  # the new cloud and image reach the GPU
            after = wait_for_scene(page)
            page.screenshot(path=OUT / "serve_after.png")
        finally:
            browser.close()
    assert after.std() > 12, "the 3-D canvas is blank after the frame change"
    changed = np.abs(after.astype(int) - before.astype(int)).max(axis=2) > 30
    assert changed.mean() > 0.02, f"the scene did not change ({changed.mean():.3%} of the pixels)"


def show_frame(session, page, i: int) -> int:
    """Move ``session`` to frame ``i`` and wait for its page to say so; the frame shown. On a loaded machine
    (the suite's two workers and a software-rendering Chromium) a page can take long to draw a change: it is
    asked once more, with the next frame, before the page counts as not following its session."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    n = len(session.scene)
    for k in (i, i + 1):
        session.set_frame(k)
        try:
            page.get_by_text(f"frame {k + 1} / {n}").wait_for(timeout=20_000)
            return k
        except PlaywrightTimeout:
            continue
    raise AssertionError(f"the page never showed frame {i + 1} or {i + 2} of its session")


def test_two_pages_show_their_own_frames_and_a_reload_mid_what_if_starts_afresh(browser_log, capfd):
    from playwright.sync_api import sync_playwright

    from mimic_viz.web import ServeOptions, WebApp

    OUT.mkdir(parents=True, exist_ok=True)
    with WebApp(browser_log, ServeOptions(port=0)) as app, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            pages = [open_page(browser, app.url)]
            pages.append(open_page(browser, app.url))
            first, second = app.wait_for_sessions(2)
            n = len(first.scene)
            shown = [show_frame(s, p, i) for s, p, i in ((first, pages[0], n // 5), (second, pages[1], 4 * n // 5))]
            assert (first.frame, second.frame) == tuple(shown)
            time.sleep(1.0)  # the new clouds and images reach the GPU
            shots = []
            for k, page in enumerate(pages):
                shots.append(wait_for_scene(page))
                page.screenshot(path=OUT / f"serve_two_{k}.png")
            assert all(px.std() > 12 for px in shots), "a page's 3-D canvas is blank"
            differ = np.abs(shots[0].astype(int) - shots[1].astype(int)).max(axis=2) > 30
            assert differ.mean() > 0.02, f"the two pages show the same scene ({differ.mean():.3%} differ)"

            # the second page asks "what if" and is reloaded while the answer is computed
            gated = GatedWhatIf(second._what_ifs())
            second._whatif = gated
            pages[1].get_by_text("What if", exact=True).click()
            pages[1].get_by_role("button", name="Re-synthesise this window").click()
            assert gated.run.waiting.wait(15), "the click did not reach the server"
            pages[1].reload()
            pages[1].get_by_text(f"frame 1 / {n}").wait_for(timeout=30_000)
            deadline = time.monotonic() + 15
            while (second.client_id in app.sessions or len(app.sessions) != 2) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert second.client_id not in app.sessions and len(app.sessions) == 2
            fresh = app.sessions[max(app.sessions)]
            assert fresh is not second and fresh.frame == 0
            gated.run.open.set()  # the old page's answer comes now, to nobody
            deadline = time.monotonic() + 20
            while second.log is not None and time.monotonic() < deadline:
                time.sleep(0.1)
            assert second.log is None and fresh.last_whatif is None
            show_frame(fresh, pages[1], n // 2)  # the reloaded page works
            assert first.frame == shown[0]  # and the other page was left alone
        finally:
            browser.close()
    err = capfd.readouterr().err
    assert "Traceback" not in err
    assert sum(f"client {second.client_id} left during a what-if" in line for line in err.splitlines()) == 1, err


def test_a_log_of_four_cameras_shows_a_frustum_and_an_image_of_each(tmp_path):
    """The side and rear cameras' frustums carry their images in 3-D, and their images are in the panel."""
    from playwright.sync_api import sync_playwright

    from mimic_core.sim.simulate import simulate_log
    from mimic_viz.web import ServeOptions, WebApp

    path = tmp_path / "cameras.mcap"
    cfg = quiet_sim(3.0, seed=2, width=160, height=90)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(path, dataclasses.replace(cfg, camera_hz=5, cameras=("front", "left", "right", "rear")))
    OUT.mkdir(parents=True, exist_ok=True)
    with WebApp(path, ServeOptions(port=0)) as app, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(app.url)
            page.get_by_text(re.compile(r"frame 1 / \d+")).wait_for(timeout=30_000)
            dismiss_notices(page)
            (session,) = app.wait_for_sessions(1)
            session.set_layer("cloud", False)  # the frustums and their images, not the cloud, are what is looked at
            show_frame(session, page, len(session.scene) // 2)
            for name in ("left", "right", "rear"):
                page.get_by_text(f"camera {name}").first.wait_for(timeout=15_000)  # each image in the panel
            time.sleep(1.5)  # the images reach the GPU
            px = wait_for_scene(page)
            page.screenshot(path=OUT / "serve_cameras.png")
        finally:
            browser.close()
    assert px.std() > 12, "the 3-D canvas is blank"
