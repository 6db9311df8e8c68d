"""Round trips: what LogWriter / write_synthetic_log wrote comes back from open_log unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from iohelpers import chunk_layouts, make_log, official_messages
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as PbDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from mimic_core.geometry import KannalaBrandtCamera, LocalENU, PinholeCamera, coco_front_camera
from mimic_core.io import LogWriter, open_log
from mimic_core.io.describe import describe_log
from mimic_core.io.synthetic import ORIGIN, T0_NS

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")

LAYOUTS = ("protobuf", "ros2")


@pytest.fixture(scope="module", params=LAYOUTS)
def written_log(request, tmp_path_factory):
    """A 3 s log of each layout with depth and semantics, several chunks."""
    tmp = tmp_path_factory.mktemp(request.param)
    path, written = make_log(
        tmp, f"{request.param}.mcap", layout=request.param, depth=True, semantic=True, chunk_size=64 * 1024
    )
    return request.param, path, written


def test_every_jpeg_comes_back_byte_identical(written_log):
    _layout, path, written = written_log
    with open_log(path) as log:
        frames = log.frames
        assert len(frames) == len(written["jpeg"]) == 60
        for k, jpeg in enumerate(written["jpeg"]):
            enc = frames.encoded(k)
            assert enc.data == jpeg, f"frame {k} bytes differ"
            assert enc.t_ns == int(written["t_ns"][k])
            assert enc.format == "jpeg"
        assert log.issues == []


def test_decoded_images_are_rgb_uint8_of_the_written_size(written_log):
    import cv2

    _layout, path, written = written_log
    with open_log(path) as log:
        for k in (0, 17, 59):
            img = log.frames.image(k)
            assert img.shape == (54, 96, 3) and img.dtype == np.uint8
            # RGB, not BGR: same pixels as decoding the written JPEG and swapping channels.
            ref = cv2.cvtColor(
                cv2.imdecode(np.frombuffer(written["jpeg"][k], np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
            )
            np.testing.assert_array_equal(img, ref)


def test_trajectory_equals_what_was_written(written_log):
    _layout, path, w = written_log
    with open_log(path) as log:
        df = log.trajectory_df()
    assert df.height == len(w["t_ns"])
    np.testing.assert_array_equal(df["t_ns"].to_numpy(), w["t_ns"])
    for col in ("x", "y", "v", "w"):
        np.testing.assert_allclose(df[col].to_numpy(), w[col], atol=1e-9, err_msg=col)
    np.testing.assert_allclose(df["yaw"].to_numpy(), w["yaw"], atol=1e-9)
    assert df["twist_measured"].all()
    assert not df["pose_from_gps"].any()


def test_gps_in_enu_is_close_to_the_truth(written_log):
    _layout, path, w = written_log
    with open_log(path) as log:
        traj = log.trajectory
        assert log.enu_origin == pytest.approx(ORIGIN)
    at_fix = np.isin(traj.t_ns, w["gps_t_ns"])
    assert at_fix.sum() == len(w["gps_t_ns"]) == 15
    err = np.hypot(
        traj.gps_e[at_fix] - w["x"][np.isin(w["t_ns"], w["gps_t_ns"])],
        traj.gps_n[at_fix] - w["y"][np.isin(w["t_ns"], w["gps_t_ns"])],
    )
    assert np.all(err < 2.5), err  # 0.5 m noise per axis: 5 sigma
    assert np.median(err) < 1.2
    # valid exactly between the first and the last fix (no extrapolation past them)
    inside = (traj.t_ns >= w["gps_t_ns"][0]) & (traj.t_ns <= w["gps_t_ns"][-1])
    np.testing.assert_array_equal(traj.gps_valid, inside)
    assert np.isnan(traj.gps_e[~inside]).all()
    traj_lat, traj_lon = traj.lat[inside], traj.lon[inside]
    # lat/lon are the geodetic fix, consistent with the ENU value.
    enu = LocalENU(*ORIGIN)
    e = enu.to_enu(traj_lat, traj_lon, np.full(len(traj_lat), ORIGIN[2]))
    np.testing.assert_allclose(e[:, 0], traj.gps_e[inside], atol=0.05)
    np.testing.assert_allclose(e[:, 1], traj.gps_n[inside], atol=0.05)


def test_kannala_brandt_calibration_round_trips(written_log):
    layout, path, _w = written_log
    with open_log(path) as log:
        cam = log.camera
        assert not [i for i in log.issues if i.kind == "default_calibration"]
    assert cam == coco_front_camera(96, 54)
    # and the stored model name is what other tools expect
    model = _stored_distortion_models(path)
    assert model == ["kannala_brandt" if layout == "protobuf" else "equidistant"]


def _stored_distortion_models(path) -> list[str]:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[PbDecoderFactory(), Ros2DecoderFactory()])
        return [
            m.distortion_model
            for _s, c, _m, m in reader.iter_decoded_messages()
            if "calib" in c.topic or "camera_info" in c.topic
        ]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_pinhole_calibration_round_trips_as_plumb_bob(tmp_path, layout):
    cam = PinholeCamera(96, 54, 50.5, 51.5, 47.25, 26.75, k1=-0.1, k2=0.02, p1=0.001, p2=-0.002, k3=0.003)
    path = tmp_path / "pinhole.mcap"
    with LogWriter(path, layout=layout) as w:
        w.write_calibration(T0_NS, cam)
        w.write_image(T0_NS, _tiny_jpeg())
    assert _stored_distortion_models(path) == ["plumb_bob"]
    with open_log(path) as log:
        got = log.camera
    assert isinstance(got, PinholeCamera)
    assert got == cam


def test_non_default_kannala_brandt_coefficients_round_trip(tmp_path):
    cam = KannalaBrandtCamera(480, 270, 201.0, 199.5, 241.0, 134.5, -0.03, 0.004, -0.0005, 0.0001)
    path = tmp_path / "kb.mcap"
    with LogWriter(path, layout="ros2") as w:
        w.write_calibration(T0_NS, cam)
        w.write_image(T0_NS, _tiny_jpeg())
    with open_log(path) as log:
        assert log.camera == cam


def _tiny_jpeg() -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", np.full((54, 96, 3), 128, np.uint8))
    assert ok
    return buf.tobytes()


def test_depth_and_semantic_images_round_trip(written_log):
    _layout, path, _w = written_log
    with open_log(path) as log:
        assert {"depth", "semantic"} <= set(log.roles)
        for k in (0, 5, 59):
            d = log.frames.depth(k)
            s = log.frames.semantic(k)
            assert d.shape == (54, 96) and d.dtype == np.float32
            np.testing.assert_array_equal(d, np.full((54, 96), 1.0 + k, np.float32))
            assert s.shape == (54, 96) and s.dtype == np.uint8
            np.testing.assert_array_equal(s, np.full((54, 96), k % 21, np.uint8))


def test_log_without_depth_has_no_depth(tmp_path):
    path, _ = make_log(tmp_path, seconds=1.0)
    with open_log(path) as log:
        assert log.frames.depth(0) is None and log.frames.semantic(0) is None


def test_metadata_round_trips(written_log):
    _layout, path, _w = written_log
    with open_log(path) as log:
        assert log.metadata["robot"] == {"name": "synthetic", "writer": "mimic_core.io.synthetic"}
        assert float(log.metadata["world"]["origin_lat"]) == ORIGIN[0]
        assert log.file.header_library == "mimic-toolkit"


def test_channels_counts_and_time_span(written_log):
    layout, path, w = written_log
    with open_log(path) as log:
        counts = {c.topic: c.message_count for c in log.channels}
        assert log.start_ns == T0_NS
        assert log.end_ns == int(w["t_ns"][-1])
        assert log.duration_s == pytest.approx(2.95)
        cam = log.role_channel("camera")
        assert cam.rate_hz == pytest.approx(20.0)
        assert log.role_channel("gps").rate_hz == pytest.approx(5.0, rel=0.1)
        assert all(c.decodable for c in log.channels)
    official = {}
    for topic, _t, _d in official_messages(path):
        official[topic] = official.get(topic, 0) + 1
    assert counts == official


def test_both_layouts_give_the_same_frames_and_trajectory(tmp_path):
    pa, wa = make_log(tmp_path, "a.mcap", layout="protobuf")
    pb, wb = make_log(tmp_path, "b.mcap", layout="ros2")
    with open_log(pa) as a, open_log(pb) as b:
        assert len(a.frames) == len(b.frames)
        for k in range(len(a.frames)):
            assert a.frames.encoded(k) == b.frames.encoded(k)
        assert a.trajectory_df().equals(b.trajectory_df())
        assert a.camera == b.camera
        sa, sb = a.frames.state(30), b.frames.state(30)
        assert sa == sb
        da, db = describe_log(a), describe_log(b)
        assert da["trajectory"] == db["trajectory"]
        assert {**da["camera"], "topic": None} == {**db["camera"], "topic": None}  # topic names differ by layout


@pytest.mark.parametrize("compression", ["lz4", "none", "zstd"])
@pytest.mark.parametrize("layout", LAYOUTS)
def test_compressions_and_many_small_chunks(tmp_path, compression, layout):
    path, w = make_log(tmp_path, seconds=2.0, layout=layout, compression=compression, chunk_size=2048)
    data = path.read_bytes()
    chunks = chunk_layouts(data)
    assert len(chunks) > 30  # really many chunks
    assert {c.compression for c in chunks} == {"" if compression == "none" else compression}
    with open_log(path) as log:
        assert log.issues == []
        assert len(log.file.chunks) == len(chunks)
        assert [log.frames.encoded(k).data for k in range(len(log.frames))] == w["jpeg"]
        np.testing.assert_allclose(log.trajectory.x, w["x"], atol=1e-9)
        assert log.message_count == len(official_messages(path))
