"""Writing robot logs as MCAP, in the Foxglove protobuf or the ROS 2 layout.

The simulator and the tests write through :class:`LogWriter`; both layouts
carry the same content (see :mod:`mimic_core.io.layout`). The file is written
atomically (:mod:`mimic_core.io.atomic`: a hidden temporary file renamed on a
clean close), so an interrupted run never leaves a file that looks complete.

Messages are grouped into chunks by kind: camera frames, depth images,
semantic images and everything else (state: odometry, GPS, calibration,
JSON) each fill chunks of their own. A reader that wants the trajectory then
decompresses only the small state chunks, and a frame read decompresses only
camera data. (MCAP allows chunks to overlap in time; every reader that uses
the index, this one and the official ones, returns messages in time order.)
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from mimic_core.errors import ConfigError, check_shape
from mimic_core.io.atomic import AtomicPath
from mimic_core.io.layout import (
    BODY_FRAME_ID,
    CAMERA_FRAME_ID,
    LAYOUTS,
    ROS2_MSGDEFS,
    TOPICS,
    WORLD_FRAME_ID,
    camera_topics,
)

if TYPE_CHECKING:
    from mimic_core.geometry import Camera

#: a chunk group is written out at least this often (log time)
GROUP_SPAN_NS = 10_000_000_000

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def _yaw_quat_xyzw(yaw: float) -> tuple[float, float, float, float]:
    # numpy, not math: a NaN or infinite yaw (tests write bad samples on purpose) gives NaN, not an error
    return (0.0, 0.0, float(np.sin(yaw / 2.0)), float(np.cos(yaw / 2.0)))


def _calibration_arrays(camera) -> tuple[str, list[float], list[float], list[float], list[float]]:
    """(distortion model name, D, K, R, P) as both Foxglove and ROS use them."""
    K = np.asarray(camera.K, dtype=np.float64)
    P = np.zeros((3, 4))
    P[:, :3] = K
    model = getattr(camera, "model", "pinhole")
    name = "kannala_brandt" if model == "kannala_brandt" else "plumb_bob"
    return (
        name,
        [float(v) for v in np.asarray(camera.distortion).ravel()],
        [float(v) for v in K.ravel()],
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        [float(v) for v in P.ravel()],
    )


class LogWriter:
    """Write one robot log.

    Example::

        with LogWriter("out.mcap", layout="ros2") as w:
            w.write_calibration(t0, coco_front_camera())
            w.write_image(t0, jpeg_bytes)
            w.write_odometry(t0, x=0.0, y=0.0, yaw=0.0, v=1.2, w=0.0)

    Times are integer nanoseconds since the Unix epoch (``t_ns``); positions
    are metres in the world (ENU) frame, yaw radians counter-clockwise from +x.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        layout: str = "protobuf",
        *,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        profile: str | None = None,
        group_chunks: bool = True,
    ):
        if layout not in LAYOUTS:
            raise ConfigError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if compression not in _COMPRESSION:
            raise ConfigError(f"compression must be one of {tuple(_COMPRESSION)}, got {compression!r}")
        self.path = Path(path)
        self.layout = layout
        self.topics = dict(TOPICS[layout])
        self._out = AtomicPath(self.path)
        self._file = open(self._out.tmp, "wb")  # noqa: SIM115 - written until close(), which closes it
        self._mcap = McapWriter(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._mcap.start(
            profile=profile if profile is not None else ("ros2" if layout == "ros2" else ""), library="mimic-toolkit"
        )
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}
        self._closed = False
        self._chunk_size = int(chunk_size)
        self._group_chunks = bool(group_chunks)
        self._media = {self.topics[r]: r for r in ("camera", "depth", "semantic")}
        self._group_of = lambda topic: self._media.get(topic, "state")
        self._pending: dict[str, list] = {}  # group -> [(channel id, t_ns, data)]
        self._pending_bytes: dict[str, int] = {}

    # -- plumbing -----------------------------------------------------------
    def _channel(self, topic: str, schema_name: str) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        if self.layout == "ros2" and schema_name in ROS2_MSGDEFS:
            sid = self._schema(schema_name, "ros2msg", ROS2_MSGDEFS[schema_name].encode())
            encoding = "cdr"
        else:
            sid = self._schema_protobuf(schema_name)
            encoding = "protobuf"
        cid = self._mcap.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
        self._channels[topic] = cid
        return cid

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._mcap.register_schema(name=name, encoding=encoding, data=data)
            self._schemas[name] = sid
        return sid

    def _schema_protobuf(self, name: str) -> int:
        from mcap_protobuf.schema import build_file_descriptor_set

        cls = _foxglove_class(name)
        return self._schema(name, "protobuf", build_file_descriptor_set(cls).SerializeToString())

    def _write(self, topic: str, schema_name: str, t_ns: int, message: Any) -> None:
        cid = self._channel(topic, schema_name)
        if self.layout == "ros2" and schema_name in ROS2_MSGDEFS:
            enc = self._encoders.get(schema_name)
            if enc is None:
                from mcap_ros2._dynamic import serialize_dynamic

                enc = serialize_dynamic(schema_name, ROS2_MSGDEFS[schema_name])[schema_name]
                self._encoders[schema_name] = enc
            data = enc(message)
        else:
            data = message.SerializeToString()
        self._add(topic, cid, int(t_ns), data)

    def _add(self, topic: str, cid: int, t_ns: int, data: bytes) -> None:
        if not self._group_chunks:
            self._mcap.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, sequence=0, data=data)
            return
        group = self._group_of(topic)
        self._pending.setdefault(group, []).append((cid, t_ns, data))
        size = self._pending_bytes.get(group, 0) + len(data) + 31  # record header + message fields
        self._pending_bytes[group] = size
        # Bounded in size and in time: a crash loses at most ~GROUP_SPAN_NS of buffered state.
        if size >= self._chunk_size or t_ns - self._pending[group][0][1] >= GROUP_SPAN_NS:
            self._flush_group(group)

    def _flush_group(self, group: str) -> None:
        """Write one group's pending messages as chunk(s) of their own."""
        msgs = self._pending.pop(group, [])
        self._pending_bytes.pop(group, None)
        if not msgs:
            return
        self._mcap.flush()  # ends the chunk in progress (another group's), if any
        for cid, t, data in msgs:
            self._mcap.add_message(channel_id=cid, log_time=t, publish_time=t, sequence=0, data=data)
        self._mcap.flush()

    @staticmethod
    def _stamp_pb(t_ns: int):
        from google.protobuf.timestamp_pb2 import Timestamp

        return Timestamp(seconds=int(t_ns) // 1_000_000_000, nanos=int(t_ns) % 1_000_000_000)

    @staticmethod
    def _header_ros(t_ns: int, frame_id: str) -> dict:
        return {
            "stamp": {"sec": int(t_ns) // 1_000_000_000, "nanosec": int(t_ns) % 1_000_000_000},
            "frame_id": frame_id,
        }

    # -- content ------------------------------------------------------------
    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """A metadata record (string to string map: keys and values are written as ``str()`` of them), e.g. robot
        and camera mounting."""
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(
        self, name: str, data: bytes, media_type: str = "application/octet-stream", t_ns: int = 0
    ) -> None:
        """An attachment (e.g. a serialised scene description)."""
        self._mcap.add_attachment(
            create_time=int(t_ns), log_time=int(t_ns), name=name, media_type=media_type, data=bytes(data)
        )

    def _camera(self, name: str) -> tuple[str, str, str]:
        """Camera ``name``'s image topic, calibration topic and frame id (the front's: the layout's own)."""
        if name == "front":
            return self.topics["camera"], self.topics["calibration"], CAMERA_FRAME_ID
        image, calibration, frame_id = camera_topics(self.layout, name)
        self._media.setdefault(image, f"camera:{name}")  # each camera's frames fill chunks of their own
        return image, calibration, frame_id

    def write_image(self, t_ns: int, jpeg: bytes, fmt: str = "jpeg", camera: str = "front") -> None:
        """One compressed camera frame (JPEG bytes as encoded, not re-encoded) of camera ``camera`` (topics:
        :func:`~mimic_core.io.layout.camera_topics`)."""
        topic, _, frame_id = self._camera(camera)
        if self.layout == "ros2":
            self._write(
                topic,
                "sensor_msgs/msg/CompressedImage",
                t_ns,
                {"header": self._header_ros(t_ns, frame_id), "format": fmt, "data": bytes(jpeg)},
            )
        else:
            cls = _foxglove_class("foxglove.CompressedImage")
            self._write(
                topic,
                "foxglove.CompressedImage",
                t_ns,
                cls(timestamp=self._stamp_pb(t_ns), frame_id=frame_id, data=bytes(jpeg), format=fmt),
            )

    def write_calibration(self, t_ns: int, camera: Camera, name: str = "front") -> None:
        """Camera ``name``'s calibration (Kannala-Brandt fisheye or plumb-bob pinhole)."""
        _, topic, frame_id = self._camera(name)
        model_name, D, K, R, P = _calibration_arrays(camera)
        if self.layout == "ros2":
            ros_name = "equidistant" if model_name == "kannala_brandt" else "plumb_bob"
            self._write(
                topic,
                "sensor_msgs/msg/CameraInfo",
                t_ns,
                {
                    "header": self._header_ros(t_ns, frame_id),
                    "height": int(camera.height),
                    "width": int(camera.width),
                    "distortion_model": ros_name,
                    "d": D,
                    "k": K,
                    "r": R,
                    "p": P,
                    "binning_x": 0,
                    "binning_y": 0,
                    "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
                },
            )
        else:
            cls = _foxglove_class("foxglove.CameraCalibration")
            self._write(
                topic,
                "foxglove.CameraCalibration",
                t_ns,
                cls(
                    timestamp=self._stamp_pb(t_ns),
                    frame_id=frame_id,
                    width=int(camera.width),
                    height=int(camera.height),
                    distortion_model=model_name,
                    D=D,
                    K=K,
                    R=R,
                    P=P,
                ),
            )

    def _write_raw_image(self, role: str, t_ns: int, array: np.ndarray, encoding: str) -> None:
        array = np.ascontiguousarray(array)
        h, w = array.shape[:2]
        step = w * array.dtype.itemsize
        topic = self.topics[role]
        if self.layout == "ros2":
            self._write(
                topic,
                "sensor_msgs/msg/Image",
                t_ns,
                {
                    "header": self._header_ros(t_ns, CAMERA_FRAME_ID),
                    "height": h,
                    "width": w,
                    "encoding": encoding,
                    "is_bigendian": 0,
                    "step": step,
                    "data": array.tobytes(),
                },
            )
        else:
            cls = _foxglove_class("foxglove.RawImage")
            self._write(
                topic,
                "foxglove.RawImage",
                t_ns,
                cls(
                    timestamp=self._stamp_pb(t_ns),
                    frame_id=CAMERA_FRAME_ID,
                    width=w,
                    height=h,
                    encoding=encoding,
                    step=step,
                    data=array.tobytes(),
                ),
            )

    def write_depth(self, t_ns: int, depth_m: np.ndarray, encoding: str = "16UC1") -> None:
        """Metric depth along the optical axis: (H, W) float metres, 0 = unknown.

        Stored as ``16UC1`` millimetres by default (the ROS convention; a
        quarter of the float size and it compresses well), depths beyond
        65.535 m becoming unknown; ``encoding="32FC1"`` keeps float32 metres.
        """
        check_shape("depth_m", depth_m, (None, None))
        d = np.asarray(depth_m, dtype=np.float32)
        if encoding == "16UC1":
            mm = np.where(np.isfinite(d) & (d > 0) & (d < 65.5355), np.rint(d * 1000.0), 0.0)
            self._write_raw_image("depth", t_ns, mm.astype("<u2"), "16UC1")
        elif encoding == "32FC1":
            self._write_raw_image("depth", t_ns, np.where(np.isfinite(d), d, 0.0).astype("<f4"), "32FC1")
        else:
            raise ConfigError(f"depth encoding must be '16UC1' or '32FC1', got {encoding!r}")

    def write_semantic(self, t_ns: int, labels: np.ndarray) -> None:
        """Semantic classes: (H, W) uint8 Coco class ids."""
        check_shape("labels", labels, (None, None))
        self._write_raw_image("semantic", t_ns, np.asarray(labels, dtype=np.uint8), "mono8")

    def write_odometry(self, t_ns: int, x: float, y: float, yaw: float, v: float, w: float, z: float = 0.0) -> None:
        """Planar robot state: position (m, world), yaw (rad), forward speed v (m/s), yaw rate w (rad/s)."""
        qx, qy, qz, qw = _yaw_quat_xyzw(float(yaw))
        topic = self.topics["odometry"]
        if self.layout == "ros2":
            self._write(
                topic,
                "nav_msgs/msg/Odometry",
                t_ns,
                {
                    "header": self._header_ros(t_ns, WORLD_FRAME_ID),
                    "child_frame_id": BODY_FRAME_ID,
                    "pose": {
                        "pose": {
                            "position": {"x": float(x), "y": float(y), "z": float(z)},
                            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
                        },
                        "covariance": [0.0] * 36,
                    },
                    "twist": {
                        "twist": {
                            "linear": {"x": float(v), "y": 0.0, "z": 0.0},
                            "angular": {"x": 0.0, "y": 0.0, "z": float(w)},
                        },
                        "covariance": [0.0] * 36,
                    },
                },
            )
        else:
            Odometry = _foxglove_class("foxglove.Odometry")
            self._write(
                topic,
                "foxglove.Odometry",
                t_ns,
                Odometry(
                    timestamp=self._stamp_pb(t_ns),
                    frame_id=WORLD_FRAME_ID,
                    body_frame_id=BODY_FRAME_ID,
                    pose={
                        "position": {"x": float(x), "y": float(y), "z": float(z)},
                        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
                    },
                    linear_velocity={"x": float(v), "y": 0.0, "z": 0.0},
                    angular_velocity={"x": 0.0, "y": 0.0, "z": float(w)},
                ),
            )

    def write_gps(self, t_ns: int, lat_deg: float, lon_deg: float, alt_m: float, std_m: float) -> None:
        """A GPS fix (WGS84 degrees, metres) with its horizontal standard deviation (m)."""
        var = float(std_m) ** 2
        cov = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var]
        topic = self.topics["gps"]
        if self.layout == "ros2":
            self._write(
                topic,
                "sensor_msgs/msg/NavSatFix",
                t_ns,
                {
                    "header": self._header_ros(t_ns, "gps"),
                    "status": {"status": 0, "service": 1},
                    "latitude": float(lat_deg),
                    "longitude": float(lon_deg),
                    "altitude": float(alt_m),
                    "position_covariance": cov,
                    "position_covariance_type": 2,
                },
            )
        else:
            cls = _foxglove_class("foxglove.LocationFix")
            self._write(
                topic,
                "foxglove.LocationFix",
                t_ns,
                cls(
                    timestamp=self._stamp_pb(t_ns),
                    frame_id="gps",
                    latitude=float(lat_deg),
                    longitude=float(lon_deg),
                    altitude=float(alt_m),
                    position_covariance=cov,
                    position_covariance_type=2,
                ),
            )

    def write_json(self, topic: str, t_ns: int, obj: dict, schema_name: str, schema: dict | None = None) -> None:
        """A JSON message (``json`` encoding, ``jsonschema`` schema) on any topic."""
        cid = self._channels.get(topic)
        if cid is None:
            body = json.dumps(schema if schema is not None else {"type": "object"}).encode()
            sid = self._schema(schema_name, "jsonschema", body)
            cid = self._mcap.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = cid
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        self._add(topic, cid, int(t_ns), data)

    # -- lifecycle ------------------------------------------------------------
    def close(self) -> None:
        """Finish the file (summary, footer) and move it into place."""
        if self._closed:
            return
        self._closed = True
        for group in sorted(self._pending, key=lambda g: self._pending[g][0][1]):
            self._flush_group(group)
        self._mcap.finish()
        self._file.close()
        self._out.commit()

    def abort(self) -> None:
        """Drop the partial file (used when writing fails)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._file.close()
        finally:
            self._out.discard()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _foxglove_class(name: str):
    """The generated protobuf class of a ``foxglove.*`` schema name."""
    short = name.split(".", 1)[1]
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return getattr(module, short)
