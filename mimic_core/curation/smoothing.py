"""Trajectory smoothing of a sample's (T_h + T) window: constant speed along the path.

The positions are re-spaced evenly along the window's own path (same start,
end and shape, constant speed); the heading at each re-spaced point is the
slerp between the recorded orientations around it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimic_core.curation.config import CurationConfig
from mimic_core.geometry import quat_from_yaw, quat_slerp, yaw_from_quat

if TYPE_CHECKING:
    from mimic_core.io.log import Log


def smooth_window(x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(M,) arrays -> (M, 3) x, y, yaw at constant speed along the path.

    A window that barely moves (< 1 cm) is returned unchanged.
    """
    x, y, yaw = (np.asarray(a, np.float64) for a in (x, y, yaw))
    m = len(x)
    step = np.hypot(np.diff(x), np.diff(y))
    arc = np.concatenate([[0.0], np.cumsum(step)])
    if m < 2 or arc[-1] < 1e-2:
        return np.column_stack([x, y, yaw])
    target = np.linspace(0.0, arc[-1], m)
    # Bracketing samples; zero-length steps (stops) are skipped by searching the strictly increasing arc.
    j = np.clip(np.searchsorted(arc, target, "right") - 1, 0, m - 2)
    seg = np.maximum(arc[j + 1] - arc[j], 1e-12)
    u = np.clip((target - arc[j]) / seg, 0.0, 1.0)
    xs = x[j] + u * (x[j + 1] - x[j])
    ys = y[j] + u * (y[j + 1] - y[j])
    q = quat_slerp(quat_from_yaw(yaw[j]), quat_from_yaw(yaw[j + 1]), u)
    ys_yaw = yaw_from_quat(q)
    # Keep the heading continuous with the recorded (unwrapped) yaw.
    ys_yaw = yaw[j] + np.angle(np.exp(1j * (ys_yaw - yaw[j])))
    return np.column_stack([xs, ys, ys_yaw])


def window_times(t_ns: int, cfg: CurationConfig) -> np.ndarray:
    """The (T_h + T,) int64 sample times of the window around ``t_ns``: T_h - 1 before, T after, at sample_hz."""
    period = int(round(1e9 / cfg.sample_hz))
    return int(t_ns) + np.arange(-(cfg.history_frames - 1), cfg.future_frames + 1, dtype=np.int64) * period


def sample_window(log: Log, t_ns: int, cfg: CurationConfig | None = None) -> dict[str, np.ndarray]:
    """The raw and smoothed (T_h + T) window around sample time ``t_ns`` of an open log.

    Returns ``t_ns`` (M,), ``raw`` (M, 3) and ``smoothed`` (M, 3) as x, y, yaw
    in the world frame, M = T_h + T, at ``cfg.sample_hz``; headings de-flipped.
    """
    from mimic_core.curation.motion import estimate_motion

    cfg = cfg or CurationConfig()
    traj = log.trajectory
    motion = estimate_motion(traj)
    ts = window_times(t_ns, cfg)
    st = traj.states_at(ts)
    yaw = np.interp((ts - traj.t_ns[0]) / 1e9, motion.t_s, motion.yaw)
    raw = np.column_stack([st["x"], st["y"], yaw])
    return {"t_ns": ts, "raw": raw, "smoothed": smooth_window(st["x"], st["y"], yaw), "valid": st["valid"]}
