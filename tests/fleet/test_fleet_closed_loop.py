"""Closed-loop drives in a fleet index: depth and semantics in the saved drives, their outcomes in the index,
and failures per tag (mimic_core.fleet.closed_loop) against a brute-force count over the index's frames.

Three real goal-line drives at 64x36 (fleethelpers.closed_loop_fleet): a couple of seconds in all.
"""

from __future__ import annotations

import json

import fleethelpers
import polars as pl
import pytest

from mimic_core.fleet.closed_loop import AT_WINDOW_S, FAILURE_KINDS, failure_kind, failures_by_tag
from mimic_core.fleet.query import ALL_ROW, QueryError, query_events, tag_names
from mimic_core.fleet.store import read_manifest, scan_index
from mimic_core.io import open_log


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    return fleethelpers.closed_loop_fleet(tmp_path_factory.mktemp("cl"))


def test_drives_as_set_up(drives):
    _fleet, _logs, results = drives
    assert results["route_001.mcap"].outcome == "reached"
    assert results["route_003.mcap"].outcome == "collision" and results["route_003.mcap"].detail == "person"


def test_saved_drives_have_depth_and_semantics_at_the_frame_rate(drives):
    _fleet, logs, results = drives
    with open_log(logs / "route_001.mcap") as log:
        assert log.metadata["mimic.closed_loop"]["depth_kind"] == "camera_z_m"
        d, s = log.frames.depth(0), log.frames.semantic(0)
        assert d.shape[:2] == (36, 64) and s.shape[:2] == (36, 64)
        assert float(d.max()) > 1.0  # metres, not millimetres
        assert len(log.frames) == results["route_001.mcap"].steps
        n_depth = sum(1 for _ in log.file.iter_messages([log.role_channel("depth").id]))
        assert n_depth == len(log.frames)
    with open_log(logs / "route_000.mcap") as log:  # saved without them, as before
        assert log.role_channel("depth") is None and log.role_channel("semantic") is None


def test_index_measures_the_scene_of_a_drive_and_keeps_its_outcome(drives):
    fleet, _logs, results = drives
    frames = scan_index(fleet).collect()
    scene = dict(frames.group_by("log").agg(pl.col("scene").all()).iter_rows())
    assert scene == {"route_000.mcap": False, "route_001.mcap": True, "route_003.mcap": True}
    old = frames.filter(pl.col("log") == "route_000.mcap")
    assert old["person_ahead_m"].null_count() == old.height  # indexable, its scene columns null
    # route 1's crossing pedestrian: seen crossing ahead
    r1 = frames.filter(pl.col("log") == "route_001.mcap")
    assert r1["pedestrian_crossing_ahead"].any() and r1["person_ahead_m"].min() < 3.0
    assert r1["free_width_m"].drop_nulls().mean() > 1.0
    logs = read_manifest(fleet)["logs"]
    for key, res in results.items():
        e = logs[key]["closed_loop"]
        assert e["outcome"] == res.outcome and e["kind"] == failure_kind(res.outcome, res.detail)
        assert e["end_ns"] == e["start_ns"] + round(res.time_s * 1e9) + 1
        assert e["policy"] == "goal-line"


def _brute(fleet, results, window_s):
    """Per tag, from the index's frames, the tag's events (query_events) and each drive's RouteResult."""
    frames = scan_index(fleet).collect()
    tags = tag_names(frames.schema)
    logs = read_manifest(fleet)["logs"]
    out = {}
    for tag in [*tags, ALL_ROW]:
        met = sorted(frames.filter(pl.col(tag)).get_column("log").unique()) if tag != ALL_ROW else sorted(results)
        failed = [k for k in met if results[k].outcome != "reached"]
        if tag == ALL_ROW:
            at = failed
        else:
            ev = query_events(fleet, tag, merge_gap_s=0.0)
            at = []
            for k in failed:
                end = logs[k]["closed_loop"]["end_ns"]
                mine = ev.filter(pl.col("log") == k)
                if ((mine["start_ns"] <= end) & (end <= mine["end_ns"] + int(window_s * 1e9))).any():
                    at.append(k)
        kinds = {c: sum(failure_kind(results[k].outcome, results[k].detail) == c for k in at) for c in FAILURE_KINDS}
        out[tag] = {"drives": len(met), "failed": len(failed), "failed_at": len(at), **kinds}
    return out


