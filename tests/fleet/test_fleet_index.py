"""build_index: keys of a nested fleet, the schema, skipping unchanged logs, failures, damage, catalogs, removal."""

from __future__ import annotations

import shutil
import warnings

import polars as pl
import pytest

from mimic_core.fleet.index import build_index
from mimic_core.fleet.schema import FRAME_COLUMNS, FRAME_SCHEMA
from mimic_core.fleet.store import part_path, read_manifest, scan_index
from mimic_core.fleet.tags import TAG_NAMES

KEYS = ["robot1/day1/log_000.mcap", "robot2/day1/log_000.mcap"]
SCENE = [
    "person_ahead_m",
    "person_bearing_deg",
    "person_in_corridor",
    "person_cross_mps",
    "people_within_5m",
    "crosswalk_under",
    "crosswalk_ahead_m",
    "curb_ahead_m",
    "obstacle_ahead_m",
    "free_width_m",
]


def _build(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_index(*args, **kw)


def test_same_named_logs_of_two_robots_keep_apart(fleet_index):
    doc = read_manifest(fleet_index)
    assert sorted(doc["logs"]) == KEYS
    for k in KEYS:
        assert part_path(fleet_index, k).is_file()
        assert "%2F" in part_path(fleet_index, k).parent.name  # one folder per key, slashes quoted
        assert doc["logs"][k]["rows"] == 800 and doc["logs"][k]["error"] is None  # 40 s at 20 Hz
    df = scan_index(fleet_index).collect()
    assert sorted(df["log"].unique().to_list()) == KEYS
    assert df.group_by("log").agg(pl.col("log_hash").n_unique())["log_hash"].to_list() == [1, 1]


def test_the_frames_table_keeps_the_schema_and_has_a_boolean_per_tag(fleet_index):
    schema = scan_index(fleet_index).collect_schema()
    assert list(schema)[: len(FRAME_COLUMNS)] == list(FRAME_COLUMNS)
    assert all(schema[c] == FRAME_SCHEMA[c] for c in FRAME_COLUMNS)
    assert [c for c in schema if c not in FRAME_COLUMNS] == list(TAG_NAMES)
    assert all(schema[t] == pl.Boolean for t in TAG_NAMES)
    df = scan_index(fleet_index).collect()
    assert df["scene"].all() and df["behavior"].is_null().all()  # no catalog given
    assert df.filter(pl.col("night")).select(pl.col("log").unique()).to_series().to_list() == [KEYS[1]]
    # a SQL-like WHERE over the tag columns reads them directly
    assert df.filter(pl.col("crossing_street") & pl.col("night")).height <= df.filter(pl.col("night")).height


def test_rebuild_skips_unchanged_redoes_changed_and_lists_a_failing_log(fleet_root, fleet_index, tmp_path):
    fleet = tmp_path / "fleet"
    shutil.copytree(fleet_root / "fleet", fleet)
    out = tmp_path / "idx"
    shutil.copytree(fleet_index, out)
    for k in KEYS:  # the copied index knows these logs by key and hash: nothing to redo
        e = read_manifest(out)["logs"][k]
        assert e["root"] != str(fleet)
    res = _build([fleet], out)
    assert res.skipped == KEYS and not res.indexed
    shutil.copy(fleet_root / "nodepth" / "log_000.mcap", fleet / KEYS[1])  # robot2's log changed
    (fleet / "robot3").mkdir()
    (fleet / "robot3" / "bad.mcap").write_text("not an mcap file")
    res = _build([fleet], out)
    assert res.skipped == [KEYS[0]] and res.indexed == [KEYS[1]]
    assert [k for k, _ in res.failed] == ["robot3/bad.mcap"] and "not an MCAP file" in res.failed[0][1]
    doc = read_manifest(out)
    assert doc["logs"]["robot3/bad.mcap"]["error"] and not doc["logs"]["robot3/bad.mcap"]["rows"]
    assert doc["logs"][KEYS[1]]["rows"] == 160  # the 8 s log now
    assert not part_path(out, "robot3/bad.mcap").exists()
    assert scan_index(out).select(pl.len()).collect().item() == 960


def test_a_log_without_depth_has_null_scene_columns(fleet_root, tmp_path):
    res = _build([fleet_root / "nodepth"], tmp_path / "idx")
    assert res.indexed == ["log_000.mcap"]
    df = scan_index(tmp_path / "idx").collect()
    assert df.height == 160 and not df["scene"].any()
    assert all(df[c].is_null().all() for c in SCENE)
    assert df["speed"].null_count() == 0 and df["brightness"].null_count() == 0


def test_a_damaged_log_is_indexed_with_its_warnings(fleet_root, tmp_path):
    src = fleet_root / "fleet" / KEYS[0]
    bad = tmp_path / "logs" / "cut.mcap"
    bad.parent.mkdir()
    bad.write_bytes(src.read_bytes()[: int(src.stat().st_size * 0.6)])
    res = _build([bad.parent], tmp_path / "idx")
    assert res.indexed == ["cut.mcap"] and res.warnings["cut.mcap"]
    df = scan_index(tmp_path / "idx").collect()
    assert 0 < df.height < 800 and df["log_warnings"][0].len() > 0
    assert read_manifest(tmp_path / "idx")["logs"]["cut.mcap"]["warnings"] == res.warnings["cut.mcap"]


def test_a_bare_named_catalog_joins_by_hash_and_a_changed_catalog_rejoins(fleet_root, fleet_index, tmp_path):
    from mimic_core.curation import curate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cat = curate([fleet_root / "fleet" / "robot1" / "day1"], tmp_path / "catalog.parquet").catalog
    assert pl.read_parquet(cat)["log"].unique().to_list() == ["log_000.mcap"]  # bare name, both robots' too
    out = tmp_path / "idx"
    shutil.copytree(fleet_index, out)
    res = _build([fleet_root / "fleet"], out, catalogs=[cat])
    assert res.rejoined == KEYS and not res.indexed  # only the catalog changed: not measured again
    df = scan_index(out).collect()
    one, two = (df.filter(pl.col("log") == k) for k in KEYS)
    assert one["behavior"].null_count() == 0 and one["abnormal"].null_count() == 0
    assert two["behavior"].is_null().all()  # robot2's log_000.mcap is another log (another hash)
    assert _build([fleet_root / "fleet"], out, catalogs=[cat]).skipped == KEYS


def test_logs_no_longer_given_are_dropped(fleet_root, fleet_index, tmp_path):
    out = tmp_path / "idx"
    shutil.copytree(fleet_index, out)
    res = _build([fleet_root / "fleet" / "robot1"], out)
    assert res.indexed == ["day1/log_000.mcap"] and res.removed == KEYS
    assert sorted(read_manifest(out)["logs"]) == ["day1/log_000.mcap"]
    assert not any(part_path(out, k).exists() for k in KEYS)


def test_bad_input_is_an_error_naming_it(tmp_path):
    from mimic_core.errors import LogError

    with pytest.raises(LogError, match="missing"):
        build_index([tmp_path / "missing"], tmp_path / "idx")
    (tmp_path / "a.mcap").write_text("x")
    with pytest.raises(LogError, match="no such catalog"):
        build_index([tmp_path / "a.mcap"], tmp_path / "idx", catalogs=[tmp_path / "nope.parquet"])
