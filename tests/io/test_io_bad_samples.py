"""Bad samples and undecodable topics: cleaned and reported in log.issues, never passed on silently."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from iohelpers import issues_of, make_log

from mimic_core.errors import FrameIndexError, LogWarning
from mimic_core.geometry import coco_front_camera
from mimic_core.io import LogWriter, open_log
from mimic_core.io.describe import describe_log
from mimic_core.io.synthetic import T0_NS

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")

DT = 50_000_000
JPEG = cv2.imencode(".jpg", np.full((54, 96, 3), 90, np.uint8))[1].tobytes()


def _write(path, odometry, layout="protobuf", frames=(), extra=None):
    """odometry: list of (t_ns, x, y, yaw, v, w) in file order."""
    with LogWriter(path, layout=layout) as wr:
        wr.write_calibration(T0_NS, coco_front_camera(96, 54))
        for row in odometry:
            wr.write_odometry(*row)
        for t in frames:
            wr.write_image(int(t), JPEG)
        if extra:
            extra(wr)
    return path


def _clean_rows(n, t0=T0_NS):
    return [(t0 + k * DT, 0.1 * k, 0.0, 0.01 * k, 2.0, 0.2) for k in range(n)]


def _assert_clean(traj):
    assert np.all(np.diff(traj.t_ns) > 0), "times must be strictly increasing"
    for c in ("x", "y", "yaw", "v", "w"):
        assert np.isfinite(getattr(traj, c)).all(), c


@pytest.mark.parametrize("layout", ["protobuf", "ros2"])
def test_out_of_order_timestamps_are_sorted_and_reported(tmp_path, layout):
    rows = _clean_rows(20)
    rows[5], rows[6] = rows[6], rows[5]
    rows[12], rows[15] = rows[15], rows[12]
    path = _write(tmp_path / "ooo.mcap", rows, layout)
    with open_log(path) as log:
        traj = log.trajectory
        _assert_clean(traj)
        assert len(traj) == 20
        np.testing.assert_allclose(traj.x, 0.1 * np.arange(20))  # in time order again
        assert issues_of(log, "out_of_order"), log.issues
        assert all(str(path) in i.message for i in issues_of(log, "out_of_order"))


def test_duplicate_timestamps_are_dropped_and_reported(tmp_path):
    rows = _clean_rows(20)
    rows.insert(8, (rows[8][0], 99.0, 99.0, 0.0, 0.0, 0.0))  # same time as sample 8, different values
    rows.insert(3, rows[3])  # an exact repeat
    path = _write(tmp_path / "dup.mcap", rows)
    with open_log(path) as log:
        traj = log.trajectory
        _assert_clean(traj)
        assert len(traj) == 20
        (issue,) = issues_of(log, "duplicate_time")
        assert "dropped 2 pose samples" in issue.message and str(path) in issue.message


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_poses_are_dropped_and_reported(tmp_path, bad):
    rows = _clean_rows(20)
    rows[4] = (rows[4][0], bad, 0.0, 0.04, 2.0, 0.2)
    rows[9] = (rows[9][0], 0.9, bad, 0.09, 2.0, 0.2)
    if math.isnan(bad):
        rows[13] = (rows[13][0], 1.3, 0.0, bad, 2.0, 0.2)  # a NaN heading (NaN quaternion)
    path = _write(tmp_path / "nan.mcap", rows, frames=[T0_NS + k * DT for k in range(20)])
    with open_log(path) as log:
        traj = log.trajectory
        _assert_clean(traj)
        dropped = (4, 9, 13) if math.isnan(bad) else (4, 9)
        assert len(traj) == 20 - len(dropped)
        assert not np.isin(traj.t_ns, [rows[k][0] for k in dropped]).any()
        (issue,) = issues_of(log, "bad_values")
        assert f"{len(dropped)} pose samples" in issue.message
        # the frames at the dropped samples get interpolated, finite states
        for k in dropped:
            s = log.frames.state(k)
            assert s.valid and math.isfinite(s.x) and math.isfinite(s.yaw)
            assert s.x == pytest.approx(0.1 * k, abs=1e-9)


def test_time_gap_splits_the_trajectory_and_flags_frames(tmp_path):
    rows = _clean_rows(20) + _clean_rows(20, t0=T0_NS + 20 * DT + 3_000_000_000)  # 3 s without odometry
    rows = [(t, 0.1 * i, 0.0, 0.0, 2.0, 0.0) for i, (t, *_r) in enumerate(rows)]
    frames = np.arange(T0_NS, rows[-1][0] + 1, DT)
    path = _write(tmp_path / "gap.mcap", rows, frames=frames)
    with open_log(path) as log:
        traj = log.trajectory
        assert len(traj.gaps) == 1
        a, b = traj.gaps[0]
        assert (a, b) == (rows[19][0], rows[20][0])
        assert set(np.unique(traj.segment)) == {0, 1}
        (issue,) = issues_of(log, "time_gap")
        assert str(path) in issue.message
        # distance does not count the jump across the gap (0.1 m per sample, 19 + 19 steps)
        assert traj.distance_m() == pytest.approx(0.1 * 38, abs=1e-9)
        fr = log.frames
        in_gap = (frames > a) & (frames < b)
        assert in_gap.sum() > 50
        valid = np.array([fr.state(k).valid for k in range(len(fr))])
        np.testing.assert_array_equal(valid, ~in_gap)
        assert issues_of(log, "state_unsynced")
        assert describe_log(log)["trajectory"]["time_gaps"] == 1


def test_missing_calibration_gives_the_coco_default_with_a_warning(tmp_path):
    path, _w = make_log(tmp_path, seconds=1.0, calibration=False)
    with open_log(path) as log:
        assert "calibration" not in log.roles
        with pytest.warns(LogWarning, match="default"):
            cam = log.camera
        assert cam == coco_front_camera(96, 54)  # scaled to the frames' size
        (issue,) = issues_of(log, "default_calibration")
        assert str(path) in issue.message and "Kannala-Brandt" in issue.message


def _add_cbor_topic(wr):
    m = wr._mcap
    sid = m.register_schema(name="my.Thing", encoding="cbor-schema", data=b"whatever")
    cid = m.register_channel(topic="/thing", message_encoding="cbor", schema_id=sid)
    for k in range(5):
        m.add_message(channel_id=cid, log_time=T0_NS + k * DT, publish_time=T0_NS + k * DT, data=b"\xa1\x01\x02")


def _add_garbage_protobuf_schema(wr):
    m = wr._mcap
    sid = m.register_schema(name="foxglove.Odometry", encoding="protobuf", data=b"\x00garbage\xff" * 8)
    cid = m.register_channel(topic="/odometry/broken", message_encoding="protobuf", schema_id=sid)
    for k in range(50):  # busier than the good odometry, so only decodability can rank it below
        m.add_message(channel_id=cid, log_time=T0_NS + k * DT, publish_time=T0_NS + k * DT, data=b"\x08\x01")


@pytest.mark.parametrize("add", [_add_cbor_topic, _add_garbage_protobuf_schema])
def test_undecodable_topic_is_listed_and_the_rest_works(tmp_path, add):
    rows = _clean_rows(20)
    path = _write(tmp_path / "undecodable.mcap", rows, frames=[T0_NS + k * DT for k in range(20)], extra=add)
    with open_log(path) as log:
        bad = [c for c in log.channels if not c.decodable]
        assert len(bad) == 1
        assert bad[0].problem
        (issue,) = issues_of(log, "undecodable_topic")
        assert bad[0].topic in issue.message and str(path) in issue.message
        assert bad[0].topic not in log.roles.values()
        assert log.roles["odometry"] == "/robot/odometry"
        assert len(log.trajectory) == 20
        assert len(log.frames) == 20 and log.frames.encoded(3).data == JPEG
        assert list(log.messages(bad[0].topic)) == []
        d = describe_log(log)
        (ch,) = [c for c in d["channels"] if c["topic"] == bad[0].topic]
        assert ch["decodable"] is False and ch["count"] == bad[0].message_count > 0


def test_undecodable_message_on_a_good_topic_is_skipped_and_reported(tmp_path):
    def garbage_frame(wr):
        cid = wr._channels["/camera/front/image"]
        wr._mcap.add_message(channel_id=cid, log_time=T0_NS + 10 * DT + 1, publish_time=0, data=b"\xff\xff\xff\xff")

    path = _write(
        tmp_path / "garbage_msg.mcap", _clean_rows(20), frames=[T0_NS + k * DT for k in range(20)], extra=garbage_frame
    )
    with open_log(path) as log:
        fr = log.frames
        assert len(fr) == 21
        with pytest.raises(FrameIndexError):
            fr.encoded(11)
        assert len(list(fr)) == 20  # iteration skips it, the others read
        (issue,) = issues_of(log, "bad_message")
        assert "/camera/front/image" in issue.message


def test_json_topic_decodes(tmp_path):
    def add(wr):
        for k in range(3):
            wr.write_json("/status", T0_NS + k * DT, {"k": k, "ok": True}, schema_name="Status")

    path = _write(tmp_path / "json.mcap", _clean_rows(5), extra=add)
    with open_log(path) as log:
        ch = log.channel("/status")
        assert ch.decodable and ch.message_encoding == "json" and ch.schema_encoding == "jsonschema"
        assert [m for _t, m in log.messages("/status")] == [{"k": k, "ok": True} for k in range(3)]


def test_one_topic_in_both_pose_and_gps_roles(tmp_path):
    """--role odometry=<the GPS topic>: the trajectory comes from GPS instead of being empty."""
    import warnings

    from mimic_core.io import open_log
    from mimic_core.io.synthetic import write_synthetic_log

    path = tmp_path / "r.mcap"
    write_synthetic_log(path, 5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(path, roles={"odometry": "/gps/fix"}) as log:
            traj = log.trajectory
            assert len(traj) == log.channel("/gps/fix").message_count
            assert traj.pose_from_gps.all()


def test_a_pose_whose_fields_are_not_numbers_is_skipped_and_reported(tmp_path):
    """A damaged message that still decodes (a chunk without CRC) gave a pose field '' and the trajectory
    raised ValueError out of open_log's users (mimic info: an internal error)."""
    import json

    from mcap.writer import Writer

    path = tmp_path / "json_odometry.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.Odometry", "jsonschema", b"{}")
        cid = w.register_channel("/odom", "json", sid)
        for k in range(20):
            x = "" if k == 7 else 0.1 * k  # the damaged one
            msg = {
                "pose": {"position": {"x": x, "y": 0.0, "z": 0.0}, "orientation": {"w": 1.0}},
                "linear_velocity": {"x": 1.0},
                "angular_velocity": {"z": 0.0},
            }
            w.add_message(cid, T0_NS + k * DT, json.dumps(msg).encode(), T0_NS + k * DT)
        w.finish()
    with open_log(path) as log:
        assert log.roles["odometry"] == "/odom"
        assert len(log.trajectory) == 19
        (issue,) = [i for i in issues_of(log, "bad_message") if "/odom" in i.message]
        assert "not a usable pose" in issue.message and str(path) in issue.message
