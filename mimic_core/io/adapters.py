"""Turn decoded messages of the supported schemas into plain numbers.

Decoded messages are protobuf objects, ROS 2 dynamic objects or JSON dicts;
``_get`` reads a field from any of them so that each schema family needs one
adapter, not one per encoding.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from mimic_core.geometry import Camera, KannalaBrandtCamera, PinholeCamera

if TYPE_CHECKING:
    import numpy.typing as npt

#: a raw image: (width, height, encoding, step, pixel bytes)
RawImage = tuple[int, int, str, int, bytes]
#: what :func:`image_payload` gives: ``("compressed", format, bytes)`` or ``("raw", RawImage)``
ImagePayload = tuple[Literal["compressed"], str, bytes] | tuple[Literal["raw"], RawImage]


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if isinstance(obj, dict):
        return obj.get(name, default)
    return getattr(obj, name, default)


def stamp_ns(msg: Any) -> int | None:
    """The message's own timestamp (foxglove ``timestamp`` or ROS ``header.stamp``), if any."""
    ts = _get(msg, "timestamp")
    if ts is not None and hasattr(ts, "seconds"):
        return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)
    header = _get(msg, "header")
    if header is not None:
        st = _get(header, "stamp")
        if st is not None:
            return int(_get(st, "sec", 0)) * 1_000_000_000 + int(_get(st, "nanosec", _get(st, "nsec", 0)))
    return None


def frame_id(msg: Any) -> str | None:
    """The message's own frame id (foxglove ``frame_id`` or ROS ``header.frame_id``), if it names one."""
    fid = _get(msg, "frame_id")
    if not fid:
        header = _get(msg, "header")
        fid = _get(header, "frame_id") if header is not None else None
    return str(fid) if fid else None


def pose_frame_ids(schema_name: str, msg: Any) -> tuple[str | None, str | None]:
    """(world frame, body frame) a pose-like message names, each None where it names none."""
    if schema_name == "foxglove.Odometry":
        return frame_id(msg), _get(msg, "body_frame_id") or None
    if schema_name.startswith("nav_msgs"):
        return frame_id(msg), _get(msg, "child_frame_id") or None
    if schema_name in ("foxglove.FrameTransform", "foxglove.FrameTransforms", "tf2_msgs/msg/TFMessage"):
        items = [msg] if schema_name == "foxglove.FrameTransform" else list(_get(msg, "transforms", []))
        for t in items:
            child = _get(t, "child_frame_id")
            if str(child) in BODY_FRAMES:
                return (_get(t, "parent_frame_id") or frame_id(t) or None), str(child)
        return None, None
    return frame_id(msg), None


def _xyz(v: Any) -> tuple[float, float, float]:
    return float(_get(v, "x", 0.0)), float(_get(v, "y", 0.0)), float(_get(v, "z", 0.0))


def _quat_wxyz(q: Any) -> tuple[float, float, float, float]:
    return float(_get(q, "w", 1.0)), float(_get(q, "x", 0.0)), float(_get(q, "y", 0.0)), float(_get(q, "z", 0.0))


#: pose row: x, y, z, qw, qx, qy, qz, vx, vy, wz (velocities NaN when the schema has none)
POSE_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "wz")

BODY_FRAMES = ("base_link", "base_footprint", "body", "robot", "ego")


def pose_rows(schema_name: str, msg: Any) -> list[tuple[float, ...]]:
    """Zero or more pose rows (see POSE_FIELDS) from one pose-like message."""
    nan = math.nan
    if schema_name == "foxglove.Odometry":
        if hasattr(msg, "DESCRIPTOR"):  # protobuf: every field is an attribute (unset ones read 0), no _get needed
            p, q, lin = msg.pose.position, msg.pose.orientation, msg.linear_velocity
            return [
                (
                    float(p.x),
                    float(p.y),
                    float(p.z),
                    float(q.w),
                    float(q.x),
                    float(q.y),
                    float(q.z),
                    float(lin.x),
                    float(lin.y),
                    float(msg.angular_velocity.z),
                )
            ]
        p = _get(msg, "pose")
        lin, ang = _get(msg, "linear_velocity"), _get(msg, "angular_velocity")
        vx, vy, _ = _xyz(lin)
        return [(*_xyz(_get(p, "position")), *_quat_wxyz(_get(p, "orientation")), vx, vy, _xyz(ang)[2])]
    if schema_name.startswith("nav_msgs"):
        p = _get(_get(msg, "pose"), "pose")
        tw = _get(_get(msg, "twist"), "twist")
        vx, vy, _ = _xyz(_get(tw, "linear"))
        return [(*_xyz(_get(p, "position")), *_quat_wxyz(_get(p, "orientation")), vx, vy, _xyz(_get(tw, "angular"))[2])]
    if schema_name == "foxglove.PoseInFrame" or schema_name.startswith("geometry_msgs"):
        p = _get(msg, "pose")
        if _get(p, "pose") is not None:  # PoseWithCovariance
            p = _get(p, "pose")
        return [(*_xyz(_get(p, "position")), *_quat_wxyz(_get(p, "orientation")), nan, nan, nan)]
    transforms: list[tuple[Any, Any, Any]] = []  # (child frame id, translation, rotation)
    if schema_name == "foxglove.FrameTransform":
        transforms = [(_get(msg, "child_frame_id"), _get(msg, "translation"), _get(msg, "rotation"))]
    elif schema_name == "foxglove.FrameTransforms":
        transforms = [
            (_get(t, "child_frame_id"), _get(t, "translation"), _get(t, "rotation"))
            for t in _get(msg, "transforms", [])
        ]
    elif schema_name == "tf2_msgs/msg/TFMessage":
        transforms = [
            (
                _get(t, "child_frame_id"),
                _get(_get(t, "transform"), "translation"),
                _get(_get(t, "transform"), "rotation"),
            )
            for t in _get(msg, "transforms", [])
        ]
    return [(*_xyz(tr), *_quat_wxyz(rot), nan, nan, nan) for child, tr, rot in transforms if str(child) in BODY_FRAMES]


