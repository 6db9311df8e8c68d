"""Queries over a fleet index: both forms, their errors, events, and a policy's errors per tag."""

from __future__ import annotations

import polars as pl
import pytest
from fleethelpers import KEYS, errors_table, small_fleet

from mimic_core.errors import MimicError
from mimic_core.fleet.query import (
    ALL_ROW,
    TAG_ERROR_COLUMNS,
    QueryError,
    errors_by_tag,
    is_sql,
    match_error_logs,
    query_events,
    query_hits,
    run_query,
    tag_names,
    to_sql,
    with_frame_spans,
    worst_hits,
)
from mimic_core.fleet.store import scan_index


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return small_fleet(tmp_path_factory.mktemp("fleet") / "fleet")


def test_the_two_forms():
    assert is_sql("SELECT 1") and is_sql("  with a as (select 1) select * from a") and is_sql("select*from frames")
    assert not is_sql("selection and night") and not is_sql("night")
    assert to_sql("night and waiting;") == "SELECT * FROM frames WHERE night and waiting"
    with pytest.raises(QueryError, match="empty"):
        to_sql("   ")


def test_tags_are_the_boolean_columns_beyond_the_schema(fleet):
    assert tag_names(scan_index(fleet).collect_schema()) == ["crossing_street", "pedestrian_close", "waiting", "night"]


def test_a_condition_selects_the_frames_it_holds_on(fleet):
    hits = query_hits(fleet, "crossing_street AND NOT night", columns=["log", "frame"])
    assert hits.height == 100 and set(hits["log"]) == set(KEYS[:2])
    assert hits["frame"].min() == 100 and hits["frame"].max() == 149
    hits = query_hits(fleet, "person_ahead_m < 1.2 and night")
    assert hits.select("log", "frame").rows() == [(KEYS[2], 125), (KEYS[2], 410)]
    assert query_hits(fleet, "crossing_street or waiting", top=7).height == 7


def test_full_sql_runs_as_given(fleet):
    out = query_hits(fleet, "SELECT log, count(*) AS n FROM frames WHERE waiting GROUP BY log ORDER BY log")
    assert out.rows() == [(k, 50) for k in KEYS]
    out = query_hits(fleet, "WITH w AS (SELECT * FROM frames WHERE night) SELECT max(brightness) AS b FROM w")
    assert out["b"].to_list() == [pytest.approx(0.1)]


@pytest.mark.parametrize(
    "text, words",
    [
        ("crossing_street and", "expected an expression, found EOF (at the end)"),
        ("night ) and waiting", "found ) at column 7"),
        ("SELECT * FROM other", "relation 'other' was not found at column 15"),
        ("night; DROP TABLE frames", "one (and only one) statement"),
        ("speed > 'fast'", "cannot compare string"),
    ],
)
def test_a_query_that_does_not_parse_says_where_in_one_line(fleet, text, words):
    with pytest.raises(QueryError) as e:
        query_hits(fleet, text)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"query {text!r}: ") and words in msg, msg
    assert isinstance(e.value, MimicError)


@pytest.mark.parametrize("text", ["nite and waiting", "SELECT nite FROM frames"])
def test_an_unknown_column_names_the_columns_there_are(fleet, text):
    with pytest.raises(QueryError) as e:
        run_query(fleet, text)
    msg = str(e.value)
    assert "no column 'nite' (did you mean night?)" in msg and "\n" not in msg
    assert "tags: crossing_street, pedestrian_close, waiting, night" in msg and "person_ahead_m" in msg


def test_files_cannot_be_read_through_sql(fleet, tmp_path):
    other = tmp_path / "x.parquet"
    pl.DataFrame({"a": [1]}).write_parquet(other)
    with pytest.raises(QueryError):
        query_hits(fleet, f"SELECT * FROM read_parquet('{other}')")


def test_events_merge_runs_and_peak_where_smallest(fleet):
    ev = query_events(fleet, "pedestrian_close and not night", peak="person_ahead_m")
    assert ev.select("log", "start_frame", "end_frame", "peak_frame").rows() == [
        (KEYS[0], 120, 130, 125),
        (KEYS[0], 400, 420, 410),
        (KEYS[1], 120, 130, 125),
        (KEYS[1], 400, 420, 410),
    ]
    assert ev["name"].unique().to_list() == ["pedestrian_close and not night"]
    assert ev["duration_s"].to_list() == pytest.approx([1.0, 2.0, 1.0, 2.0])
    # a gap of 27 s between the two runs merges at 30 s
    assert query_events(fleet, "pedestrian_close", merge_gap_s=30.0).height == 3
    assert query_events(fleet, "pedestrian_close", min_duration_s=1.5).height == 3
    top = query_events(fleet, "pedestrian_close or waiting", top=2)
    assert top["duration_s"].to_list() == pytest.approx([4.9, 4.9])
    fastest = query_events(fleet, "frame between 500 and 519", peak="-speed", name="speedup")
    assert set(fastest["peak_frame"]) == {519} and set(fastest["name"]) == {"speedup"}


