"""`open_log`: one robot log, whatever wrote it.

A :class:`Log` knows its channels (schema, encoding, count, rate, whether the
toolkit can decode them), the role each topic plays, its metadata, the ego
trajectory, the camera calibration and mounting, and a frame index over the
camera stream. Everything recovered from (damage, defaults, bad samples) is in
``log.issues`` and issued once as a :class:`~mimic_core.errors.LogWarning`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.records import Schema

from mimic_core.errors import ConfigError, Issue, LogWarning, NoCameraError
from mimic_core.geometry import Camera, CameraMount, coco_front_camera
from mimic_core.io import adapters
from mimic_core.io.decoding import Decoders
from mimic_core.io.mcap_file import McapFile
from mimic_core.io.roles import SIDES, CameraStream, TopicInfo, detect_cameras, detect_roles
from mimic_core.io.trajectory import EgoTrajectory, SegmentRule, build_trajectory

if TYPE_CHECKING:
    import polars as pl

    from mimic_core.io.frames import FrameIndex


@dataclass(frozen=True)
class ChannelInfo:
    """One topic of the log. Rates in Hz, times in ns since the epoch."""

    id: int
    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int
    start_ns: int | None
    end_ns: int | None
    decodable: bool
    problem: str | None = None

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the channel's own time span (0 with fewer than 2 messages)."""
        if self.message_count < 2 or self.start_ns is None or not self.end_ns or self.end_ns <= self.start_ns:
            return 0.0
        return (self.message_count - 1) / ((self.end_ns - self.start_ns) / 1e9)


def open_log(
    path: str | os.PathLike, roles: dict[str, str] | None = None, *, camera: str | None = None, chunk_cache: int = 8
) -> Log:
    """Open an MCAP log. ``roles`` overrides detected topic roles, e.g. ``{"camera": "/cam"}``; ``camera`` selects
    the camera (a name of ``log.cameras``, e.g. ``"left"``) whose topics play the camera and calibration roles."""
    return Log(path, roles=roles, camera=camera, chunk_cache=chunk_cache)


