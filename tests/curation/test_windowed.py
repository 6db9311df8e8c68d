"""Curating a log a trajectory window at a time gives the catalog that curating it whole gives."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from mimic_core.curation import curate_log
from mimic_core.io.synthetic import T0_NS, write_state_log

pytestmark = pytest.mark.filterwarnings("ignore")  # the logs' quirks are reported as LogWarnings


def assert_same_catalog(a: pl.DataFrame, b: pl.DataFrame) -> None:
    assert a.columns == b.columns and a.height == b.height
    for c in a.columns:
        if a[c].dtype == pl.Float64:
            np.testing.assert_allclose(a[c].to_numpy(), b[c].to_numpy(), rtol=0, atol=1e-9, err_msg=c)
        else:
            assert a[c].equals(b[c]), c


@pytest.mark.parametrize("window_s", [7.0, 13.0])
def test_windows_give_the_whole_logs_catalog_on_quirky_logs(quirky_logs, window_s):
    behaviours, kinds = set(), set()
    for path in sorted(quirky_logs.glob("*.mcap")):
        whole = curate_log(path)  # 45 s: one window
        windowed = curate_log(path, window_s=window_s)
        assert_same_catalog(windowed, whole)
        behaviours |= set(whole["behavior"].to_list())
        kinds |= set(whole["abnormal_kind"].drop_nulls().to_list())
    assert len(behaviours) >= 3 and len(kinds) >= 3, (behaviours, kinds)  # the quirks are there


def test_windows_keep_segments_and_headings_across_a_gap_and_many_turns(tmp_path):
    """A drive that circles (its heading unwraps through whole turns), with a 3 s hole at 40 s."""
    t_s = np.arange(0.0, 90.0, 0.05)
    t_s = t_s[(t_s < 40.0) | (t_s >= 43.0)]
    w = np.where(t_s < 60, 0.5, -0.7)
    yaw = np.concatenate([[0.0], np.cumsum(w[:-1] * np.diff(t_s))])
    x = np.concatenate([[0.0], np.cumsum(1.2 * np.cos(yaw[:-1]) * np.diff(t_s))])
    y = np.concatenate([[0.0], np.cumsum(1.2 * np.sin(yaw[:-1]) * np.diff(t_s))])
    t = T0_NS + np.round(t_s * 1e9).astype(np.int64)
    gi = np.arange(0, len(t), 4)
    path = tmp_path / "circles.mcap"
    write_state_log(path, t, x, y, yaw, np.full(len(t), 1.2), w, gps_t_ns=t[gi], gps_en=np.stack([x[gi], y[gi]], 1))
    whole = curate_log(path)
    windowed = curate_log(path, window_s=9.0)
    assert_same_catalog(windowed, whole)
    assert whole["segment"].n_unique() == 2
    assert np.ptp(whole["yaw"].to_numpy()) > 4 * np.pi  # several whole turns, unwrapped the same in every window
