"""Fixed-layout protobuf messages decoded in bulk agree with the protobuf decoder; what does not fit is left over;
the trajectory read that way is the one read message by message; an hour-long log's pages do not stay resident."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Odometry_pb2 import Odometry

from mimic_core.io import open_log, pbcolumns
from mimic_core.io.mcap_file import McapFile
from mimic_core.io.synthetic import write_synthetic_log


def _odometry(rng, zeros: bool = False) -> bytes:
    m = Odometry(frame_id="odom", body_frame_id="base_link")
    m.timestamp.seconds = int(rng.integers(0, 2**31))
    m.timestamp.nanos = int(rng.integers(0, 10 ** int(rng.integers(1, 10))))  # varints of every length
    p, q = m.pose.position, m.pose.orientation
    p.x, p.y = rng.normal(size=2) * 100
    p.z = 0.0 if zeros else float(rng.normal())  # proto3 leaves a zero out: another layout
    q.z, q.w = math.sin(0.3), math.cos(0.3)
    m.linear_velocity.x = float(rng.normal())
    m.linear_velocity.y = 0.0 if zeros else float(rng.normal())
    m.angular_velocity.z = float(rng.normal())
    return m.SerializeToString()


def _rows(wire: bytes) -> tuple[float, ...]:
    m = Odometry.FromString(wire)
    p, q = m.pose.position, m.pose.orientation
    return (p.x, p.y, p.z, q.w, q.x, q.y, q.z, m.linear_velocity.x, m.linear_velocity.y, m.angular_velocity.z)


def test_odometry_columns_match_the_decoder():
    rng = np.random.default_rng(0)
    msgs = [_odometry(rng, zeros=bool(k % 3 == 0)) for k in range(500)]
    cols, done = pbcolumns.decode_columns(msgs, pbcolumns.ODOMETRY)
    assert done.all()
    got = np.column_stack([cols[k] for k in ("x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "wz")])
    np.testing.assert_array_equal(got, np.array([_rows(w) for w in msgs]))


def test_location_fix_columns_and_a_missing_covariance():
    with_cov = LocationFix(
        latitude=37.5, longitude=-122.25, altitude=10.0, position_covariance=[4.0] + [0.0] * 3 + [9.0] + [0.0] * 4
    )
    without = LocationFix(latitude=1.0, longitude=2.0, altitude=0.0)  # altitude 0 is left out of the wire
    cols, done = pbcolumns.decode_columns(
        [with_cov.SerializeToString(), without.SerializeToString()], pbcolumns.LOCATION_FIX
    )
    assert done.all()
    assert cols["lat"].tolist() == [37.5, 1.0] and cols["alt"].tolist() == [10.0, 0.0]
    assert cols["cov0"][0] == 4.0 and cols["cov4"][0] == 9.0 and np.isnan(cols["cov0"][1])


def test_messages_that_do_not_fit_are_left_to_the_caller():
    rng = np.random.default_rng(1)
    good = _odometry(rng)
    damaged = [good[:-3], b"\x0b" + good[1:], b""]  # cut off, a group's wire type, empty
    wrong_type = Odometry(frame_id="x").SerializeToString().replace(b"\x12", b"\x10", 1)  # field 2 as a varint
    cols, done = pbcolumns.decode_columns([good, *damaged, wrong_type], pbcolumns.ODOMETRY)
    assert done[0] and not done[1:4].any()
    assert np.isnan(cols["x"][1:4]).all()
    np.testing.assert_array_equal([cols[k][0] for k in ("x", "y")], _rows(good)[:2])


def test_a_shape_byte_that_differs_is_not_read_with_anothers_layout():
    rng = np.random.default_rng(2)
    a = _odometry(rng)
    lay = pbcolumns.layout(a, pbcolumns.ODOMETRY)
    rows = np.frombuffer(a, np.uint8)[None].repeat(2, 0).copy()
    rows[1, lay.exact[-1]] ^= 0x01  # a key or length byte: another shape
    assert lay.matches(rows).tolist() == [True, False]


def _trajectory_both_ways(path: Path, monkeypatch):
    with open_log(path) as log:
        fast = log.trajectory
    monkeypatch.setattr(pbcolumns, "SPECS", {})
    with open_log(path) as log:
        slow = log.trajectory
    return fast, slow


@pytest.mark.parametrize("layout", ["protobuf", "ros2"])
def test_the_trajectory_read_in_bulk_is_the_one_read_message_by_message(tmp_path, monkeypatch, layout):
    path = tmp_path / "log.mcap"
    write_synthetic_log(path, 20.0, layout=layout, chunk_size=4096)  # many chunks
    fast, slow = _trajectory_both_ways(path, monkeypatch)
    assert len(fast) == 400
    for name, value in vars(fast).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(slow, name), err_msg=name)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/smaps")
def test_reading_a_log_does_not_keep_its_pages_resident(tmp_path):
    """A pass over every message leaves little of the mapped file resident (its pages are let go as each
    chunk is decompressed), so a reader's memory does not grow with the log's length."""
    path = tmp_path / "big.mcap"
    write_synthetic_log(path, 60.0, width=320, height=180, jpeg_quality=95, compression="none")
    size = path.stat().st_size
    assert size > 20e6
    with McapFile(path) as f:
        n = sum(1 for _ in f.iter_messages(list(f.channels)))
        assert n > 1200
        resident = _mapped_rss(path)
    assert resident < 0.1 * size, (resident, size)


def _mapped_rss(path: Path) -> int:
    """Resident bytes of this process's mappings of ``path``."""
    total, inside = 0, False
    with open("/proc/self/smaps") as f:
        for line in f:
            head = line.split()
            if head and "-" in head[0] and len(head) >= 5:  # a mapping's first line
                inside = line.rstrip().endswith(str(path))
            elif inside and head and head[0] == "Rss:":
                total += int(head[1]) * 1024
    return total