class Log:
    """An open robot log (see module docstring). Use as a context manager or call ``close()``."""

    def __init__(
        self,
        path: str | os.PathLike,
        roles: dict[str, str] | None = None,
        *,
        camera: str | None = None,
        chunk_cache: int = 8,
    ) -> None:
        self.path = Path(path)
        self.issues: list[Issue] = []
        self.file = McapFile(self.path, chunk_cache=chunk_cache, on_issue=self._report)
        self._decoders = Decoders()
        self.channels: list[ChannelInfo] = []
        for ch in sorted(self.file.channels.values(), key=lambda c: c.topic):
            sch = self.file.schemas.get(ch.schema_id)
            schema = Schema(id=sch.id, name=sch.name, encoding=sch.encoding, data=sch.data) if sch else None
            decoder = self._decoders.for_channel(ch.id, ch.message_encoding, schema)
            ix = self.file.channel_index(ch.id)
            n = len(ix.log_time)
            info = ChannelInfo(
                id=ch.id,
                topic=ch.topic,
                schema_name=sch.name if sch else "",
                schema_encoding=sch.encoding if sch else "",
                message_encoding=ch.message_encoding,
                message_count=n,
                start_ns=int(ix.log_time[0]) if n else None,
                end_ns=int(ix.log_time[-1]) if n else None,
                decodable=decoder is not None,
                problem=self._decoders.problems.get(ch.id),
            )
            self.channels.append(info)
            if decoder is None:
                self._report(
                    Issue(
                        "undecodable_topic",
                        f"{self.path}: topic {ch.topic} cannot be decoded ({info.problem}); listed, not read",
                    )
                )
        self._by_topic = {c.topic: c for c in self.channels}
        infos = [TopicInfo(c.topic, c.schema_name, c.message_count, c.decodable) for c in self.channels]
        self.cameras: list[CameraStream] = detect_cameras(infos)
        try:
            self.roles = detect_roles(infos, roles, camera)
        except ConfigError as e:
            self.file.close()
            raise ConfigError(f"{self.path}: {e}") from None
        self._default_camera = detect_roles(infos).get("camera") if camera is not None else self.roles.get("camera")
        self._decode_failures: dict[str, int] = {}
        self._prefetch: set[str] = set()
        self._stash: dict[str, list[tuple[int, Any]]] = {}
        self._row_failures: set[tuple[int, str]] = set()

    # -- plumbing ---------------------------------------------------------------
    def _report(self, issue: Issue) -> None:
        self.issues.append(issue)
        warnings.warn(LogWarning(issue.message), stacklevel=3)

    def _first_row_failure(self, channel_id: int, kind: str) -> bool:
        """Whether this is the first unusable pose or GPS message met on the channel (reported once per log,
        however many windows of the log are read)."""
        first = (channel_id, kind) not in self._row_failures
        self._row_failures.add((channel_id, kind))
        return first

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Log:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Log({str(self.path)!r}, {len(self.channels)} channels, {self.duration_s:.1f} s)"

    # -- summary --------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.path.name

    @property
    def metadata(self) -> dict[str, dict[str, str]]:
        return self.file.metadata

    @property
    def start_ns(self) -> int | None:
        starts = [c.start_ns for c in self.channels if c.start_ns is not None]
        return min(starts) if starts else None

    @property
    def end_ns(self) -> int | None:
        ends = [c.end_ns for c in self.channels if c.end_ns is not None]
        return max(ends) if ends else None

    @property
    def duration_s(self) -> float:
        start, end = self.start_ns, self.end_ns
        if start is None or end is None:
            return 0.0
        return (end - start) / 1e9

    @property
    def message_count(self) -> int:
        return sum(c.message_count for c in self.channels)

    def channel(self, topic: str) -> ChannelInfo:

        try:
            return self._by_topic[topic]
        except KeyError:
            raise ConfigError(f"{self.path}: no topic {topic!r}") from None

    def role_channel(self, role: str) -> ChannelInfo | None:
        topic = self.roles.get(role)
        return self._by_topic[topic] if topic else None

    @property
    def has_camera(self) -> bool:
        return "camera" in self.roles

    @property
    def camera_name(self) -> str | None:
        """The name of the selected camera (the one playing the ``camera`` role), None without one."""
        topic = self.roles.get("camera")
        return next((c.name for c in self.cameras if c.image == topic), None)

    @property
    def other_cameras(self) -> list[str]:
        """The names of the cameras other than the selected one, in ``cameras`` order."""
        return [c.name for c in self.cameras if c.image != self.roles.get("camera")]

    def camera_stream(self, name: str) -> CameraStream:
        """One camera of ``cameras`` by name; a ConfigError naming the cameras there are if there is none."""
        for c in self.cameras:
            if c.name == name:
                return c
        have = ", ".join(c.name for c in self.cameras) or "none"
        raise ConfigError(f"{self.path}: no camera {name!r} (cameras: {have})")

    # -- messages -------------------------------------------------------------------
    def _decoder(self, ch: ChannelInfo) -> Callable[[bytes], Any] | None:
        return self._decoders.get(ch.id)  # built for every channel when the log was opened

    def decode(self, ch: ChannelInfo, data: bytes | memoryview) -> Any:
        """Decode one message's bytes; None (counted and reported once) when it does not decode."""
        dec = self._decoder(ch)
        try:
            if dec is None:  # a channel without a decoder (reported when the log was opened)
                raise LookupError(self._decoders.problems.get(ch.id, "no decoder"))
            return dec(data if isinstance(data, bytes) else bytes(data))  # the decoders take bytes
        except Exception as e:
            n = self._decode_failures.get(ch.topic, 0)
            self._decode_failures[ch.topic] = n + 1
            if n == 0:
                self._report(
                    Issue(
                        "bad_message",
                        f"{self.path}: a message on {ch.topic} does not decode "
                        f"({type(e).__name__}: {e}); such messages are skipped",
                    )
                )
            return None

    def prefetch(self, *topics: str) -> None:
        """Decode these topics in the same pass as the trajectory (each chunk is decompressed once).

        Call before the first use of ``trajectory``; ``messages(topic)`` then serves them from memory.
        """
        for t in topics:
            if t in self._by_topic:
                self._prefetch.add(t)

    def messages(self, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[tuple[int, Any]]:
        """Yield (log_time_ns, decoded message) of one topic within [start_ns, end_ns)."""
        ch = self.channel(topic)
        if not ch.decodable:
            return
        if topic in self._stash:
            for t, msg in self._stash[topic]:
                if (start_ns is None or t >= start_ns) and (end_ns is None or t < end_ns):
                    yield t, msg
            return
        for m in self.file.iter_messages([ch.id], start_ns, end_ns):
            msg = self.decode(ch, m.data)
            if msg is not None:
                yield m.log_time, msg

    # -- state ----------------------------------------------------------------------
    @cached_property
    def trajectory(self) -> EgoTrajectory:
        """The cleaned ego trajectory (odometry, else GPS), with GPS in a local ENU frame."""
        extra = [self._by_topic[t] for t in sorted(self._prefetch)]
        stash: dict[str, list[tuple[int, Any]]] = {c.topic: [] for c in extra if c.decodable}
        pose_t, pose_rows, gps_t, gps_rows = self._state_rows(stash=stash)
        self._stash.update(stash)
        issues: list[Issue] = []
        traj = build_trajectory(
            pose_t,
            pose_rows,
            gps_t,
            gps_rows,
            source=str(self.path),
            enu_origin=self.enu_origin,
            issues=issues,
        )
        for issue in issues:
            self._report(issue)
        return traj

    def trajectory_between(
        self,
        start_ns: int | None,
        end_ns: int | None,
        *,
        enu_origin: tuple[float, float, float] | None = None,
        segments: SegmentRule | None = None,
        issues: list[Issue] | None = None,
    ) -> EgoTrajectory:
        """The trajectory of the state messages logged in [start_ns, end_ns) alone (None: open-ended),
        cleaned as :attr:`trajectory` is; nothing of it is kept on the log.

        For a log read a window at a time (:mod:`~mimic_core.io.windows`): ``enu_origin`` (default: the
        log's metadata, else the window's first fix) and ``segments`` (default: split at the window's own
        time gaps) make windows agree with each other; what cleaning finds goes to ``issues``, not to
        ``log.issues``.
        """
        pose_t, pose_rows, gps_t, gps_rows = self._state_rows(start_ns, end_ns)
        return build_trajectory(
            pose_t,
            pose_rows,
            gps_t,
            gps_rows,
            source=str(self.path),
            enu_origin=enu_origin or self.enu_origin,
            issues=issues if issues is not None else [],
            segments=segments,
        )

    def _state_rows(
        self,
        start_ns: int | None = None,
        end_ns: int | None = None,
        stash: dict[str, list[tuple[int, Any]]] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(pose times (N,), pose rows (N, 10), GPS times (M,), GPS rows (M, 4)) of the messages logged in
        [start_ns, end_ns), as read; with ``stash`` (topic -> list), those topics' decoded messages too."""
        odo = self.role_channel("odometry")
        gps = self.role_channel("gps")
        stash = stash if stash is not None else {}
        extra = [self._by_topic[t] for t in stash]
        wanted = {c.id: c for c in (odo, gps, *extra) if c is not None and c.decodable}
        poses = _Rows(self, odo, "pose", 10)
        fixes = _Rows(self, gps, "gps", 4)
        # Odometry and GPS of the Foxglove protobuf schemas: a chunk's messages at a time, straight into
        # columns (pbcolumns); the rest in one pass over the other topics, message by message.
        bulk = {rows.ch.id: rows for rows in (poses, fixes) if rows.ch is not None and rows.spec is not None}
        if odo is not None and gps is not None and odo.id == gps.id:
            bulk = {}
        bulk = {cid: rows for cid, rows in bulk.items() if wanted[cid].topic not in stash}
        for cid, data, t, starts, ends, leftovers in self.file.payload_spans(list(bulk), start_ns, end_ns):
            bulk[cid].add_spans(data, t, starts, ends)
            for m in leftovers:
                msg = self.decode(wanted[cid], m.data)
                if msg is not None:
                    bulk[cid].add_decoded(m.log_time, msg)
        others = [cid for cid in wanted if cid not in bulk]
        for m in self.file.iter_messages(others, start_ns, end_ns, view=True):
            ch = wanted[m.channel_id]
            msg = self.decode(ch, m.data)
            if msg is None:
                continue
            if ch.topic in stash:
                stash[ch.topic].append((m.log_time, msg))
            if ch is odo:
                poses.add_decoded(m.log_time, msg)
            if ch is gps:  # not elif: one topic may be given both roles (e.g. --role odometry=/gps/fix)
                fixes.add_decoded(m.log_time, msg)
        return (*poses.arrays(), *fixes.arrays())

    def trajectory_df(self) -> pl.DataFrame:
        """The ego trajectory as a polars DataFrame (columns: see ``TRAJECTORY_COLUMNS``)."""
        return self.trajectory.to_polars()

    @property
    def enu_origin(self) -> tuple[float, float, float] | None:
        """The local ENU origin given in the log's metadata (``origin_lat/lon/alt``), if any."""
        for rec in self.metadata.values():
            if "origin_lat" in rec and "origin_lon" in rec:
                try:
                    return float(rec["origin_lat"]), float(rec["origin_lon"]), float(rec.get("origin_alt", 0.0))
                except ValueError:
                    return None
        return None

    # -- camera -----------------------------------------------------------------------
    @cached_property
    def camera(self) -> Camera:
        """The camera model from the calibration topic, else the Coco fisheye default (with a warning)."""
        name = self.camera_name
        if name is not None and self.roles.get("camera") != self._default_camera:
            return self._camera_model(
                self.role_channel("calibration"), self._image_size, f"camera {name} has no calibration topic"
            )
        return self._camera_model(self.role_channel("calibration"), self._image_size)

    def camera_of(self, name: str) -> Camera:
        """The camera model of camera ``name`` (see ``cameras``): its calibration, else the Coco default."""
        stream = self.camera_stream(name)
        if stream.image == self.roles.get("camera"):
            return self.camera
        cached = self._cameras_read.get(name)
        if cached is None:
            cal = self._by_topic[stream.calibration] if stream.calibration else None
            cached = self._cameras_read[name] = self._camera_model(
                cal, lambda: self._image_size(name), f"camera {name} has no calibration topic"
            )
        return cached

    @cached_property
    def _cameras_read(self) -> dict[str, Camera]:
        return {}

    def _camera_model(
        self,
        cal: ChannelInfo | None,
        size: Callable[[], tuple[int, int]],
        problem: str = "the log has no calibration topic",
    ) -> Camera:
        if cal is not None:
            for _t, msg in self.messages(cal.topic):
                try:
                    return adapters.camera_from_calibration(msg)
                except (ValueError, TypeError) as e:
                    problem = f"calibration on {cal.topic} is unusable ({e})"
                    break
            else:
                problem = f"calibration topic {cal.topic} has no readable message"
        width, height = size()
        cam = coco_front_camera(width, height)
        self._report(
            Issue(
                "default_calibration",
                f"{self.path}: {problem}; using the default Coco fisheye "
                f"(Kannala-Brandt, fx=fy={cam.fx:.2f} at {width}x{height})",
            )
        )
        return cam

    def _image_size(self, name: str | None = None) -> tuple[int, int]:
        if self.has_camera:
            try:
                img = (self.frames if name is None else self.frames_of(name)).image(0)
                return int(img.shape[1]), int(img.shape[0])
            except Exception:  # noqa: BLE001 - fall back to the Coco size
                pass
        return 480, 270

    @cached_property
    def mount(self) -> CameraMount:
        """The camera mounting from metadata ``camera_mount`` (x, y, z, roll, pitch, yaw), else the Coco default.

        For a selected camera other than the default one: :meth:`mount_of` it."""
        name = self.camera_name
        if name is not None and self.roles.get("camera") != self._default_camera:
            return self.mount_of(name)
        return _mount_from(self.metadata.get("camera_mount")) or CameraMount()

    def mount_of(self, name: str) -> CameraMount:
        """Camera ``name``'s mounting: metadata ``camera_mount:NAME``, for the default camera ``camera_mount``;
        else the Coco default turned to the camera's side (left +90 degrees of yaw, right -90, rear 180)."""
        stream = self.camera_stream(name)
        found = _mount_from(self.metadata.get(f"camera_mount:{name}"))
        if found is None and stream.image == self._default_camera:
            found = _mount_from(self.metadata.get("camera_mount"))
        if found is not None:
            return found
        return CameraMount(yaw=SIDE_YAW.get(name, 0.0))

    def frames_of(self, name: str) -> FrameIndex:
        """The frame index over camera ``name``'s images (``frames`` for the selected one)."""
        from mimic_core.io.frames import FrameIndex

        stream = self.camera_stream(name)
        if stream.image == self.roles.get("camera"):
            return self.frames
        cached = self._frames_read.get(name)
        if cached is None:
            cached = self._frames_read[name] = FrameIndex(self, self._by_topic[stream.image])
        return cached

    @cached_property
    def _frames_read(self) -> dict[str, FrameIndex]:
        return {}

    @cached_property
    def frames(self) -> FrameIndex:
        """The frame index over the camera stream; raises NoCameraError when the log has none."""
        from mimic_core.io.frames import FrameIndex

        camera = self.role_channel("camera")
        if camera is None:  # the log has no camera role
            raise NoCameraError(self.path, "has no camera image topic")
        return FrameIndex(self, camera)


#: a side camera's yaw on the robot when its log records no mount (radians; positive looks left)
SIDE_YAW = dict(zip(SIDES, (0.0, np.pi / 2, -np.pi / 2, np.pi), strict=True))


def _mount_from(rec: dict[str, str] | None) -> CameraMount | None:
    if rec:
        try:
            return CameraMount(**{k: float(v) for k, v in rec.items() if k in ("x", "y", "z", "roll", "pitch", "yaw")})
        except (ValueError, TypeError):
            pass
    return None


#: Pose or GPS messages decoded together (:mod:`~mimic_core.io.pbcolumns`): about 1.5 MB of wire bytes held
WIRE_BATCH = 8192


class _Rows:
    """The pose rows (10 columns, see :data:`~mimic_core.io.adapters.POSE_FIELDS`) or GPS fixes (lat, lon, alt,
    std) of one channel: decoded messages one by one, Foxglove protobuf wire bytes a chunk at a time
    into columns (those that do not fit a layout are decoded one by one); in log-time order."""

    def __init__(self, log: Log, ch: ChannelInfo | None, kind: str, width: int) -> None:
        from mimic_core.io import pbcolumns

        self.log, self.ch, self.kind, self.width = log, ch, kind, width
        self.t: list[np.ndarray] = []
        self.rows: list[np.ndarray] = []
        self._one_t: list[int] = []
        self._one_rows: list[tuple[float, ...]] = []
        self.failures = 0
        self.spec = None
        self._layouts: dict = {}  # the layouts of this channel's messages found so far (pbcolumns)
        self._wire: list[np.ndarray] = []  # payloads waiting to be decoded, their lengths and log times
        self._wire_lengths: list[np.ndarray] = []
        self._wire_t: list[np.ndarray] = []
        self._pending = 0
        if ch is not None and ch.decodable and ch.message_encoding == "protobuf":
            self.spec = pbcolumns.SPECS.get(ch.schema_name)

    def add_spans(self, data: bytes, t: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> None:
        """Take the messages ``data[starts[i]:ends[i]]`` logged at ``t`` (a chunk's, see
        :meth:`~mimic_core.io.mcap_file.McapFile.payload_spans`); decoded :data:`WIRE_BATCH` at a time."""
        lengths = np.asarray(ends, np.int64) - np.asarray(starts, np.int64)
        total = int(lengths.sum())
        first = np.cumsum(lengths) - lengths  # where each payload starts in the copy
        gather = np.repeat(np.asarray(starts, np.int64) - first, lengths) + np.arange(total)
        self._wire.append(np.frombuffer(data, np.uint8)[gather])  # the payloads, copied out of the chunk
        self._wire_lengths.append(lengths)
        self._wire_t.append(np.asarray(t, np.int64))
        self._pending += len(lengths)
        if self._pending >= WIRE_BATCH:
            self._decode_wire()

    def _decode_wire(self) -> None:
        from mimic_core.io import pbcolumns

        if not self._pending:
            return
        buf = np.concatenate(self._wire).tobytes()
        lengths = np.concatenate(self._wire_lengths)
        t = np.concatenate(self._wire_t)
        self._wire, self._wire_lengths, self._wire_t, self._pending = [], [], [], 0
        ends = np.cumsum(lengths)
        starts = ends - lengths
        assert self.spec is not None and self.ch is not None  # only batched channels have wire bytes
        cols, done = pbcolumns.decode_spans(buf, starts, ends, self.spec, self._layouts)
        if self.kind == "pose":
            rows = np.column_stack([cols[k] for k in adapters.POSE_FIELDS])
        else:
            std = np.sqrt(np.maximum(0.0, (cols["cov0"] + cols["cov4"]) / 2.0))  # NaN where there is none
            rows = np.column_stack([cols["lat"], cols["lon"], cols["alt"], std])
        self.t.append(t[done])
        self.rows.append(rows[done])
        for i in np.flatnonzero(~done).tolist():  # the ordinary way (and damage reported as before)
            msg = self.log.decode(self.ch, buf[int(starts[i]) : int(ends[i])])
            if msg is not None:
                self.add_decoded(int(t[i]), msg)

    def add_decoded(self, t: int, msg: Any) -> None:
        ch, log = self.ch, self.log
        assert ch is not None  # messages come only from this channel
        if self.kind == "pose":
            try:
                rows = adapters.pose_rows(ch.schema_name, msg)
            except (TypeError, ValueError, AttributeError) as e:  # a field that is not a number: damage
                if not self.failures and log._first_row_failure(ch.id, "pose"):
                    log._report(
                        Issue(
                            "bad_message",
                            f"{log.path}: a message on {ch.topic} is not a usable "
                            f"pose ({type(e).__name__}: {e}); such messages are skipped",
                        )
                    )
                self.failures += 1
                return
            for row in rows:
                self._one_t.append(t)
                self._one_rows.append(row)
            return
        try:
            fix = adapters.gps_row(ch.schema_name, msg)
        except (TypeError, ValueError) as e:  # e.g. --role gps= a topic that holds no fixes
            if not self.failures and log._first_row_failure(ch.id, "gps"):
                log._report(
                    Issue(
                        "bad_message",
                        f"{log.path}: a message on {ch.topic} is not a GPS fix "
                        f"({type(e).__name__}: {e}); such messages are skipped",
                    )
                )
            self.failures += 1
            return
        if fix is not None:
            self._one_t.append(t)
            self._one_rows.append(fix)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) int64 log times and (N, width) float64 rows, in log-time order."""
        self._decode_wire()
        t = [*self.t, np.asarray(self._one_t, np.int64)]
        rows = [*self.rows, np.asarray(self._one_rows, np.float64).reshape(-1, self.width)]
        tt, rr = np.concatenate(t), np.concatenate(rows)
        if len(tt) and (np.diff(tt) < 0).any():  # decoded both ways, or chunks out of order: back in time order
            order = np.argsort(tt, kind="stable")
            tt, rr = tt[order], rr[order]
        return tt, rr
