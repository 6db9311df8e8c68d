"""The index's motion columns: read a trajectory window at a time they are those of the whole trajectory, a
heading that turns while the robot stands is no corner, and one log's tags are marked as events() marks them."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest

from mimic_core.fleet.events import events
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


def test_turning_on_the_spot_is_no_heading_change(spinning_log):
    """The spin quirk turns the recorded heading while the robot stands: the 4 s heading change (what the turn
    tags read) leaves that out and follows the true heading's, which the recorded heading does not."""
    from mimic_core.io.truth import read_truth

    df = _measure(spinning_log, 1e9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(spinning_log) as log:
            truth = read_truth(log)
            recorded = log.trajectory
    spin = truth.filter(pl.col("abnormal_kind") == "spin_in_place")["t_ns"].to_numpy()
    assert len(spin) >= 10
    t = df["t_ns"].to_numpy()
    near = (t >= spin.min() - 3e9) & (t <= spin.max() + 3e9)  # frames whose 4 s window holds the spin

    def change(tt, yaw):
        return np.degrees(np.interp(t[near] + 2e9, tt, yaw) - np.interp(t[near] - 2e9, tt, yaw))

    true = change(truth["t_ns"].to_numpy(), np.unwrap(truth["yaw"].to_numpy()))
    naive = change(recorded.t_ns, recorded.yaw)
    measured = df["heading_change_deg"].to_numpy()[near]
    assert np.abs(naive - true).max() > 15.0  # the recorded heading's spin
    assert np.abs(measured - true).max() < 5.0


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


def test_one_logs_tag_summary_counts_the_events_events_finds(fleet_index):
    from mimic_core.fleet.index import _tag_summary
    from mimic_core.fleet.tags import TAGS

    part = pl.read_parquet(next((fleet_index / "frames").rglob("*.parquet")))
    summary = _tag_summary(part)
    found = 0
    for t in TAGS:
        ev = events(part, pl.col(t.name), merge_gap_s=t.merge_gap_s)
        assert summary[t.name][0] == ev.height, t.name
        assert summary[t.name][1] == pytest.approx(float(ev["duration_s"].sum()) if ev.height else 0.0, abs=1e-9)
        found += ev.height
    assert found >= 3


def test_frames_before_and_after_the_states_take_the_nearest_pose_in_windows_too(tmp_path):
    """Camera frames from 0 s to 30 s, odometry only from 2 s to 28 s: the frames outside take the first or
    last pose's values, read in 5 s windows as read whole."""
    import cv2

    from mimic_core.geometry import coco_front_camera
    from mimic_core.io.synthetic import T0_NS
    from mimic_core.io.writer import LogWriter

    jpeg = cv2.imencode(".jpg", np.full((18, 32, 3), 128, np.uint8))[1].tobytes()
    path = tmp_path / "edges.mcap"
    with LogWriter(path) as wr:
        wr.write_calibration(T0_NS, coco_front_camera(32, 18))
        for k in range(600):  # 20 Hz
            t = T0_NS + k * 50_000_000
            wr.write_image(t, jpeg)
            if 40 <= k < 560:
                s = (k - 40) * 0.05
                wr.write_odometry(t, s, 0.1 * s, 0.1, 1.0, 0.0)
    whole, windowed = _measure(path, 1e9), _measure(path, 5.0)
    _assert_same(windowed, whole)
    assert np.isfinite(whole["x"].to_numpy()).all()  # clamped to the first and last pose, not missing
