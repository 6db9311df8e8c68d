"""Frame index over a log's camera stream: frame k by number or time, with its ego state.

Frame k reads only its own chunk (found through the message index) and keeps
recently decompressed chunks in a small cache, so scrubbing back and forth
never rescans the file. Building the index decompresses nothing (a chunk's CRC
is checked when it is first read); the ego state of every frame is
interpolated once from the trajectory at the image timestamps, when first
asked for.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from mimic_core.errors import FrameIndexError, Issue
from mimic_core.io import adapters

if TYPE_CHECKING:
    from mimic_core.io.log import ChannelInfo, Log

#: An auxiliary image (depth, semantics) belongs to a frame if within this of its timestamp.
AUX_MATCH_NS = 25_000_000


@dataclass(frozen=True)
class EgoState:
    """The robot's state at one instant (world ENU frame, metres, radians, m/s, rad/s).

    ``yaw`` is unwrapped over the log; ``valid`` is False when the time lies
    outside the trajectory or inside a time gap (values then are clamped).
    """

    t_ns: int
    x: float
    y: float
    z: float
    yaw: float
    v: float
    w: float
    lat: float
    lon: float
    gps_e: float
    gps_n: float
    valid: bool


@dataclass(frozen=True)
class EncodedImage:
    """A compressed camera frame exactly as stored (e.g. JPEG bytes)."""

    t_ns: int
    format: str
    data: bytes


@dataclass(frozen=True)
class Frame:
    """Camera frame ``index``: RGB image (H, W, 3) uint8 and the synchronised ego state."""

    index: int
    t_ns: int
    image: np.ndarray
    state: EgoState


def frame_rate_hz(t_ns: np.ndarray, default: float) -> float:
    """Frames per second of timestamps ``t_ns`` (N,) ns: 1 / their median spacing (robust to dropped frames);
    ``default`` with fewer than two, or no spacing."""
    dt = np.diff(np.asarray(t_ns, np.int64))
    step = float(np.median(dt)) if len(dt) else 0.0
    return 1e9 / step if step > 0 else float(default)


class FrameIndex:
    """Random and sequential access to the camera frames of a :class:`~mimic_core.io.log.Log`."""

    def __init__(self, log: Log, channel: ChannelInfo) -> None:
        self._log = log
        self._file = log.file
        self.channel = channel
        self._schema = channel.schema_name
        # Only the message index: nothing is decompressed here. A frame's chunk is CRC-checked when first
        # read; a frame in a chunk that fails it is never served (FrameIndexError; iteration skips it).
        # Frame numbers come from the index as opened, so they do not depend on which chunks were read
        # (and found bad) before: frame k is the same message in every run.
        ix = self._file.opened_channel_index(channel.id)
        self.t_ns = ix.log_time.copy()
        self._chunk, self._offset = ix.chunk.copy(), ix.offset.copy()

    @cached_property
    def states(self) -> dict[str, np.ndarray]:
        """The ego state of every frame (columns of :class:`EgoState`, each (F,)), interpolated from the
        trajectory at the image times. Computed on first use: the trajectory decodes every state message."""
        log, trajectory = self._log, self._log.trajectory
        states = trajectory.states_at(self.t_ns)
        if len(self.t_ns) and len(trajectory) and not states["valid"].all():
            bad = int((~states["valid"]).sum())
            log._report(
                Issue(
                    "state_unsynced",
                    f"{log.path}: {bad} of {len(self.t_ns)} camera frames have no "
                    "ego state (outside the trajectory or in a time gap); their state is flagged invalid",
                )
            )
        return states

    def __len__(self) -> int:
        return len(self.t_ns)

    def _k(self, k: int) -> int:
        n = len(self.t_ns)
        k = int(k)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise FrameIndexError(f"{self._log.path}: frame {k} out of range (the log has {n} frames)")
        return k

    # -- lookups ------------------------------------------------------------------
    def index_at(self, t_ns: int) -> int:
        """The frame nearest to ``t_ns``."""
        if not len(self.t_ns):
            raise FrameIndexError(f"{self._log.path}: the camera stream is empty")
        j = int(np.searchsorted(self.t_ns, t_ns))
        if j == 0:
            return 0
        if j == len(self.t_ns):
            return j - 1
        return j if self.t_ns[j] - t_ns < t_ns - self.t_ns[j - 1] else j - 1

    def indices_between(self, start_ns: int | None, end_ns: int | None) -> np.ndarray:
        """Indices of the frames with start_ns <= t < end_ns."""
        lo = 0 if start_ns is None else int(np.searchsorted(self.t_ns, start_ns, "left"))
        hi = len(self.t_ns) if end_ns is None else int(np.searchsorted(self.t_ns, end_ns, "left"))
        return np.arange(lo, max(lo, hi))

    # -- content ------------------------------------------------------------------
    def _decoded(self, k: int) -> Any:
        m = self._file.read_at(
            int(self._chunk[k]), int(self._offset[k]), channel_id=self.channel.id, log_time=int(self.t_ns[k])
        )
        if m is None:
            raise FrameIndexError(f"{self._log.path}: frame {k} is in a damaged chunk")
        msg = self._log.decode(self.channel, m.data)
        if msg is None:
            raise FrameIndexError(f"{self._log.path}: frame {k} does not decode")
        return msg

    def encoded(self, k: int) -> EncodedImage:
        """Frame k's compressed bytes as stored (for pass-through, no re-encoding)."""
        k = self._k(k)
        payload = adapters.image_payload(self._schema, self._decoded(k))
        if payload[0] != "compressed":
            raise FrameIndexError(f"{self._log.path}: topic {self.channel.topic} holds raw images, not compressed")
        _, fmt, data = payload
        return EncodedImage(int(self.t_ns[k]), fmt, bytes(data))

    def image(self, k: int) -> np.ndarray:
        """Frame k decoded: (H, W, 3) uint8 RGB."""
        k = self._k(k)
        return self._to_rgb(adapters.image_payload(self._schema, self._decoded(k)), k)

    def _to_rgb(self, payload: adapters.ImagePayload, k: int) -> np.ndarray:
        if payload[0] == "compressed":
            import cv2  # here, not at the top: reading a log without decoding frames does not need OpenCV

            _, fmt, encoded = payload
            buf = np.frombuffer(encoded, np.uint8)
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR_RGB)
            if img is None:
                raise FrameIndexError(f"{self._log.path}: frame {k} ({fmt or 'unknown format'}) does not decode")
            return img
        w, h, enc, step, data = payload[1]
        arr = adapters.raw_to_array(w, h, enc, step, data)
        if arr.ndim == 2:
            arr = np.repeat(arr[..., None], 3, axis=2) if arr.dtype == np.uint8 else arr
        return arr[..., :3]

    def state(self, k: int) -> EgoState:
        """The ego state synchronised to frame k's timestamp."""
        k = self._k(k)
        s = self.states
        return EgoState(
            int(self.t_ns[k]),
            *(float(s[c][k]) for c in ("x", "y", "z", "yaw", "v", "w", "lat", "lon", "gps_e", "gps_n")),
            bool(s["valid"][k]),
        )

    def __getitem__(self, k: int) -> Frame:
        k = self._k(k)
        return Frame(k, int(self.t_ns[k]), self.image(k), self.state(k))

    def at_time(self, t_ns: int) -> Frame:
        """The frame nearest to ``t_ns``."""
        return self[self.index_at(t_ns)]

    def __iter__(self) -> Iterator[Frame]:
        for k in range(len(self)):
            try:
                yield self[k]
            except FrameIndexError:
                continue  # damaged frames were reported when their chunk was dropped

    def between(self, start_ns: int | None, end_ns: int | None) -> Iterator[Frame]:
        """Yield the frames with start_ns <= t < end_ns, in order."""
        for k in self.indices_between(start_ns, end_ns):
            yield self[int(k)]

    # -- depth and semantics ----------------------------------------------------------
    def aux_image(self, role: str, k: int) -> np.ndarray | None:
        """Frame k's depth ((H, W) float32 metres, 0 = unknown) or semantic ((H, W) uint8) image, if the log has one."""
        k = self._k(k)
        ch = self._log.role_channel(role)
        if ch is None or not ch.decodable:
            return None
        # Looked up afresh each time: a chunk found bad later drops out of the index.
        ix = self._file.channel_index(ch.id)
        times = ix.log_time
        if not len(times):
            return None
        t = int(self.t_ns[k])
        j = min(int(np.searchsorted(times, t)), len(times) - 1)  # (np.clip on a scalar costs more than the read)
        if j > 0 and abs(int(times[j - 1]) - t) < abs(int(times[j]) - t):
            j -= 1
        if abs(int(times[j]) - t) > AUX_MATCH_NS:
            return None
        m = self._file.read_at(int(ix.chunk[j]), int(ix.offset[j]), channel_id=ch.id, log_time=int(times[j]))
        if m is None:
            return None
        msg = self._log.decode(ch, m.data)
        if msg is None:
            return None
        payload = adapters.image_payload(ch.schema_name, msg)
        if payload[0] == "compressed":
            import cv2

            return cv2.imdecode(np.frombuffer(payload[2], np.uint8), cv2.IMREAD_UNCHANGED)
        w, h, enc, step, data = payload[1]
        arr = adapters.raw_to_array(w, h, enc, step, data)
        if role == "depth" and arr.dtype == np.uint16:  # 16UC1 depth is millimetres by ROS convention
            arr = arr.astype(np.float32) / 1000.0
        return arr

    def depth(self, k: int) -> np.ndarray | None:
        return self.aux_image("depth", k)

    def semantic(self, k: int) -> np.ndarray | None:
        return self.aux_image("semantic", k)
