"""The camera as H.264 in a recording (mimic_viz.rerun.video): one sample per frame, keyframes every 2 s,
frames that decode back to the log's, and a recording a fraction of the JPEG one's size."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from rerun.chunk import RrdReader

from mimic_core.errors import ConfigError
from mimic_core.io import open_log
from mimic_viz.rerun import Output, entities, view_logs
from mimic_viz.rerun.layers import LayerOptions
from mimic_viz.rerun.video import KEYFRAME_S, H264Encoder, resolve_video

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


def _decode(samples: list[bytes]) -> list[np.ndarray]:
    """Annex B samples -> RGB frames, with PyAV's H.264 decoder (as a viewer would)."""
    import av

    ctx = av.CodecContext.create("h264", "r")
    out = []
    for s in samples:  # each sample is one whole access unit
        out += [f.to_ndarray(format="rgb24") for f in ctx.decode(av.Packet(s))]
    out += [f.to_ndarray(format="rgb24") for f in ctx.decode(None)]
    return out


def _is_idr(sample: bytes) -> bool:
    """Whether an Annex B access unit holds an IDR slice (NAL type 5): a keyframe."""
    return any(len(p) and p[0] & 0x1F == 5 for p in sample.split(b"\x00\x00\x01")[1:])


def _log_frames(path) -> tuple[list[np.ndarray], np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(path) as log:
            return [log.frames.image(k) for k in range(len(log.frames))], log.frames.t_ns.copy()


def test_one_packet_per_frame_keyframes_every_two_seconds_and_frames_decode_back():
    y, x = np.mgrid[0:90, 0:161]  # an odd width: the last column is dropped
    base = np.stack([x * 255 // 160, y * 255 // 89, (x + y) * 255 // 249], -1).astype(np.uint8)
    frames = []
    for i in range(50):  # a grey box moving over gradients
        f = base.copy()
        f[30:60, 2 * i : 2 * i + 30] = 128
        frames.append(f)
    enc = H264Encoder(161, 90, fps=10.0)
    packets = [enc.encode(f) for f in frames]
    assert [len(p) for p in packets] == [1] * 50 and enc.flush() == []  # zero latency, no B-frames
    keys = [i for i, (p,) in enumerate(packets) if p.keyframe]
    assert keys == list(range(0, 50, int(KEYFRAME_S * 10)))
    assert [i for i, (p,) in enumerate(packets) if _is_idr(p.data)] == keys
    assert all(p.data.startswith(b"\x00\x00\x00\x01") for (p,) in packets)  # Annex B
    assert b"\x00\x00\x00\x01\x67" in packets[20][0].data[:8]  # the keyframe carries its SPS
    decoded = _decode([p.data for (p,) in packets])
    assert len(decoded) == 50 and decoded[0].shape == (90, 160, 3)
    assert min(_psnr(d, f[:, :160]) for d, f in zip(decoded, frames)) > 30


def test_a_recording_holds_the_camera_as_a_video_stream_at_the_frames_times(sim_log, tmp_path):
    rrd = tmp_path / "h264.rrd"
    (res,) = view_logs([sim_log], Output(save=rrd), layers="image", opts=LayerOptions(video="h264"))
    frames, t_ns = _log_frames(sim_log)
    assert res.rows["image"] == len(frames)
    samples, times, codec = [], [], None
    for ch in RrdReader(str(rrd)).stream().collect().stream():
        if ch.entity_path != f"/{entities.IMAGE}":
            continue
        rb = ch.to_record_batch()
        if ch.is_static:
            codec = rb.column("VideoStream:codec").to_pylist()[0]
            continue
        samples += [bytes(np.asarray(v, np.uint8)) for (v,) in rb.column("VideoStream:sample").to_pylist()]
        times += rb.column("log_time").cast("int64").to_pylist()
    keys = [_is_idr(s) for s in samples]
    assert codec is not None and len(samples) == len(frames)
    assert times == t_ns.tolist()  # each sample at its frame's log time
    assert keys[0] and sum(keys) == -(-len(frames) // int(KEYFRAME_S * 20))  # the 20 Hz camera: every 40th
    decoded = _decode(samples)
    assert len(decoded) == len(frames)
    assert min(_psnr(d, f) for d, f in zip(decoded, frames)) > 28  # the log's frames, at CRF 28

    jpeg = tmp_path / "jpeg.rrd"
    view_logs([sim_log], Output(save=jpeg), layers="image", opts=LayerOptions(video="jpeg"))
    assert rrd.stat().st_size < 0.5 * jpeg.stat().st_size


def test_video_names_are_checked(monkeypatch):
    assert resolve_video("jpeg") == "jpeg" and resolve_video("h264") == "h264"
    with pytest.raises(ConfigError, match="--video mp4: choose h264 or jpeg"):
        resolve_video("mp4")
    monkeypatch.setattr("mimic_viz.rerun.video.pyav_available", lambda: False)
    assert resolve_video(None) == "jpeg"  # the default without PyAV: the JPEGs passed through
    with pytest.raises(ConfigError, match="needs PyAV"):
        resolve_video("h264")
