"""`mimic report`: the fleet's HTML page, and the page in a real browser (Debian's chromium via playwright).

The page must open from disk with no network: every request the browser makes is recorded and must be the
file itself; every plotly figure must have drawn its SVG, and the console must show no error. The screenshot
is kept in ``recordings/web/`` (git-ignored) for a person to look at.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import fleethelpers
import pytest

CHROMIUM = shutil.which("chromium")
ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox", "--disable-background-networking"]
OUT = Path(__file__).resolve().parents[2] / "recordings" / "web"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from mimic_viz.cli import main

    d = tmp_path_factory.mktemp("report")
    fleet = fleethelpers.small_fleet(d / "fleet")
    errors = d / "errors.parquet"
    fleethelpers.errors_table(bare_names=True).write_parquet(errors)
    out = d / "report.html"
    assert main(["report", str(fleet), "--per-sample", str(errors), "--out", str(out), "--json"]) == 0
    return out


def test_the_page_holds_every_section_and_plotly_once(report):
    page = report.read_text()
    for words in (
        "3 logs, 1,800 frames, 0.05 hours",
        "hours per tag and lighting",
        "Tag co-occurrence",
        "Speed (hours per bin)",
        "Curvature (hours per bin)",
        "Abnormal segments",
        "minADE_1s per tag",
        "Worst samples per tag",
        "(log robotA/2026-05-01/log_000.mcap not found; --logs DIR)",
    ):
        assert words in page, words
    assert page.count("plotly.js v") == 1  # the bundle, once
    assert "<script src=" not in page  # (the bundle names its CDN for maps; the browser test sees no request)
    assert page.count('class="plotly-graph-div"') == 6


def test_report_json_and_bad_input(capsys, report, tmp_path):
    from mimic_viz.cli import main

    fleet = report.parent / "fleet"
    assert main(["report", str(fleet), "--out", str(tmp_path / "r.html"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (
        doc["figures"] == 5
        and doc["logs"] == 3
        and doc["tags"] == ["crossing_street", "pedestrian_close", "waiting", "night"]
    )
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "x.html")]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"error: {tmp_path}: not a fleet index (no index.json; make one with mimic index)"
    assert not (tmp_path / "x.html").exists()


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt install chromium)")
def test_every_plot_renders_from_disk_without_network_or_console_errors(report):
    from playwright.sync_api import sync_playwright

    OUT.mkdir(parents=True, exist_ok=True)
    errors, requests = [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(report.as_uri())
            page.wait_for_load_state("load")
            page.wait_for_function(
                "() => [...document.querySelectorAll('.plotly-graph-div')].every(d => d.querySelector('.main-svg'))",
                timeout=30_000,
            )
            divs = page.locator(".plotly-graph-div")
            assert divs.count() == 6
            for i in range(divs.count()):
                d = divs.nth(i)
                assert d.locator(".main-svg").count() >= 1, f"figure {i} drew no svg"
                # something is drawn: bars, heatmap image or markers
                drawn = d.locator(".barlayer g.point > path, .heatmaplayer g.hm image, .scatterlayer path.point")
                assert drawn.count() > 0, f"figure {i} has no marks"
            page.screenshot(path=OUT / "fleet_report.png", full_page=True)
        finally:
            browser.close()
    assert errors == [], errors
    assert all(u.startswith("file://") or u.startswith("data:") for u in requests), requests
