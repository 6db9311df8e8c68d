"""The one reader of the simulator's truth (``mimic_core.io.truth``) and the readers that use it."""

import subprocess
import sys

import numpy as np
import polars as pl
import pytest

from mimic_core.io import open_log
from mimic_core.io.synthetic import T0_NS, write_state_log
from mimic_core.io.truth import TRUTH_COLUMNS, TRUTH_TOPIC, has_truth, read_truth

N = 6


def _states():
    t = T0_NS + np.arange(N, dtype=np.int64) * 50_000_000
    z = np.zeros(N)
    return t, np.arange(N, dtype=float), z, z, np.ones(N), z


def _truth_messages(t):
    msgs = []
    for k in range(N):
        kind = "gps_jump" if k == 2 else ("" if k == 4 else None)
        msgs.append(
            {
                "t_ns": int(t[k]),
                "frame": k,
                "behavior": "straight",
                "abnormal": k == 2,
                "abnormal_kind": kind,
                "pose": {"x": float(k), "y": 2.0 * k, "z": 0.1, "yaw": 0.5},
                "v": 1.0,
                "w": 0.0,
            }
        )
    # frame 5's message claims an earlier time than frame 4's: the reader sorts by t_ns
    msgs[5]["t_ns"] = int(t[3]) + 1
    # frame 1 lacks its pose and speeds; frame 3 lacks its frame number and abnormal flag
    del msgs[1]["pose"], msgs[1]["v"], msgs[1]["w"]
    del msgs[3]["frame"], msgs[3]["abnormal"]
    return msgs


@pytest.fixture(scope="module")
def truth_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("truth") / "truth.mcap"
    t, *state = _states()
    write_state_log(path, t, *state, truth=_truth_messages(t))
    return path


def test_read_truth_one_frame_sorted_with_every_column(truth_log):
    with open_log(truth_log) as log:
        assert has_truth(log)
        df = read_truth(log)
    assert isinstance(df, pl.DataFrame) and tuple(df.columns) == TRUTH_COLUMNS
    assert df.schema["t_ns"] == pl.Int64 and df.schema["abnormal"] == pl.Boolean and df.schema["yaw"] == pl.Float64
    assert df["frame"].to_list() == [0, 1, 2, None, 5, 4]  # sorted by t_ns; 5 came before 4
    assert np.all(np.diff(df["t_ns"].to_numpy()) > 0)
    assert df["abnormal"].to_list() == [False, False, True, False, False, False]
    # an empty kind is no kind
    assert df["abnormal_kind"].to_list() == [None, None, "gps_jump", None, None, None]
    row1 = df.row(1, named=True)
    assert row1["x"] is None and row1["v"] is None
    assert df.row(2, named=True)["y"] == 4.0 and df.row(2, named=True)["z"] == 0.1


def test_no_truth_topic_gives_none(tmp_path):
    path = tmp_path / "plain.mcap"
    write_state_log(path, *_states())
    with open_log(path) as log:
        assert not has_truth(log)
        assert read_truth(log) is None


def test_expansion_audit_reads_poses_through_the_same_reader(truth_log, tmp_path):
    from mimic_core.expansion.audit import _truth_poses
    from mimic_core.expansion.errors import ExpansionError

    with open_log(truth_log) as log:
        poses = _truth_poses(log)
    # frame 1 has no pose and message 3 no frame: both are left out
    assert sorted(poses) == [0, 2, 4, 5]
    assert poses[2] == (2.0, 4.0, 0.1, 0.5)
    plain = tmp_path / "plain.mcap"
    write_state_log(plain, *_states())
    with open_log(plain) as log, pytest.raises(ExpansionError, match=TRUTH_TOPIC):
        _truth_poses(log)


def test_curation_truth_at_uses_the_frame(truth_log):
    from mimic_core.curation.truth import truth_at

    with open_log(truth_log) as log:
        df = read_truth(log)
    t = df["t_ns"].to_numpy()
    beh, ab, kind = truth_at(t[[0, 2]], df, margin_s=0.01)
    assert list(beh) == ["straight", "straight"] and list(ab) == [False, True] and list(kind) == [None, "gps_jump"]


def test_importing_the_reader_loads_neither_simulator_nor_numba():
    code = (
        "import sys, mimic_core.io.truth; "
        "bad = [m for m in ('numba', 'mimic_core.sim') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
