"""An episode's camera as an MP4 file, and back, through PyAV (``av``, FFmpeg inside).

H.264 in yuv420p, which every decoder LeRobot uses reads (torchcodec, and torchvision's PyAV reader):
frame k has pts k in a time base of 1/fps, so its time is exactly k / fps, the ``timestamp`` of its row.
A keyframe every :data:`GOP` frames (LeRobot's own default) keeps a random access, a training loader's
every read, to decoding at most that many frames; no B-frames.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from fractions import Fraction
from pathlib import Path

import numpy as np

from mimic_core.errors import LogError

CODEC = "libx264"
PIX_FMT = "yuv420p"
#: frames between keyframes (LeRobot encodes with g=2)
GOP = 2
#: x264's constant rate factor: 18 keeps the frames close to the log's JPEGs (quality 92) at these sizes
CRF = 18


def encode_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: int, width: int, height: int) -> int:
    """Write RGB frames (H, W, 3) uint8, each ``height`` x ``width`` (even), as an MP4; returns how many."""
    import av

    n = 0
    with av.open(str(path), "w", format="mp4") as out:
        stream = out.add_stream(CODEC, rate=fps)
        assert isinstance(stream, av.video.stream.VideoStream)  # a video codec gives a video stream
        stream.width, stream.height, stream.pix_fmt = width, height, PIX_FMT
        stream.time_base = Fraction(1, fps)
        stream.codec_context.gop_size = GOP
        stream.codec_context.max_b_frames = 0
        stream.options = {"crf": str(CRF), "preset": "veryfast", "bf": "0"}
        for img in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = n
            frame.time_base = Fraction(1, fps)
            for packet in stream.encode(frame):
                out.mux(packet)
            n += 1
        for packet in stream.encode():
            out.mux(packet)
    return n


def video_info(path: str | os.PathLike) -> dict:
    """The ``info`` of a video feature in ``meta/info.json``, as LeRobot's ``get_video_info`` reads it."""
    import av

    with av.open(str(path)) as f:
        s = f.streams.video[0]
        return {
            "video.height": s.height,
            "video.width": s.width,
            "video.codec": s.codec_context.codec.canonical_name,
            "video.pix_fmt": s.pix_fmt,
            "video.is_depth_map": False,
            "video.fps": int(s.base_rate or s.average_rate or 0),
            "video.channels": 3,
            "has_audio": False,
        }


def decode_video(path: str | os.PathLike, start_s: float = 0.0) -> Iterator[tuple[float, np.ndarray]]:
    """(time s, RGB frame (H, W, 3) uint8) of every frame of an MP4 from ``start_s`` on, in order;
    LogError naming the file when it is missing or does not decode."""
    import av

    path = Path(path)
    if not path.is_file():
        raise LogError(path, "no such video file")
    try:
        with av.open(str(path)) as f:
            s = f.streams.video[0]
            if start_s > 0 and s.time_base is not None:
                f.seek(int(start_s / s.time_base), stream=s, backward=True, any_frame=False)
            for frame in f.decode(s):
                if frame.pts is not None and frame.time_base is not None:
                    t = float(frame.pts * frame.time_base)
                else:
                    t = float(frame.time or 0.0)
                if t + 1e-6 < start_s:
                    continue
                yield t, frame.to_ndarray(format="rgb24")
    except av.error.FFmpegError as e:
        raise LogError(path, f"does not decode as video ({e})") from None
