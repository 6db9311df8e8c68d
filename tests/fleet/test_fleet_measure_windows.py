"""The index's measurements with the trajectory read a window at a time are those of the whole trajectory."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest

from mimic_core.fleet.events import events, mark_events
from mimic_core.fleet.measure import MeasureConfig, measure_log
from mimic_core.io import open_log
from mimic_core.sim.driver import QuirkConfig
from mimic_core.sim.simulate import simulate_logs


def _measure(path, window_s):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(path) as log:
            return measure_log(log, MeasureConfig(scene_hz=2.0), window_s=window_s)


def _assert_same(a: pl.DataFrame, b: pl.DataFrame) -> None:
    assert a.columns == b.columns and a.height == b.height
    for c in a.columns:
        if a[c].dtype == pl.Float64:
            x, y = a[c].to_numpy(), b[c].to_numpy()
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=c)
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, equal_nan=True, err_msg=c)
        else:
            assert a[c].equals(b[c]), c


@pytest.fixture(scope="module")
def spinning_log(tmp_path_factory):
    """30 s with spins in place, reversing and heading flips often (the held heading, the signed arc)."""
    out = tmp_path_factory.mktemp("measure_windows")
    quirks = QuirkConfig(spin_rate_per_min=6.0, reverse_rate_per_min=4.0, heading_flip_rate_per_min=8.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (res,) = simulate_logs(out, 1, 30.0, seed=21, size=(48, 27), quirks=quirks)
    return res.path


def test_windowed_measurements_match_the_whole_trajectorys(fleet_root, spinning_log):
    day = fleet_root / "fleet" / "robot1" / "day1" / "log_000.mcap"
    for path, window_s in ((day, 6.0), (spinning_log, 4.0)):
        whole = _measure(path, 1e9)  # one window
        _assert_same(_measure(path, window_s), whole)
        assert whole["dist_m"].max() > 10.0  # it drove: the running distance was continued across windows


def test_marking_one_logs_events_by_search_is_the_join(fleet_index):
    frames = pl.read_parquet(next((fleet_index / "frames").rglob("*.parquet")))
    frames = frames.select("log", "t_ns", "frame", "speed")
    ev = events(frames, pl.col("speed") > 0.8, merge_gap_s=0.5, min_duration_s=1.0)
    assert ev.height >= 2
    fast = mark_events(frames, ev, "fast")  # one log in time order: binary search
    other = frames.with_columns(pl.lit("zz_other").alias("log"))
    joined = mark_events(pl.concat([frames, other]), ev, "fast")  # two logs: the join
    assert fast["fast"].equals(joined["fast"][: frames.height])
    assert not joined["fast"][frames.height :].any()  # the other log has no events
    assert 0 < fast["fast"].sum() < frames.height


def test_one_logs_tags_marked_in_numpy_are_the_event_tables(fleet_index):
    from mimic_core.fleet.tags import TAGS, mark_tags

    part = pl.read_parquet(next((fleet_index / "frames").rglob("*.parquet"))).drop(t.name for t in TAGS)
    fast = mark_tags(part)  # one log in time order
    both = mark_tags(pl.concat([part, part.with_columns(pl.lit("zz_other").alias("log"))]))  # through events()
    marked = 0
    for t in TAGS:
        assert fast[t.name].equals(both[t.name][: part.height]), t.name
        marked += int(fast[t.name].sum())
    assert marked > 100
