"""End to end: simulated logs (64x36), a real index (build_index), then query, events, --view, errors, report."""

from __future__ import annotations

import json
import warnings

import polars as pl
import pytest

from mimic_core.fleet.index import build_index
from mimic_core.fleet.query import errors_by_tag, query_events, query_hits
from mimic_core.fleet.store import scan_index
from mimic_core.fleet.tags import TAGS


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    from mimic_core.sim.simulate import SimConfig, simulate_log

    d = tmp_path_factory.mktemp("e2e")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(d / "logs" / "r1" / "log_000.mcap", SimConfig(seconds=30.0, seed=4, width=64, height=36))
        simulate_log(d / "logs" / "r2" / "log_000.mcap", SimConfig(seconds=10.0, seed=5, width=64, height=36))
    res = build_index([d / "logs"], d / "fleet")
    assert not res.failed
    return d


def test_every_tag_is_a_column_a_query_reads(real):
    schema = scan_index(real / "fleet").collect_schema()
    for t in TAGS:
        assert schema[t.name] == pl.Boolean
    counts = query_hits(
        real / "fleet", "SELECT " + ", ".join(f"sum(CAST({t.name} AS INT)) AS {t.name}" for t in TAGS) + " FROM frames"
    )
    assert counts.width == len(TAGS)
    total = query_hits(real / "fleet", "SELECT count(*) AS n FROM frames")["n"][0]
    assert total == pytest.approx(40 * 20, abs=4)  # 20 Hz camera


def test_a_tags_events_peak_where_the_tag_does(real):
    fleet = real / "fleet"
    tagged = [t.name for t in TAGS if query_hits(fleet, t.name, top=1).height]
    assert tagged, "the simulated drives carry no tag at all"
    tag = next((t for t in TAGS if t.name in tagged and t.peak is not None), None)
    if tag is None:
        pytest.skip(f"no tag with a peak among {tagged}")
    ev = query_events(fleet, tag.name)
    frames = scan_index(fleet).filter(pl.col(tag.name)).with_columns(tag.peak.alias("_p")).collect()
    for r in ev.iter_rows(named=True):
        inside = frames.filter((pl.col("log") == r["log"]) & pl.col("t_ns").is_between(r["start_ns"], r["end_ns"]))
        best = inside.sort(pl.col("_p").fill_null(float("inf")))["frame"][0]
        assert r["peak_frame"] == best


def test_errors_by_bare_name_over_a_real_index(real):
    fleet = real / "fleet"
    frames = scan_index(fleet).select("log", "t_ns", "frame", "speed").collect()
    errors = frames.filter(pl.col("frame") % 5 == 0).select(
        pl.col("frame").cast(pl.String).alias("sample_id"),
        pl.col("log").str.split("/").list.last().alias("log"),  # bare names: both logs are log_000.mcap
        "t_ns",
        "frame",
        (pl.col("speed").abs() * 2).alias("minADE_1s"),
        pl.lit(1.0).alias("minFDE_1s"),
        pl.lit(True).alias("tp_1s"),
    )
    table, placed, info = errors_by_tag(fleet, errors)
    assert info["placed"] == errors.height and info["ambiguous"] == 0  # told apart by their times
    assert set(placed["log"]) == {"r1/log_000.mcap", "r2/log_000.mcap"}
    assert table["tag"].to_list()[-1] == "(all)" and table["samples"][-1] == errors.height


def test_cli_view_and_report_over_a_real_index(capsys, real, tmp_path):
    from mimic_viz.cli import main

    fleet = real / "fleet"
    rrd = tmp_path / "hits.rrd"
    assert (
        main(
            [
                "query",
                str(fleet),
                "speed > 0.5",
                "--events",
                "--top",
                "2",
                "--view",
                str(rrd),
                "--json",
                "--layers",
                "image,series",
                "--window",
                "1",
            ]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["clips"]) == len(doc["rows"]) >= 1 and rrd.stat().st_size > 0
    assert all(r["view"].startswith("mimic view ") for r in doc["rows"])
    out = tmp_path / "report.html"
    assert main(["report", str(fleet), "--out", str(out)]) == 0
    page = out.read_text()
    assert "2 logs" in page and page.count('class="plotly-graph-div"') == 5
