"""The fleet report's tables: hours and km per tag and lighting, co-occurrence, histograms, abnormal segments."""

from __future__ import annotations

import polars as pl
import pytest
from fleethelpers import KEYS, small_fleet

from mimic_core.fleet.store import scan_index
from mimic_core.fleet.summary import (
    abnormal_segments,
    amounts_by_tag,
    cooccurrence,
    fleet_totals,
    histogram,
    lighting_expr,
)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    return scan_index(small_fleet(tmp_path_factory.mktemp("s") / "fleet"))


def test_lighting_from_the_night_tag_and_brightness():
    df = pl.DataFrame({"night": [True, False, False, None], "brightness": [0.6, 0.2, 0.6, None]})
    assert df.select(lighting_expr(df.schema))["lighting"].to_list() == ["night", "dusk", "day", "unknown"]
    df = df.drop("night")
    assert df.select(lighting_expr(df.schema))["lighting"].to_list() == ["day", "dusk", "day", "unknown"]
    df = pl.DataFrame({"brightness": [0.1]})
    assert df.select(lighting_expr(df.schema))["lighting"].to_list() == ["night"]
    df = pl.DataFrame(
        {"night": [False, False, False], "brightness": [0.1, 0.1, 0.1], "sky_brightness": [0.5, 0.7, None]}
    )
    assert df.select(lighting_expr(df.schema))["lighting"].to_list() == ["dusk", "day", "unknown"]


def test_amounts_per_tag_and_lighting(frames):
    a = amounts_by_tag(frames)
    got = {(r["tag"], r["lighting"]): r for r in a.iter_rows(named=True)}
    assert got[("(all)", "day")]["hours"] == pytest.approx(2 * 60 / 3600)
    assert got[("(all)", "night")]["hours"] == pytest.approx(60 / 3600)
    assert got[("waiting", "day")]["hours"] == pytest.approx(2 * 5 / 3600)
    assert got[("waiting", "day")]["km"] == pytest.approx(2 * 0.12 / 1000)  # standing still but its last frame
    assert ("night", "day") not in got
    totals = fleet_totals(frames)
    assert totals["logs"] == 3 and totals["frames"] == 1800 and totals["hours"] == pytest.approx(0.05)


def test_cooccurrence_is_symmetric_hours_of_both(frames):
    tags, m = cooccurrence(frames)
    i, j, n = tags.index("crossing_street"), tags.index("pedestrian_close"), tags.index("night")
    assert m[i][j] == m[j][i] == pytest.approx(3 * 1.1 / 3600)  # frames 120-130 of each log
    assert m[i][i] == pytest.approx(3 * 5 / 3600) and m[i][n] == pytest.approx(5 / 3600)


def test_histogram_counts_hours_per_bin(frames):
    h = histogram(frames, "speed", bins=10, clip=(0.0, 2.0))
    assert h.height == 10 and h["hours"].sum() == pytest.approx(0.05)
    assert h.filter(pl.col("left") == 0.0)["hours"][0] == pytest.approx(3 * 5 / 3600)  # waiting: 0 m/s


def test_abnormal_segments_per_kind(frames):
    ab = abnormal_segments(frames)
    assert ab.height == 3 and set(ab["name"]) == {"spin"} and set(ab["log"]) == set(KEYS)
    assert ab["duration_s"].to_list() == pytest.approx([1.9] * 3)
    none = abnormal_segments(frames.with_columns(pl.lit(None, pl.Boolean).alias("abnormal")))
    assert none.is_empty()
