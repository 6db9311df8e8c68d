"""Seek correctness: the frame index agrees with a linear scan by the official reader, and states are synchronised."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from iohelpers import chunk_layouts, make_log
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as PbDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from mimic_core.errors import FrameIndexError, MimicError
from mimic_core.io import LogWriter, open_log
from mimic_core.io.synthetic import T0_NS

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


@pytest.fixture(scope="module", params=["protobuf", "ros2"])
def multi_chunk_log(request, tmp_path_factory):
    path, written = make_log(tmp_path_factory.mktemp("seek"), layout=request.param, seconds=3.0, chunk_size=4096)
    assert len(chunk_layouts(path.read_bytes())) >= 20
    return path, written


def _linear_scan(path, topic):
    """(log_time, jpeg bytes) of every message on ``topic``, read start to end by the official reader."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[PbDecoderFactory(), Ros2DecoderFactory()])
        return [(m.log_time, bytes(d.data)) for _s, _c, m, d in reader.iter_decoded_messages(topics=[topic])]


def test_every_frame_through_the_index_equals_the_linear_scan(multi_chunk_log):
    path, _w = multi_chunk_log
    with open_log(path, chunk_cache=2) as log:
        frames = log.frames
        scan = _linear_scan(path, log.roles["camera"])
        assert len(frames) == len(scan) == 60
        # shuffled order, so that most reads miss the (tiny) chunk cache
        order = np.random.default_rng(1).permutation(len(scan))
        for k in order:
            t, jpeg = scan[k]
            enc = frames.encoded(int(k))
            assert (enc.t_ns, enc.data) == (t, jpeg), f"frame {k}"
            img = frames.image(int(k))
            ref = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            np.testing.assert_array_equal(img, ref)
        # backwards, then forwards through iteration
        for k in range(len(scan) - 1, -1, -1):
            assert frames.encoded(k).data == scan[k][1]
        got = [(f.index, f.t_ns) for f in frames]
        assert got == [(k, t) for k, (t, _) in enumerate(scan)]


def test_index_at_nearest_frame(multi_chunk_log):
    path, w = multi_chunk_log
    t = w["t_ns"]
    with open_log(path) as log:
        fr = log.frames
        n = len(fr)
        assert fr.index_at(int(t[7])) == 7
        assert fr.index_at(int(t[7]) + 10_000_000) == 7  # 10 ms after frame 7 (period 50 ms)
        assert fr.index_at(int(t[7]) + 40_000_000) == 8  # 40 ms after: nearer to frame 8
        assert fr.index_at(int(t[0]) - 10**12) == 0
        assert fr.index_at(int(t[-1]) + 10**12) == n - 1
        f = fr.at_time(int(t[12]) + 3_000_000)
        assert f.index == 12 and f.t_ns == int(t[12])
        assert f.image.shape == (54, 96, 3)
        assert f.state.t_ns == int(t[12])


def test_indices_between_is_half_open(multi_chunk_log):
    path, w = multi_chunk_log
    t = w["t_ns"]
    with open_log(path) as log:
        fr = log.frames
        np.testing.assert_array_equal(fr.indices_between(int(t[3]), int(t[10])), np.arange(3, 10))
        np.testing.assert_array_equal(fr.indices_between(int(t[3]) + 1, int(t[10]) + 1), np.arange(4, 11))
        np.testing.assert_array_equal(fr.indices_between(None, int(t[2])), [0, 1])
        np.testing.assert_array_equal(fr.indices_between(int(t[58]), None), [58, 59])
        assert len(fr.indices_between(int(t[10]), int(t[3]))) == 0
        assert [f.index for f in fr.between(int(t[5]), int(t[8]))] == [5, 6, 7]


def test_negative_and_out_of_range_indices(multi_chunk_log):
    path, w = multi_chunk_log
    with open_log(path) as log:
        fr = log.frames
        n = len(fr)
        assert fr[-1].index == n - 1
        assert fr.encoded(-1).data == w["jpeg"][-1]
        assert fr.encoded(-n).data == w["jpeg"][0]
        assert fr.state(-2).t_ns == int(w["t_ns"][-2])
        for bad in (n, n + 5, -n - 1, 10**9):
            for access in (fr.__getitem__, fr.encoded, fr.image, fr.state, fr.depth):
                with pytest.raises(FrameIndexError) as e:
                    access(bad)
                assert str(path) in str(e.value)
                assert isinstance(e.value, MimicError) and isinstance(e.value, IndexError)


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def test_state_is_interpolated_between_odometry_samples_and_yaw_unwrapped(tmp_path):
    """Odometry at 10 Hz, camera at 20 Hz offset by 20 ms; the heading crosses the +-pi wrap."""
    odo_t = T0_NS + np.arange(20, dtype=np.int64) * 100_000_000
    ts = (odo_t - T0_NS) / 1e9
    yaw_true = 2.6 + 0.8 * ts  # 2.6 .. 4.12 rad: crosses +pi at about t = 0.68 s
    x_true, y_true = 1.5 * ts, 0.3 * ts**2
    v_true, w_true = 1.0 + ts, np.full(len(ts), 0.8)
    cam_t = T0_NS - 30_000_000 + np.arange(40, dtype=np.int64) * 50_000_000 + 20_000_000  # first one before odometry
    path = tmp_path / "sync.mcap"
    jpeg = cv2.imencode(".jpg", np.zeros((54, 96, 3), np.uint8))[1].tobytes()
    with LogWriter(path, layout="ros2") as wr:
        for k in range(len(odo_t)):
            wr.write_odometry(int(odo_t[k]), x_true[k], y_true[k], float(_wrap(yaw_true[k])), v_true[k], w_true[k])
        for t in cam_t:
            wr.write_image(int(t), jpeg)
    with open_log(path) as log:
        traj = log.trajectory
        # the stored yaw is wrapped; the trajectory's is continuous
        assert np.all(np.abs(np.diff(traj.yaw)) < 0.2)
        np.testing.assert_allclose(traj.yaw - traj.yaw[0], yaw_true - yaw_true[0], atol=1e-9)
        fr = log.frames
        assert len(fr) == 40
        for k in range(len(cam_t)):
            s = fr.state(k)
            tq = (cam_t[k] - T0_NS) / 1e9
            inside = odo_t[0] <= cam_t[k] <= odo_t[-1]
            assert s.valid == inside, k
            if not inside:
                continue
            assert s.x == pytest.approx(np.interp(tq, ts, x_true), abs=1e-9)
            assert s.y == pytest.approx(np.interp(tq, ts, y_true), abs=1e-9)
            assert s.v == pytest.approx(np.interp(tq, ts, v_true), abs=1e-9)
            assert s.w == pytest.approx(0.8, abs=1e-9)
            # interpolated on the unwrapped heading (a naive interpolation across the wrap is ~pi off)
            want = np.interp(tq, ts, yaw_true)
            assert float(_wrap(s.yaw - want)) == pytest.approx(0.0, abs=1e-9), k
        # frames 0.68-0.70 s straddle the wrap: states of neighbouring frames stay close
        yaws = np.array([fr.state(k).yaw for k in range(1, len(fr))])
        assert np.all(np.abs(np.diff(yaws)) < 0.1)
        kinds = [i.kind for i in log.issues]
        assert "state_unsynced" in kinds  # the frame before the first odometry sample is flagged, not hidden