def gps_row(schema_name: str, msg: Any) -> tuple[float, float, float, float] | None:
    """(lat_deg, lon_deg, alt_m, horizontal std m) of a fix, or None when it has no fix."""
    status = _get(msg, "status")
    if status is not None and int(_get(status, "status", 0)) < 0:  # NavSatStatus.STATUS_NO_FIX
        return None
    cov = list(_get(msg, "position_covariance", []) or [])
    std = math.sqrt(max(0.0, (float(cov[0]) + float(cov[4])) / 2.0)) if len(cov) >= 5 else math.nan
    return float(_get(msg, "latitude")), float(_get(msg, "longitude")), float(_get(msg, "altitude", 0.0)), std


def camera_from_calibration(msg: Any) -> Camera:
    """A geometry camera model from foxglove.CameraCalibration or sensor_msgs/CameraInfo.

    Raises ValueError on a distortion model the toolkit does not know.
    """
    w, h = int(_get(msg, "width")), int(_get(msg, "height"))
    K = list(_get(msg, "K", None) or _get(msg, "k", None) or [])
    D = [float(v) for v in (_get(msg, "D", None) or _get(msg, "d", None) or [])]
    if len(K) != 9:
        raise ValueError(f"camera matrix K has {len(K)} values, expected 9")
    fx, cx, fy, cy = float(K[0]), float(K[2]), float(K[4]), float(K[5])
    model = str(_get(msg, "distortion_model", "") or "").lower()
    if model in ("kannala_brandt", "equidistant", "fisheye", "kb4"):
        d = (D + [0.0] * 4)[:4]
        return KannalaBrandtCamera(w, h, fx, fy, cx, cy, *d)
    if model in ("plumb_bob", "rational_polynomial", "brown_conrady", "", "none"):
        d = (D + [0.0] * 5)[:5]
        return PinholeCamera(w, h, fx, fy, cx, cy, *d)
    raise ValueError(f"unknown distortion model {model!r}")


def image_payload(schema_name: str, msg: Any) -> ImagePayload:
    """('compressed', format, bytes) or ('raw', (width, height, encoding, step, bytes))."""
    if schema_name.endswith("CompressedImage"):
        return "compressed", str(_get(msg, "format", "")), _get(msg, "data")
    return "raw", (
        int(_get(msg, "width")),
        int(_get(msg, "height")),
        str(_get(msg, "encoding")),
        int(_get(msg, "step")),
        _get(msg, "data"),
    )


_RAW_DTYPES: dict[str, tuple[npt.DTypeLike, int]] = {
    "rgb8": (np.uint8, 3),
    "bgr8": (np.uint8, 3),
    "rgba8": (np.uint8, 4),
    "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1),
    "8uc1": (np.uint8, 1),
    "8uc3": (np.uint8, 3),
    "mono16": ("<u2", 1),
    "16uc1": ("<u2", 1),
    "32fc1": ("<f4", 1),
}


def raw_to_array(width: int, height: int, encoding: str, step: int, data: bytes | bytearray | memoryview) -> np.ndarray:
    """A raw image buffer as (H, W) or (H, W, C) array; colour images come back RGB."""
    enc = encoding.lower()
    if enc not in _RAW_DTYPES:
        raise ValueError(f"unsupported raw image encoding {encoding!r}")
    dtype, ch = _RAW_DTYPES[enc]
    dt = np.dtype(dtype)
    row = width * ch * dt.itemsize
    step = step or row
    buf = np.frombuffer(data, dtype=np.uint8)
    if len(buf) < step * (height - 1) + row:
        raise ValueError(f"raw image has {len(buf)} bytes, too few for {width}x{height} {encoding}")
    rows = np.lib.stride_tricks.as_strided(buf, (height, row), (step, 1))
    arr = (
        np.ascontiguousarray(rows).view(dt).reshape(height, width, ch)
        if ch > 1
        else np.ascontiguousarray(rows).view(dt).reshape(height, width)
    )
    if enc.startswith("bgr"):
        arr = arr[..., [2, 1, 0] + ([3] if ch == 4 else [])]
    return arr
