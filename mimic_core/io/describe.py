"""A plain summary of a log (what `mimic info` prints)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from mimic_core.io.log import Log
    from mimic_core.io.trajectory import EgoTrajectory

#: Below this speed (m/s) the robot counts as stationary.
STATIONARY_MPS = 0.05


def check_chunks(log: Log) -> dict[str, int]:
    """Decompress and CRC-check every chunk of ``log`` not read yet (damaged ones are reported and dropped).

    Returns ``{"chunks": n, "with_crc": chunks that carry a CRC, "bad": chunks found damaged (now or before)}``.
    """
    f = log.file
    f.verify()
    return {
        "chunks": len(f.chunks),
        "with_crc": sum(1 for ch in f.chunks if ch.uncompressed_crc),
        "bad": sum(1 for ch in f.chunks if ch.bad),
    }


def describe_log(log: Log) -> dict[str, Any]:
    """Everything `mimic info` shows, as a JSON-ready dict."""
    traj = log.trajectory
    out: dict[str, Any] = {
        "path": str(log.path),
        "profile": log.file.header_profile,
        "library": log.file.header_library,
        "start_ns": log.start_ns,
        "end_ns": log.end_ns,
        "duration_s": round(log.duration_s, 3),
        "message_count": log.message_count,
        "chunks": len(log.file.chunks),
        "recovered_by_scan": log.file.recovered_by_scan,
        "channels": [
            {
                "topic": c.topic,
                "schema": c.schema_name,
                "schema_encoding": c.schema_encoding,
                "message_encoding": c.message_encoding,
                "count": c.message_count,
                "rate_hz": round(c.rate_hz, 3),
                "decodable": c.decodable,
                "problem": c.problem,
            }
            for c in log.channels
        ],
        "roles": dict(log.roles),
        "has_camera": log.has_camera,
        "metadata": {k: dict(v) for k, v in log.metadata.items()},
    }
    if log.has_camera:
        frames = log.frames
        cam = log.camera
        out["camera"] = {
            "topic": log.roles["camera"],
            "frames": len(frames),
            "model": cam.model,
            "width": cam.width,
            "height": cam.height,
            "fx": cam.fx,
            "fy": cam.fy,
            "cx": cam.cx,
            "cy": cam.cy,
            "distortion": [float(d) for d in cam.distortion],
        }
    else:
        out["camera"] = None
    out["cameras"] = [_camera_summary(log, c.name) for c in log.cameras]
    out["trajectory"] = _trajectory_summary(traj)
    out["warnings"] = [i.message for i in log.issues]
    return out


def _trajectory_summary(traj: EgoTrajectory) -> dict[str, Any]:
    n = len(traj)
    if n == 0:
        return {"samples": 0, "distance_m": 0.0, "source": None}
    speed = np.abs(traj.v[np.isfinite(traj.v)])
    summary: dict[str, Any] = {
        "samples": n,
        "source": "gps" if bool(traj.pose_from_gps[0]) else "odometry",
        "distance_m": round(traj.distance_m(), 3),
        "time_gaps": len(traj.gaps),
        "gps_coverage": round(float(np.mean(traj.gps_valid)), 4),
    }
    if len(speed):
        summary["speed_mps"] = {
            "mean": round(float(speed.mean()), 3),
            "median": round(float(np.median(speed)), 3),
            "p95": round(float(np.percentile(speed, 95)), 3),
            "max": round(float(speed.max()), 3),
        }
        summary["stationary_fraction"] = round(float(np.mean(speed < STATIONARY_MPS)), 4)
        summary["reversing_fraction"] = round(float(np.mean(traj.v < -0.1)), 4)
    ok = np.isfinite(traj.gps_e) & traj.gps_valid
    if ok.any() and not bool(traj.pose_from_gps[0]):
        d = np.hypot(traj.gps_e[ok] - traj.x[ok], traj.gps_n[ok] - traj.y[ok])
        summary["gps_odometry_disagreement_m"] = {
            "median": round(float(np.median(d)), 3),
            "max": round(float(d.max()), 3),
        }
    return summary


def _camera_summary(log: Log, name: str) -> dict:
    """One camera of the log: name, topics, resolution, rate, frames, whether it is the selected one."""
    stream = log.camera_stream(name)
    ch = log.channel(stream.image)
    cam = log.camera_of(name)
    return {
        "name": name,
        "topic": stream.image,
        "calibration_topic": stream.calibration,
        "width": cam.width,
        "height": cam.height,
        "rate_hz": round(ch.rate_hz, 3),
        "frames": len(log.frames_of(name)),
        "selected": stream.image == log.roles.get("camera"),
    }
