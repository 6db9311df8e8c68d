"""`mimic query`: hits, events, SQL, errors per tag, --out / --json / --view, and one-line errors."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import fleethelpers
import polars as pl
import pytest
from clihelpers import check_help_and_example, run


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return fleethelpers.small_fleet(tmp_path_factory.mktemp("q") / "fleet")


@pytest.fixture(scope="module")
def errors_file(fleet):
    path = fleet.parent / "errors.parquet"
    fleethelpers.errors_table(bare_names=True).write_parquet(path)
    return path


@pytest.fixture(scope="module")
def real_fleet(tmp_path_factory):
    """A fleet index over one simulated 8 s log (64x36) in a folder, its tags on frames 100-149 and 120-130."""
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    d = tmp_path_factory.mktemp("qreal")
    quiet = QuirkConfig(park_start_prob=0.0, park_rate_per_min=0.0, reverse_rate_per_min=0.0, spin_rate_per_min=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(
            d / "logs" / "day1" / "log_000.mcap", SimConfig(seconds=8.0, seed=3, width=64, height=36, quirks=quiet)
        )
    return fleethelpers.fleet_over_logs(d / "fleet", d / "logs", ["day1/log_000.mcap"])


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "query")


def test_a_condition_prints_its_frames(capsys, fleet):
    rc, out, err = run(capsys, "query", fleet, "crossing_street and night", "--top", "3")
    assert rc == 0 and err == "", err
    assert "3 frame(s) where crossing_street and night" in out
    assert out.count("robotB/log_001.mcap") == 3 and "crossing_street, night" in out and "10.0" in out


def test_a_long_answer_says_how_to_get_the_rest(capsys, fleet):
    rc, out, _ = run(capsys, "query", fleet, "waiting")
    assert rc == 0 and "150 frame(s)" in out and "110 more (--top N, --json or --out for all)" in out


def test_events_and_json_and_out(capsys, fleet, tmp_path):
    out_file = tmp_path / "hits.parquet"
    rc, out, err = run(
        capsys, "query", fleet, "pedestrian_close", "--events", "--peak", "person_ahead_m", "--json", "--out", out_file
    )
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["kind"] == "events" and len(doc["rows"]) == 6
    first = doc["rows"][0]
    assert first["peak_frame"] == 125 and first["peak_s"] == pytest.approx(12.5) and first["duration_s"] == 1.0
    assert "view" not in first  # the logs are not on this machine
    back = pl.read_parquet(out_file)
    assert back.height == 6 and back["peak_frame"].to_list() == [125, 410] * 3
    rc, out, err = run(capsys, "query", fleet, "pedestrian_close", "--events", "--top", "2", "--merge-gap", "0.5")
    assert rc == 0 and "2 event(s) of 'pedestrian_close'" in out
    assert out.count("2.0 ") >= 2  # the two longest: 2 s each


def test_sql_prints_its_columns(capsys, fleet):
    rc, out, err = run(capsys, "query", fleet, "SELECT log, count(*) AS n FROM frames WHERE night GROUP BY log")
    assert rc == 0, err
    assert "robotB/log_001.mcap" in out and "600" in out and "1 row(s)" in out


def test_errors_per_tag(capsys, fleet, errors_file):
    rc, out, err = run(capsys, "query", fleet, "true", "--per-sample", errors_file, "--json", "--fail-above", "2")
    assert rc == 0, err
    doc = json.loads(out)
    rows = {r["tag"]: r for r in doc["rows"]}
    assert doc["kind"] == "tags" and rows["pedestrian_close"]["failure_rate"] == 1.0
    assert rows["crossing_street"]["failure_rate"] == pytest.approx(9 / 39)  # 1.2 m is no failure above 2 m
    assert rows["(all)"]["samples"] == 450 and doc["placed"]["ambiguous"] == 0
    rc, out, err = run(capsys, "query", fleet, "not night", "--per-sample", errors_file)
    assert rc == 0, err
    assert "minADE_1s per tag over the hits of 'not night'" in out and "100.0%" in out
    assert "300 of 450 samples in the query's hits" in " ".join(out.split())


def test_events_with_errors_worst_first(capsys, fleet, errors_file):
    rc, out, err = run(
        capsys, "query", fleet, "crossing_street or waiting", "--events", "--per-sample", errors_file, "--json"
    )
    assert rc == 0, err
    rows = json.loads(out)["rows"]
    assert [r["max_minADE_1s"] for r in rows[:3]] == [2.5, 2.5, 2.5] and rows[-1]["max_minADE_1s"] == 0.3
    assert all(r["samples"] == 13 for r in rows[:3])


def test_unplaced_samples_are_a_warning(capsys, fleet, tmp_path):
    errors = fleethelpers.errors_table().head(4).with_columns(pl.lit("gone.mcap").alias("log"))
    path = tmp_path / "e.parquet"
    errors.write_parquet(path)
    rc, _out, err = run(capsys, "query", fleet, "true", "--per-sample", path)
    assert rc == 0
    assert f"warning: {path}: 1 log(s) not in the index: gone.mcap" in err


@pytest.mark.parametrize(
    "args, words",
    [
        (("nite",), "no column 'nite' (did you mean night?); tags: crossing_street"),
        (("night and",), "query 'night and': expected an expression, found EOF"),
        (("waiting", "--events", "--peak", "nope"), "--peak 'nope': no column 'nope'"),
        (("true", "--per-sample", "{missing}"), "no such file or directory"),
    ],
)
def test_bad_input_is_one_line(capsys, fleet, tmp_path, args, words):
    args = [a.format(missing=tmp_path / "missing.parquet") for a in args]
    rc, out, err = run(capsys, "query", fleet, *args)
    assert rc == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], err


def test_not_an_index_is_one_line(capsys, tmp_path):
    rc, out, err = run(capsys, "query", tmp_path, "night")
    assert rc == 1 and out == ""
    assert err.strip() == f"error: {tmp_path}: not a fleet index (no index.json; make one with mimic index)"


def test_view_writes_one_recording_of_the_hits(capsys, real_fleet, tmp_path):
    import sys as _sys

    sys_path = str(Path(__file__).parents[1] / "viz")
    if sys_path not in _sys.path:
        _sys.path.insert(0, sys_path)
    from rrd import rrd_index_ranges, rrd_summary

    rrd = tmp_path / "hits.rrd"
    rc, out, err = run(
        capsys,
        "query",
        real_fleet,
        "pedestrian_close or crossing_street",
        "--events",
        "--view",
        rrd,
        "--window",
        "1",
        "--layers",
        "image,pose,series",
    )
    assert rc == 0, err
    assert f"wrote {rrd} (1 hits on the 'hits' timeline)" in out
    assert "open #1: mimic view " in out and "day1/log_000.mcap --start " in out
    summary = rrd_summary(rrd)
    assert summary["/camera/image"]["timelines"] == {"hits"} and summary["/camera/image"]["rows"] >= 30
    assert summary["/text/hit"]["rows"] == 1 and summary["/world/path/odometry"]["static"] is False
    lo, hi = rrd_index_ranges(rrd)["hits"]
    assert lo == 0 and hi == pytest.approx(2e9, abs=0.1e9)
    # two queries' events from one log: two clips one after the other
    rc, out, err = run(
        capsys,
        "query",
        real_fleet,
        "frame in (30, 100)",
        "--events",
        "--view",
        rrd,
        "--window",
        "0.5",
        "--layers",
        "image",
        "--json",
    )
    assert rc == 0, err
    clips = json.loads(out)["clips"]
    assert len(clips) == 2 and clips[1]["start_s"] == pytest.approx(clips[0]["end_s"] + 1.0)


def test_view_without_the_logs_is_one_line(capsys, fleet, tmp_path):
    rc, out, err = run(capsys, "query", fleet, "waiting", "--events", "--view", tmp_path / "x.rrd")
    assert rc == 1
    assert "3 log(s) of the hits not found" in err and "--logs DIR" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.rrd").exists()


def test_view_finds_a_moved_tree_with_logs(capsys, real_fleet, tmp_path):
    import shutil

    moved = tmp_path / "moved"
    shutil.copytree(real_fleet.parent / "logs", moved / "data")
    rc, out, err = run(
        capsys,
        "query",
        real_fleet,
        "crossing_street",
        "--events",
        "--view",
        tmp_path / "m.rrd",
        "--logs",
        moved,
        "--layers",
        "image",
        "--window",
        "0.5",
    )
    assert rc == 0, err
    assert str(moved / "data" / "day1" / "log_000.mcap") in out


@pytest.fixture(scope="module")
def cl_fleet(tmp_path_factory):
    """Three real closed-loop drives (goal-line, 64x36; one hits a person), saved and indexed."""
    return fleethelpers.closed_loop_fleet(tmp_path_factory.mktemp("qcl"))


def test_closed_loop_failures_per_tag(capsys, cl_fleet, tmp_path):
    fleet, _logs, results = cl_fleet
    rc, out, err = run(capsys, "query", fleet, "true", "--closed-loop")
    assert rc == 0 and err == "", err
    assert "closed-loop failures per tag over the hits of 'true' (3 drives)" in out
    everything = next(ln for ln in out.splitlines() if "(all)" in ln)
    cells = [c.strip() for c in everything.split("│")]
    assert cells[2:7] == ["3", "1", "33%", "1", "33%"] and "collision_person 1" in everything
    assert "up to 3 s after it" in " ".join(out.split())
    out_file = tmp_path / "cl.parquet"
    rc, out, err = run(capsys, "query", fleet, "true", "--closed-loop", "--json", "--at-window", "1", "--out", out_file)
    assert rc == 0 and err == "", err
    doc = json.loads(out)
    assert doc["kind"] == "closed_loop" and doc["window_s"] == 1.0
    assert doc["rows"][-1]["tag"] == "(all)" and doc["rows"][-1]["failed"] == 1
    by_log = {d["log"]: d for d in doc["drives"]}
    assert {k: v["outcome"] for k, v in by_log.items()} == {k: r.outcome for k, r in results.items()}
    assert by_log["route_003.mcap"]["kind"] == "collision_person"
    assert pl.read_parquet(out_file).height == len(doc["rows"])


def test_closed_loop_over_ordinary_logs_is_one_line(capsys, fleet):
    rc, out, err = run(capsys, "query", fleet, "true", "--closed-loop")
    assert rc == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {fleet}: no closed-loop drive in the index"), err


def test_closed_loop_with_events_is_a_usage_error(capsys, cl_fleet):
    rc, _out, err = run(capsys, "query", cl_fleet[0], "true", "--closed-loop", "--events")
    assert rc == 2 and "not with --events" in err