@pytest.mark.parametrize("window_s", [AT_WINDOW_S, 0.5])
def test_failures_by_tag_equal_a_brute_force_count(drives, window_s):
    fleet, _logs, results = drives
    table, per_drive, info = failures_by_tag(fleet, window_s=window_s)
    want = _brute(fleet, results, window_s)
    assert table["tag"].to_list()[-1] == ALL_ROW and set(table["tag"]) == set(want)
    for r in table.iter_rows(named=True):
        w = want[r["tag"]]
        got = {k: r[k] for k in ("drives", "failed", "failed_at")} | {k: r[f"at_{k}"] for k in FAILURE_KINDS}
        assert got == w, r["tag"]
        assert r["failure_rate"] == (pytest.approx(w["failed"] / w["drives"]) if w["drives"] else None)
    rates = [r for r in table["failure_rate"].to_list()[:-1] if r is not None]
    assert rates == sorted(rates, reverse=True)
    assert info["drives"] == 3 and info["logs_not_drives"] == []
    # the collision is a failure at the pedestrian it hit
    hit = per_drive.filter(pl.col("log") == "route_003.mcap").row(0, named=True)
    assert hit["kind"] == "collision_person" and "pedestrian_close" in hit["tags_at"]


def test_a_reached_drive_is_never_a_failure(drives):
    fleet, _logs, _results = drives
    table, per_drive, _info = failures_by_tag(fleet)
    reached = per_drive.filter(pl.col("outcome") == "reached")
    assert reached.height == 2
    for r in reached.iter_rows(named=True):
        assert not r["failed"] and r["kind"] is None and r["tags_at"] == []
    # every tag route 1 (reached) met counts it among its drives, never among its failures
    met = reached.filter(pl.col("log") == "route_001.mcap")["tags"][0].to_list()
    assert "turn_right_at_corner" in met or "turn_left_at_corner" in met
    for r in table.filter(pl.col("tag").is_in(met)).iter_rows(named=True):
        assert r["failed"] <= r["drives"] - 1 and r["failure_rate"] < 1.0


def test_a_query_limits_the_frames_that_count(drives):
    fleet, _logs, results = drives
    table, per_drive, _ = failures_by_tag(fleet, query="person_ahead_m < 2")
    frames = scan_index(fleet).collect().filter(pl.col("person_ahead_m") < 2)
    close = frames.filter(pl.col("pedestrian_close"))["log"].unique().sort().to_list()
    row = table.filter(pl.col("tag") == "pedestrian_close").row(0, named=True)
    assert row["drives"] == len(close)
    assert row["failed"] == sum(results[k].outcome != "reached" for k in close)
    everything = table.filter(pl.col("tag") == ALL_ROW).row(0, named=True)
    assert everything["drives"] == frames["log"].n_unique()  # route 0 (no scene) has no person ahead
    assert not per_drive.filter(pl.col("log") == "route_000.mcap")["in_query"].any()


def test_an_index_without_drives_is_one_line(tmp_path):
    fleet = fleethelpers.small_fleet(tmp_path / "fleet")
    with pytest.raises(QueryError, match="no closed-loop drive in the index") as e:
        failures_by_tag(fleet)
    assert "\n" not in str(e.value)


def test_an_older_index_entry_gets_its_outcome_without_measuring_again(drives, tmp_path):
    from mimic_core.fleet.index import build_index

    fleet, logs, _results = drives
    import shutil

    copy = tmp_path / "fleet"
    shutil.copytree(fleet, copy)
    doc = json.loads((copy / "index.json").read_text())
    for e in doc["logs"].values():
        e.pop("closed_loop")
    (copy / "index.json").write_text(json.dumps(doc))
    res = build_index(logs, copy)
    assert sorted(res.skipped) == sorted(doc["logs"]) and not res.indexed
    assert read_manifest(copy)["logs"] == read_manifest(fleet)["logs"]


def test_a_drive_saved_before_end_ns_was_in_its_metadata(tmp_path):
    from mimic_core.eval.closed_loop import make_policy, make_route, run_route
    from mimic_core.eval.closed_loop.logs import RouteLog
    from mimic_core.eval.closed_loop.runner import RobotCamera
    from mimic_core.fleet.closed_loop import drive_outcome

    class OlderLog(RouteLog):  # the metadata as saved before: no end_ns, no depth and semantics
        def finish(self, result, t_end_ns):
            w = self._writer()
            add = w.add_metadata
            w.add_metadata = lambda name, d: add(name, {k: v for k, v in d.items() if k != "end_ns"})
            super().finish(result, t_end_ns)

    route = make_route(0, 7, "short")
    path = tmp_path / "old.mcap"
    res = run_route(make_policy("goal-line"), route, camera=RobotCamera((64, 36)), log=OlderLog(path, False))
    with open_log(path) as log:
        assert "end_ns" not in log.metadata["mimic.closed_loop.outcome"]
        d = drive_outcome(log)
    assert d is not None and d["outcome"] == res.outcome and d["kind"] == failure_kind(res.outcome, res.detail)
    assert d["end_ns"] == int(route.scene.t0_ns) + round(res.time_s * 1e9) + 1
