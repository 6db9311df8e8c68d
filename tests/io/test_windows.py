"""Reading a log's trajectory a window at a time agrees with reading it whole."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mimic_core.errors import Issue
from mimic_core.geometry import wrap_angle
from mimic_core.io import open_log
from mimic_core.io.mcap_file import McapFile
from mimic_core.io.synthetic import ORIGIN, T0_NS, write_state_log
from mimic_core.io.windows import TrajectoryWindows, merge_window_issues
from mimic_core.io.writer import LogWriter
from mimic_core.memory import release_freed_memory

HZ = 20

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")  # the gap log's time gap


def _states(seconds: float, gap: tuple[float, float] | None = None):
    """A figure-of-eight drive at 1 m/s (it turns through many full circles: the heading unwraps far)."""
    t_s = np.arange(0.0, seconds, 1.0 / HZ)
    if gap is not None:
        t_s = t_s[(t_s < gap[0]) | (t_s >= gap[1])]
    w = 0.6 * np.sign(np.sin(2 * np.pi * t_s / 40.0) + 1e-9)
    yaw = np.concatenate([[0.0], np.cumsum(w[:-1] * np.diff(t_s))])
    x = np.concatenate([[0.0], np.cumsum(np.cos(yaw[:-1]) * np.diff(t_s))])
    y = np.concatenate([[0.0], np.cumsum(np.sin(yaw[:-1]) * np.diff(t_s))])
    t = T0_NS + np.round(t_s * 1e9).astype(np.int64)
    return t, x, y, yaw, np.ones(len(t)), w


@pytest.fixture(scope="module")
def gap_log(tmp_path_factory):
    """120 s of driving with a 3 s hole in every stream at 50 s, and GPS at 5 Hz."""
    t, x, y, yaw, v, w = _states(120.0, gap=(50.0, 53.0))
    path = tmp_path_factory.mktemp("windows") / "gap.mcap"
    gi = np.arange(0, len(t), 4)
    write_state_log(path, t, x, y, yaw, v, w, gps_t_ns=t[gi], gps_en=np.stack([x[gi], y[gi]], 1))
    return path


def _whole_and_windows(path, window_s, margin_s):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole = open_log(path)
        windowed = open_log(path)
    return whole, windowed, TrajectoryWindows(windowed, window_s, margin_s)


def test_the_outline_is_the_whole_trajectory(gap_log):
    whole, windowed, windows = _whole_and_windows(gap_log, 20.0, 5.0)
    with whole, windowed:
        traj, outline = whole.trajectory, windows.outline
        assert not windows.single and len(windows.cores) == 6
        np.testing.assert_array_equal(outline.t_ns, traj.t_ns)
        np.testing.assert_array_equal(outline.segment, traj.segment)
        assert outline.gaps == traj.gaps and len(traj.gaps) == 1
        assert outline.distance_m == pytest.approx(traj.distance_m(), rel=1e-12)
        assert outline.duration_s == pytest.approx((traj.t_ns[-1] - traj.t_ns[0]) / 1e9)
        assert outline.enu_origin == pytest.approx(ORIGIN)
        # the gap is reported once, as reading the whole trajectory does
        assert [i.kind for i in windowed.issues] == [i.kind for i in whole.issues] == ["time_gap"]
        assert windowed.issues[0].message == whole.issues[0].message


def test_windows_tile_the_log_and_each_matches_the_whole_trajectory_there(gap_log):
    whole, windowed, windows = _whole_and_windows(gap_log, 20.0, 5.0)
    with whole, windowed:
        traj = whole.trajectory
        seen = np.zeros(len(traj), int)
        last_end = None
        every = list(windows)
        assert every[0].start_ns is None and every[-1].end_ns is None  # open-ended: before and after the states
        assert every[0].holds(np.array([0], np.int64)).all() and every[-1].holds(np.array([2**62], np.int64)).all()
        for (a, b), win in zip(windows.cores, every):
            assert a is not None and b is not None
            assert last_end is None or a == last_end
            last_end = b
            seen += win.holds(traj.t_ns)
            part = win.trajectory
            lo, hi = a - windows.margin_ns, b + windows.margin_ns
            inside = (traj.t_ns >= lo) & (traj.t_ns < hi)
            np.testing.assert_array_equal(part.t_ns, traj.t_ns[inside])
            np.testing.assert_array_equal(part.segment, traj.segment[inside])  # the whole log's numbers
            for c in ("x", "y", "v", "w"):
                np.testing.assert_allclose(getattr(part, c), getattr(traj, c)[inside], atol=1e-9, err_msg=c)
            # GPS is interpolated between fixes: past a window's last fix (in its margin) there is none
            held = win.holds(part.t_ns)
            for c in ("gps_e", "gps_n"):
                np.testing.assert_allclose(getattr(part, c)[held], getattr(traj, c)[inside][held], atol=1e-9)
            # a window's heading is unwrapped from its own start: the same angle, whole turns apart
            np.testing.assert_allclose(wrap_angle(part.yaw - traj.yaw[inside]), 0.0, atol=1e-9)
            assert part.gaps == [g for g in traj.gaps if g[0] >= part.t_ns[0] and g[1] <= part.t_ns[-1]]
        assert (seen == 1).all()  # every pose in exactly one window
        assert whole.issues[0].message == windowed.issues[0].message and len(windowed.issues) == 1


def test_a_log_shorter_than_a_window_is_read_once_whole(gap_log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = open_log(gap_log)
    with log:
        windows = TrajectoryWindows(log)  # 300 s windows: the 120 s log is one
        assert windows.single and windows.outline.t_ns is log.trajectory.t_ns
        (win,) = list(windows)
        assert win.start_ns is None and win.end_ns is None and win.trajectory is log.trajectory
        assert win.holds(np.array([0, 2**62], np.int64)).all()


def test_without_an_origin_in_the_metadata_every_window_uses_the_first_fix(tmp_path):
    t, x, y, yaw, v, w = _states(60.0)
    path = tmp_path / "no_origin.mcap"
    with LogWriter(path) as wr:  # no "world" metadata: the ENU origin is the first fix
        for k in range(len(t)):
            wr.write_odometry(int(t[k]), x[k], y[k], yaw[k], v[k], w[k])
            if k % 4 == 0:
                wr.write_gps(int(t[k]), 52.0 + 1e-6 * k, 13.0 + 2e-6 * k, 30.0, 1.0)
    whole, windowed, windows = _whole_and_windows(path, 15.0, 3.0)
    with whole, windowed:
        assert whole.enu_origin is None
        traj = whole.trajectory
        assert windows.outline.enu_origin == traj.enu_origin == pytest.approx((52.0, 13.0, 30.0))
        for win in windows:
            part = win.trajectory
            inside = np.isin(traj.t_ns, part.t_ns)
            np.testing.assert_allclose(part.fix_e, traj.fix_e[np.isin(traj.fix_t_ns, part.fix_t_ns)], atol=1e-6)
            held = win.holds(part.t_ns)
            np.testing.assert_allclose(part.gps_e[held], traj.gps_e[inside][held], atol=1e-6)


def test_window_issues_are_merged_per_kind():
    a = Issue("bad_values", "log: dropped 2 pose samples with NaN or infinite values")
    b = Issue("bad_values", "log: dropped 5 pose samples with NaN or infinite values")
    c = Issue("duplicate_time", "log: dropped 1 pose samples with duplicate timestamps")
    assert merge_window_issues([[a]], 300.0) == [a]
    merged = merge_window_issues([[a], [], [b, c], [b]], 300.0)
    assert [i.kind for i in merged] == ["bad_values", "duplicate_time"]
    assert merged[0].message == (
        "log: dropped 2 pose samples with NaN or infinite values (in the first 300 s window with it; the same in 2 more"
        " windows)"
    )
    assert merged[1] == c


def test_payload_spans_of_a_time_range_are_those_of_the_whole_in_it(gap_log):
    with McapFile(gap_log) as f:
        (odo,) = [c for c in f.channels.values() if c.topic == "/robot/odometry"]
        lo, hi = T0_NS + 10 * 10**9, T0_NS + 70 * 10**9

        def times(spans):
            return np.concatenate([t for _cid, _data, t, _s, _e, _left in spans])

        every = times(f.payload_spans([odo.id]))
        some = times(f.payload_spans([odo.id], lo, hi))
        np.testing.assert_array_equal(some, every[(every >= lo) & (every < hi)])
        assert len(some) == 57 * HZ  # 60 s less the 3 s hole


def test_a_closed_file_lets_go_of_its_index(gap_log):
    f = McapFile(gap_log)
    assert sum(len(ix.log_time) for ix in f.channel_indexes.values()) > 0
    f.close()
    assert f.channel_indexes == {}
    assert isinstance(release_freed_memory(), bool)
