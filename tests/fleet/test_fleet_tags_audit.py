"""The tag table, tag columns with min duration and gap merge, and the audit against simulator truth."""

from __future__ import annotations

import polars as pl

from mimic_core.fleet.audit import audit_index
from mimic_core.fleet.tags import TAG_NAMES, TAGS, mark_tags, tag_by_name

REQUIRED = {
    "turn_left_at_corner",
    "turn_right_at_corner",
    "crossing_street",
    "pedestrian_crossing_ahead",
    "pedestrian_close",
    "passing_obstacle",
    "narrow_passage",
    "curb_ramp",
    "waiting",
    "reversing",
    "spin_in_place",
    "gps_jump",
    "night",
}


def test_the_table_has_the_required_tags_each_with_a_rule_in_words():
    assert len(TAGS) >= 13 and set(TAG_NAMES) >= REQUIRED and len(set(TAG_NAMES)) == len(TAGS)
    for t in TAGS:
        assert t.rule and t.meaning and t.min_duration_s >= 0 and t.merge_gap_s >= 0
        assert isinstance(t.where, pl.Expr)


def test_tag_columns_apply_min_duration_and_merge_gaps():
    # 20 Hz: reversing for 0.3 s (too short), then 0.6 s, a 0.3 s gap, 0.6 s (one event)
    speed = [0.5] * 10 + [-0.5] * 6 + [0.5] * 10 + [-0.5] * 12 + [0.5] * 6 + [-0.5] * 12 + [0.5] * 10
    n = len(speed)
    df = pl.DataFrame(
        {"log": ["a"] * n, "t_ns": [i * 50_000_000 for i in range(n)], "frame": list(range(n)), "speed": speed}
    )
    for c in (
        "heading_change_deg",
        "yaw_rate",
        "turn_rate",
        "person_ahead_m",
        "person_bearing_deg",
        "person_cross_mps",
    ):
        df = df.with_columns(pl.lit(0.0).alias(c))
    for c in ("obstacle_ahead_m", "free_width_m", "curb_ahead_m", "gps_jump_m", "accel", "sky_brightness"):
        df = df.with_columns(pl.lit(None, pl.Float64).alias(c))
    df = df.with_columns(pl.lit(False).alias("crosswalk_under"), pl.lit(0, pl.Int32).alias("people_within_5m"))
    out = mark_tags(df)
    assert all(out[t].dtype == pl.Boolean for t in TAG_NAMES)
    rev = out["reversing"].to_list()
    assert not any(rev[:26]) and all(rev[26:56]) and not any(rev[56:])
    assert tag_by_name("reversing").min_duration_s == 0.5


def test_audit_reaches_090_on_every_checkable_tag_the_fleet_shows(fleet_index):
    a = audit_index(fleet_index, misses=True)
    assert a["logs"] == 2 and a["frames"] == 1600
    checked = {t.name for t in TAGS if t.sim_checkable}
    assert set(a["tags"]) == checked
    low = {
        k: (r["precision"], r["recall"])
        for k, r in a["tags"].items()
        if (r["precision"] is not None and r["precision"] < 0.9) or (r["recall"] is not None and r["recall"] < 0.9)
    }
    assert low == {}, low
    for r in a["tags"].values():  # the diagnostic lists: every missed or false event with what was seen
        assert len(r["missed"]) == r["truth"] - r["truth_found"] and len(r["false"]) == r["found"] - r["found_true"]
        assert all({"log", "start_s", "end_s", "seen", "truth"} <= set(m) for m in r["missed"] + r["false"])
        assert r["split"] is None or r["split"] >= 1.0
    seen = [k for k, r in a["tags"].items() if r["truth"]]
    assert "night" in seen and len(seen) >= 6, a["tags"]
