"""Quick synthetic logs for I/O tests and benchmarks (no rendering).

The frames are cheap procedural JPEGs (a textured pattern that moves, with the
frame number drawn in), the robot drives a smooth loop, GPS is the loop in
WGS84 with small noise. For realistic sidewalk logs use :mod:`mimic_core.sim`.
"""

from __future__ import annotations

import os
from typing import Any

import cv2
import numpy as np

from mimic_core.geometry import LocalENU, coco_front_camera
from mimic_core.io.truth import TRUTH_SCHEMA, TRUTH_TOPIC
from mimic_core.io.writer import LogWriter

T0_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z
ORIGIN = (37.7749, -122.4194, 10.0)


def frame_pattern(k: int, width: int, height: int, rng_texture: np.ndarray) -> np.ndarray:
    """A (H, W, 3) uint8 RGB frame: a scrolling texture with ``k`` written on it."""
    shift = (k * 3) % rng_texture.shape[1]
    img = np.roll(rng_texture, -shift, axis=1)[:height, :width].copy()
    cv2.putText(
        img,
        str(k),
        (8, max(20, height // 3)),
        cv2.FONT_HERSHEY_SIMPLEX,
        max(0.4, height / 200),
        (255, 255, 255),
        2,
        cv2.LINE_AA,
    )
    return img


def write_synthetic_log(
    path: str | os.PathLike,
    seconds: float = 5.0,
    *,
    layout: str = "protobuf",
    width: int = 96,
    height: int = 54,
    fps: float = 20.0,
    gps_hz: float = 5.0,
    depth: bool = False,
    semantic: bool = False,
    calibration: bool = True,
    jpeg_quality: int = 85,
    seed: int = 0,
    chunk_size: int = 1024 * 1024,
    compression: str = "zstd",
) -> dict[str, Any]:
    """Write a synthetic log; returns what was written (times, poses) for tests to compare against."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (height, width * 2, 3), dtype=np.uint8), (5, 5), 0)
    n = int(round(seconds * fps))
    dt_ns = int(round(1e9 / fps))
    t = T0_NS + np.arange(n, dtype=np.int64) * dt_ns
    ts = (t - T0_NS) / 1e9
    radius, speed = 20.0, 1.3
    ang = speed * ts / radius
    x, y = radius * np.sin(ang), radius * (1 - np.cos(ang))
    yaw = ang
    v = np.full(n, speed)
    w = np.full(n, speed / radius)
    enu = LocalENU(*ORIGIN)
    cam = coco_front_camera(width, height)
    gps_every = max(1, int(round(fps / gps_hz)))
    written: dict[str, Any] = {"t_ns": t, "x": x, "y": y, "yaw": yaw, "v": v, "w": w, "gps_t_ns": [], "jpeg": []}
    with LogWriter(path, layout=layout, chunk_size=chunk_size, compression=compression) as wr:
        wr.add_metadata("robot", {"name": "synthetic", "writer": "mimic_core.io.synthetic"})
        wr.add_metadata("world", {"origin_lat": ORIGIN[0], "origin_lon": ORIGIN[1], "origin_alt": ORIGIN[2]})
        if calibration:
            wr.write_calibration(int(t[0]), cam)
        for k in range(n):
            img = frame_pattern(k, width, height, tex)
            ok, jpg = cv2.imencode(
                ".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]
            )
            jpeg = jpg.tobytes()
            written["jpeg"].append(jpeg)
            wr.write_odometry(int(t[k]), x[k], y[k], yaw[k], v[k], w[k])
            wr.write_image(int(t[k]), jpeg)
            if depth:
                wr.write_depth(int(t[k]), np.full((height, width), 1.0 + k, np.float32))
            if semantic:
                wr.write_semantic(int(t[k]), np.full((height, width), k % 21, np.uint8))
            if k % gps_every == 0:
                lat, lon, alt = enu.to_geodetic(x[k] + rng.normal(0, 0.5), y[k] + rng.normal(0, 0.5), 0.0)
                wr.write_gps(int(t[k]), float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), float(np.ravel(alt)[0]), 0.5)
                written["gps_t_ns"].append(int(t[k]))
    return written


def write_state_log(
    path: str | os.PathLike,
    t_ns: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    yaw: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    *,
    gps_t_ns: np.ndarray | None = None,
    gps_en: np.ndarray | None = None,
    width: int = 32,
    height: int = 18,
    layout: str = "protobuf",
    truth: list[dict] | None = None,
) -> None:
    """A log of given states (N,) with a tiny camera frame at every state time.

    ``gps_en`` (M, 2) east/north metres relative to :data:`ORIGIN` at
    ``gps_t_ns`` (M,); ``truth`` (N dicts) is written to ``/sim/truth``.
    For tests that need exact control of the recorded state.
    """
    ok, jpg = cv2.imencode(".jpg", np.full((height, width, 3), 128, np.uint8))
    jpeg = jpg.tobytes()
    enu = LocalENU(*ORIGIN)
    with LogWriter(path, layout=layout) as wr:
        wr.add_metadata("world", {"origin_lat": ORIGIN[0], "origin_lon": ORIGIN[1], "origin_alt": ORIGIN[2]})
        wr.write_calibration(int(t_ns[0]), coco_front_camera(width, height))
        gi = 0
        for k in range(len(t_ns)):
            wr.write_odometry(int(t_ns[k]), x[k], y[k], yaw[k], v[k], w[k])
            wr.write_image(int(t_ns[k]), jpeg)
            if truth is not None:
                wr.write_json(TRUTH_TOPIC, int(t_ns[k]), truth[k], "mimic.sim.Truth", TRUTH_SCHEMA)
            while gps_t_ns is not None and gi < len(gps_t_ns) and gps_t_ns[gi] <= t_ns[k]:
                lat, lon, alt = enu.to_geodetic(gps_en[gi, 0], gps_en[gi, 1], 0.0)
                wr.write_gps(
                    int(gps_t_ns[gi]), float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), float(np.ravel(alt)[0]), 1.0
                )
                gi += 1
