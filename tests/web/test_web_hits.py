"""The hit browser (``mimic serve FLEET --query``): a fleet query's events listed, a click opens the peak frame.

The index is built (``build_index``) over the web tests' folder of simulated logs; the query picks frame
numbers, so its events are known. One test drives the browser in Debian's chromium and keeps its screenshot
in ``recordings/web/`` (git-ignored) for a person to look at.
"""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

import pytest
from webhelpers import dismiss_notices

from mimic_viz.web import ServeOptions, WebApp
from mimic_viz.web.hits import EVERY_HIT, FleetHits, HitTable, hit_label, tag_choice

QUERY = "frame between 100 and 110 or frame between 250 and 262"
CHROMIUM = shutil.which("chromium")
OUT = Path(__file__).resolve().parents[2] / "recordings" / "web"


@pytest.fixture(scope="module")
def fleet(web_root, tmp_path_factory):
    from mimic_core.fleet.index import build_index

    out = tmp_path_factory.mktemp("hits") / "fleet"
    res = build_index([web_root], out)
    assert not res.failed
    return out


def test_hits_are_placed_in_the_folder_their_logs_were_indexed_under(fleet, web_root):
    hits = FleetHits(fleet, QUERY)
    assert hits.folder == web_root.resolve()
    ev = hits.events
    assert ev.select("log", "start_frame", "end_frame").rows() == [
        ("drive/log_000.mcap", 100, 110),
        ("drive/log_000.mcap", 250, 262),
    ]
    assert ev["served_log"].to_list() == ["drive/log_000.mcap"] * 2 and hits.initial == "drive/log_000.mcap"
    assert ev["peak_s"].to_list() == pytest.approx([5.25, 12.8], abs=0.06)
    longest = HitTable(ev).select("longest first")
    assert longest["start_frame"].to_list() == [250, 100] and longest["rank"].to_list() == [1, 2]
    assert hit_label(longest.row(0, named=True)).startswith("#1  drive/log_000 at 12.8 s · frame 256 · 0.6 s")


def test_each_hit_knows_the_tags_true_during_it(fleet):
    """``tags`` of an event: every tag true on one of its frames, as a plain filter over the frames says."""
    import polars as pl

    from mimic_core.fleet.query import event_tags, open_frames, tag_names

    ev = FleetHits(fleet, QUERY).events
    frames = open_frames(fleet).collect()
    tags = tag_names(frames.schema)
    for row in ev.iter_rows(named=True):
        during = frames.filter(
            (pl.col("log") == row["log"]) & pl.col("t_ns").is_between(row["start_ns"], row["end_ns"])
        )
        assert row["tags"] == [t for t in tags if during[t].any()]
    assert any(row["tags"] for row in ev.iter_rows(named=True))  # the sidewalk drive is tagged somewhere
    other = ev.head(1).with_columns(pl.lit("elsewhere/log_009.mcap").alias("log"))
    assert event_tags(fleet, other).to_list() == [[]]  # a log the index does not hold: no tag


def test_the_tag_filter_keeps_the_hits_during_a_tag_and_numbers_them_anew():
    import polars as pl

    from mimic_core.errors import ConfigError

    ev = pl.DataFrame(
        {
            "log": ["a.mcap", "a.mcap", "b.mcap"],
            "start_ns": [0, 10, 0],
            "duration_s": [1.0, 3.0, 2.0],
            "tags": [["night"], ["waiting", "night"], []],
        }
    )
    table = HitTable(ev)
    assert table.tag_counts() == {"night": 2, "waiting": 1}
    waiting = table.select(tag="waiting")
    assert waiting["start_ns"].to_list() == [10] and waiting["rank"].to_list() == [1]
    assert table.select("longest first", tag="night")["duration_s"].to_list() == [3.0, 1.0]
    assert table.select().height == 3
    with pytest.raises(ConfigError, match="no hit has the tag 'crowded'"):
        table.select(tag="crowded")


def test_a_moved_tree_is_found_with_logs(fleet, web_root, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(web_root, moved)
    hits = FleetHits(fleet, QUERY, [moved])
    assert hits.folder == moved.resolve() and hits.events["served_log"].null_count() == 0


def test_no_hits_is_one_line(fleet):
    from mimic_core.errors import ConfigError

    with pytest.raises(ConfigError, match="has no hits"):
        FleetHits(fleet, "frame < 0")


def test_a_hit_opens_its_log_at_its_peak(fleet, web_root):
    hits = FleetHits(fleet, QUERY)
    with WebApp(hits.folder, ServeOptions(port=0, hits=hits)) as app:
        assert app.log_name == "drive/log_000.mcap"
        app.open_log("short/log_001.mcap")
        browser = app.hits
        assert browser is not None and [b.visible for b in browser.buttons[:3]] == [True, True, False]
        assert "2 hits" in browser.summary.content
        browser.open_row(1)
        assert app.log_name == "drive/log_000.mcap" and app.scene.frame_number(app.frame) == 256
        browser.order.value = "longest first"  # a change refreshes the page
        assert browser.rows[0]["start_frame"] == 250
        browser.open_row(1)
        assert app.scene.frame_number(app.frame) == 105
        counts = browser.table.tag_counts()
        assert browser.tag.options == (EVERY_HIT, *(tag_choice(t, n) for t, n in counts.items()))
        tag, n = next(iter(counts.items()))
        browser.tag.value = tag_choice(tag, n)  # only the hits during that tag, numbered anew
        assert [b.visible for b in browser.buttons[:3]] == [True] * n + [False] * (3 - n)
        assert f"{n} hits during {tag} (of 2)" in browser.summary.content
        browser.tag.value = EVERY_HIT
        assert "2 hits" in browser.summary.content and "during" not in browser.summary.content


def test_serve_needs_a_fleet_index_for_query(capsys, web_root):
    from mimic_viz.cli import main

    assert main(["serve", str(web_root), "--query", "night"]) == 1
    err = capsys.readouterr().err
    assert (
        err.strip()
        == f"error: {web_root}: --query needs a fleet index folder (mimic index --out), not a folder of logs"
    )


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt install chromium)")
def test_the_hit_browser_in_a_real_browser(fleet):
    from playwright.sync_api import sync_playwright

    hits = FleetHits(fleet, QUERY)
    OUT.mkdir(parents=True, exist_ok=True)
    args = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox", "--disable-gpu-compositing"]
    with WebApp(hits.folder, ServeOptions(port=0, hits=hits)) as app, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=args)
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 800})
            page.goto(app.url)
            page.get_by_text(re.compile(r"frame 1 / \d+")).wait_for(timeout=30_000)
            dismiss_notices(page)
            assert len(app.wait_for_sessions(1)) == 1
            page.get_by_text("2 hits").wait_for(timeout=15_000)
            # "drive/log_000": the "." stands for the "/", which playwright's selector parser refuses
            page.get_by_role("button", name=re.compile(r"#2 +drive.log_000 at 12\.8 s")).click()
            deadline = time.monotonic() + 15
            while app.scene.frame_number(app.frame) != 256 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert app.scene.frame_number(app.frame) == 256
            page.get_by_text(f"frame {app.frame + 1} / {len(app.scene)}").wait_for(timeout=15_000)
            time.sleep(1.0)
            page.screenshot(path=OUT / "serve_hits.png")
        finally:
            browser.close()
