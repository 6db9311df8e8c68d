"""The camera as H.264 for Rerun's ``VideoStream``: recordings a fraction of their log's size.

A log stores its camera as one JPEG per frame (about 25 kB at 480x270); the same
frames as H.264 take a tenth of that, because a video codec codes each frame
against the previous one. Rerun decodes H.264 in the native viewer and, through
the browser's WebCodecs, in the web viewer.

The stream is made for scrubbing: a keyframe (IDR, with its SPS/PPS in band)
every :data:`KEYFRAME_S` seconds, so a jump decodes at most that much video, and
no B-frames, so every frame's packet comes out as it goes in and is stamped with
its own log time. Encoding is PyAV's libx264 (``av`` from PyPI, FFmpeg inside).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from mimic_core.errors import ConfigError

#: Seconds between keyframes: the most a scrub has to decode to show a frame.
KEYFRAME_S = 2.0
#: x264's constant rate factor: 28 keeps the fisheye's edges and text legible at 480x270 for about a tenth
#: of the JPEGs' bytes (23 is near-transparent at twice the size; 35 smears the pavement's texture).
CRF = 28
#: x264's speed preset: "veryfast" encodes 480x270 at several hundred frames a second on one core, and
#: spends few bits more than "medium" at this size.
PRESET = "veryfast"


def pyav_available() -> bool:
    """Whether PyAV (``av``) can be imported, and so whether ``--video h264`` can be recorded."""
    try:
        import av  # noqa: F401 - probing for the optional encoder
    except ImportError:
        return False
    return True


VIDEO_MODES = ("h264", "jpeg")


def resolve_video(video: str | None) -> str:
    """``--video``: "h264" or "jpeg" as asked, or None for h264 where PyAV is installed, else jpeg;
    ConfigError for another name, or h264 without PyAV."""
    if video is None:
        return "h264" if pyav_available() else "jpeg"
    if video not in VIDEO_MODES:
        raise ConfigError(f"--video {video}: choose h264 or jpeg")
    if video == "h264" and not pyav_available():
        raise ConfigError("--video h264 needs PyAV (pip install av); --video jpeg passes the log's JPEGs through")
    return video


@dataclass
class Packet:
    """One encoded frame: its Annex B access unit and whether it is a keyframe."""

    data: bytes
    keyframe: bool


class H264Encoder:
    """RGB frames (H, W, 3) uint8 in, one H.264 :class:`Packet` per frame out (Annex B, no B-frames).

    ``fps`` sets the keyframe interval (every ``KEYFRAME_S`` seconds of frames). Frames of odd width or
    height lose their last column or row (4:2:0 chroma needs even sizes).
    """

    def __init__(self, width: int, height: int, fps: float, *, crf: int = CRF, preset: str = PRESET):
        import av

        self.width, self.height = int(width) // 2 * 2, int(height) // 2 * 2
        if self.width < 2 or self.height < 2:
            raise ValueError(f"{width}x{height}: too small a frame for H.264")
        gop = max(1, int(round(KEYFRAME_S * fps)))
        ctx = av.CodecContext.create("libx264", "w")
        ctx.width, ctx.height, ctx.pix_fmt = self.width, self.height, "yuv420p"
        ctx.time_base = Fraction(1, 1000)
        ctx.framerate = Fraction(fps).limit_denominator(1000)
        # Annex B in band (no global header), a fixed keyframe interval, no B-frames, no look-ahead:
        # one packet per frame, in order, each IDR carrying its own SPS/PPS.
        ctx.options = {
            "crf": str(crf),
            "preset": preset,
            "tune": "zerolatency",
            "g": str(gop),
            "keyint_min": str(gop),
            "sc_threshold": "0",
            "bf": "0",
        }
        self._ctx = ctx
        self._av = av
        self._n = 0

    def encode(self, rgb: np.ndarray) -> list[Packet]:
        """Encode one frame; the packets it releases (one, with zero latency)."""
        rgb = np.ascontiguousarray(rgb[: self.height, : self.width])
        frame = self._av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p")
        frame.pts = self._n
        self._n += 1
        return [Packet(bytes(p), bool(p.is_keyframe)) for p in self._ctx.encode(frame)]

    def flush(self) -> list[Packet]:
        """The packets still held by the encoder (none with zero latency, but the codec may differ)."""
        return [Packet(bytes(p), bool(p.is_keyframe)) for p in self._ctx.encode(None)]


__all__ = ["CRF", "KEYFRAME_S", "PRESET", "VIDEO_MODES", "H264Encoder", "Packet", "pyav_available", "resolve_video"]