def test_events_need_the_frames_identity(fleet):
    with pytest.raises(QueryError, match="events need the columns log, t_ns and frame"):
        query_events(fleet, "SELECT log, count(*) AS n FROM frames GROUP BY log")
    with pytest.raises(QueryError, match="--peak 'nope'"):
        query_events(fleet, "waiting", peak="nope")


def test_frame_spans_count_time_and_distance(fleet):
    spans = with_frame_spans(scan_index(fleet)).collect()
    assert spans["span_s"].sum() == pytest.approx(3 * 60.0)
    per_log = spans.group_by("log").agg(pl.col("span_m").sum(), pl.col("dist_m").max())
    for d, m in per_log.select("dist_m", "span_m").rows():
        assert m == pytest.approx(d, rel=0.01)


def test_error_logs_match_by_key_suffix_and_time():
    keys = list(KEYS)
    matched, missing = match_error_logs(
        ["log_000.mcap", KEYS[2], "/data/robotB/log_001.mcap", "2026-05-02/log_000.mcap", "nope.mcap"], keys
    )
    assert matched == {
        "log_000.mcap": [KEYS[0], KEYS[1]],
        KEYS[2]: [KEYS[2]],
        "/data/robotB/log_001.mcap": [KEYS[2]],
        "2026-05-02/log_000.mcap": [KEYS[1]],
    }
    assert missing == ["nope.mcap"]


@pytest.mark.parametrize("bare", [False, True], ids=["keys", "bare names"])
def test_errors_per_tag(fleet, bare):
    table, placed, info = errors_by_tag(fleet, errors_table(bare_names=bare), fail_above=1.0)
    assert table.columns == list(TAG_ERROR_COLUMNS)
    assert info["placed"] == info["samples"] == 450 and info["ambiguous"] == 0  # bare names told apart by time
    rows = {r["tag"]: r for r in table.iter_rows(named=True)}
    assert table["tag"].to_list()[-1] == ALL_ROW
    ped, cross, wait = rows["pedestrian_close"], rows["crossing_street"], rows["waiting"]
    assert ped["samples"] == 3 * 9 and ped["mean"] == pytest.approx(2.5) and ped["failure_rate"] == 1.0
    assert cross["samples"] == 3 * 13 and cross["median"] == pytest.approx(1.2) and cross["failure_rate"] == 1.0
    assert wait["failure_rate"] == 0.0 and wait["fleet_hours"] == pytest.approx(3 * 5.0 / 3600)
    assert rows[ALL_ROW]["samples"] == 450 and rows[ALL_ROW]["fleet_hours"] == pytest.approx(3 * 60 / 3600)
    assert rows[ALL_ROW]["failures"] == 3 * (13 + 6)  # crossing, and the close pedestrians outside it
    worst = worst_hits(placed, "minADE_1s", tag="waiting", top=2)
    assert worst.height == 2 and set(worst["minADE_1s"]) == {0.3}


def test_errors_per_tag_of_a_query_and_unplaced_samples(fleet):
    errors = errors_table()
    errors = pl.concat([errors, errors.head(5).with_columns(pl.lit("elsewhere.mcap").alias("log"))])
    table, _placed, info = errors_by_tag(fleet, errors, query="not night")
    rows = {r["tag"]: r for r in table.iter_rows(named=True)}
    assert rows["night"]["samples"] == 0 and rows["night"]["fleet_hours"] == 0.0
    assert rows[ALL_ROW]["samples"] == 300 and rows[ALL_ROW]["fleet_hours"] == pytest.approx(2 * 60 / 3600)
    assert info["logs_not_found"] == ["elsewhere.mcap"] and info["unplaced"] == 5


def test_two_logs_of_one_name_over_the_same_time_are_ambiguous(tmp_path):
    from fleethelpers import log_frames, write_fleet

    fleet = write_fleet(tmp_path / "f", {k: log_frames(k, 0, "/r") for k in KEYS[:2]})  # same times
    errors = errors_table(bare_names=True).filter(pl.col("sample_id").str.starts_with("0:"))
    _t, _p, info = errors_by_tag(fleet, errors)
    assert info["ambiguous"] == errors.height and info["placed"] == 0


def test_an_unknown_metric_is_one_line(fleet):
    with pytest.raises(QueryError, match="--metric 'minADE_9s'"):
        errors_by_tag(fleet, errors_table(), metric="minADE_9s")


def test_the_consolidated_copy_is_sorted_by_log_and_time_without_sorting(tmp_path):
    from fleethelpers import log_frames, write_fleet

    from mimic_core.fleet.query import open_frames

    keys = ["b.mcap", "a/z.mcap", "B.mcap", "a.mcap", "a/b/c.mcap", "ä.mcap"]
    parts = {k: log_frames(k, j, "/r", n=40) for j, k in enumerate(keys)}
    fleet = write_fleet(tmp_path / "f", parts)
    df = open_frames(fleet).collect()
    assert (tmp_path / "f" / ".query").is_dir()
    assert df.height == 40 * len(keys)
    assert df.select("log", "t_ns").equals(df.select("log", "t_ns").sort("log", "t_ns"))
    assert df["log"].unique(maintain_order=True).to_list() == sorted(keys)
