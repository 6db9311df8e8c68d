"""Robust motion estimates from a recorded (noisy, quirky) trajectory.

Real and simulated logs carry headings flipped by 180 degrees, rotation
reported while the robot stands still, GPS jumps, and noise. Everything here
works on the full-rate trajectory arrays, vectorised, and returns per-sample
masks and cleaned signals that classification and filtering build on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimic_core.geometry import wrap_angle

#: below this speed (m/s) the robot counts as standing still
STATIONARY_MPS = 0.08
#: a heading step larger than this between consecutive samples is a flip, not motion
FLIP_STEP_RAD = 2.0
#: yaw rate (rad/s) that counts as rotating
ROTATING_RADPS = 0.25
#: GPS off its robust track by more than this (m) is a jump
GPS_JUMP_MIN_M = 3.0


@dataclass
class Motion:
    """Cleaned signals at the trajectory's own times; all arrays (N,).

    ``yaw``: heading with flips removed (unwrapped, rad); ``speed``: |velocity|
    from positions (m/s); masks ``stationary``, ``heading_flip``, ``spin``,
    ``reversing``, ``gps_jump``.
    """

    t_s: np.ndarray
    yaw: np.ndarray
    speed: np.ndarray
    stationary: np.ndarray
    heading_flip: np.ndarray
    spin: np.ndarray
    reversing: np.ndarray
    gps_jump: np.ndarray


def _rolling_mean(x: np.ndarray, t_s: np.ndarray, half_s: float) -> np.ndarray:
    """Mean of x over [t - half, t + half] for every sample (time-based, gaps respected by caller)."""
    c = np.concatenate([[0.0], np.cumsum(x, dtype=np.float64)])
    lo = np.searchsorted(t_s, t_s - half_s, "left")
    hi = np.searchsorted(t_s, t_s + half_s, "right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def _position_speed(t_s, x, y, segment, half_s=0.25):
    """Speed from positions over +-half_s (m/s), robust to per-sample noise."""
    lo = np.searchsorted(t_s, t_s - half_s, "left")
    hi = np.clip(np.searchsorted(t_s, t_s + half_s, "right") - 1, 0, len(t_s) - 1)
    same = segment[lo] == segment[hi]
    lo = np.where(same, lo, np.arange(len(t_s)))
    dt = np.maximum(t_s[hi] - t_s[lo], 1e-3)
    dx, dy = x[hi] - x[lo], y[hi] - y[lo]
    return np.hypot(dx, dy) / dt, np.arctan2(dy, dx)


def _deflip(t_s, yaw_raw, v, travel_dir, speed, segment):
    """Remove 180-degree heading flips; returns (clean unwrapped yaw, flipped mask)."""
    wrapped = wrap_angle(yaw_raw)
    n = len(wrapped)
    step = np.zeros(n)
    step[1:] = wrap_angle(np.diff(wrapped))
    new_seg = np.ones(n, bool)
    new_seg[1:] = segment[1:] != segment[:-1]
    flip_event = (np.abs(step) > FLIP_STEP_RAD) & ~new_seg
    # Runs between flip events (and segment starts) share one flip state.
    run = np.cumsum(flip_event | new_seg)
    # Heading implied by the motion: travel direction, turned around when reversing.
    expected = np.where(v < 0, travel_dir + np.pi, travel_dir)
    moving = speed > 0.3
    err = np.abs(wrap_angle(wrapped - expected))
    n_runs = run.max() + 1
    cnt = np.bincount(run, weights=moving, minlength=n_runs)
    bad = np.bincount(run, weights=moving * (err > np.pi / 2), minlength=n_runs)
    run_flipped = np.zeros(n_runs, bool)
    has = cnt > 0
    run_flipped[has] = bad[has] > 0.5 * cnt[has]
    # A run with no motion takes the state implied by toggling from the previous run.
    for r in np.flatnonzero(~has):
        prev = r - 1
        first = np.searchsorted(run, r)
        if prev >= 0 and first < n and not new_seg[first]:
            run_flipped[r] = not run_flipped[prev]
    flipped = run_flipped[run]
    clean = wrapped + np.where(flipped, np.pi, 0.0)
    # Unwrap within each segment.
    out = np.empty(n)
    for s in np.unique(segment):
        idx = segment == s
        out[idx] = np.unwrap(wrap_angle(clean[idx]))
    return out, flipped


def _gps_jumps(t_s, x, y, gps_e, gps_n, gps_valid, window_s=15.0):
    """Samples whose GPS is off the robust GPS-minus-odometry track by more than max(3 m, 5 MAD).

    Odometry drifts slowly and GPS is noisy, so the offset between them is
    tracked by a rolling median over +-window_s; a jump is a departure from it.
    """
    import polars as pl

    ok = gps_valid & np.isfinite(gps_e) & np.isfinite(gps_n)
    out = np.zeros(len(t_s), bool)
    if ok.sum() < 10:
        return out
    idx = np.flatnonzero(ok)
    rate = len(idx) / max(t_s[idx[-1]] - t_s[idx[0]], 1e-3)
    win = 2 * int(round(window_s * rate)) + 1
    rx, ry = gps_e[idx] - x[idx], gps_n[idx] - y[idx]
    med = pl.DataFrame({"rx": rx, "ry": ry}).select(
        pl.col("rx").rolling_median(win, min_samples=1, center=True),
        pl.col("ry").rolling_median(win, min_samples=1, center=True))
    dev = np.hypot(rx - med["rx"].to_numpy(), ry - med["ry"].to_numpy())
    mad = np.median(dev) * 1.4826
    out[idx] = dev > max(GPS_JUMP_MIN_M, 5.0 * mad)
    return out


def estimate_motion(traj) -> Motion:
    """Cleaned motion of a :class:`~mimic_core.io.trajectory.Trajectory`."""
    n = len(traj)
    t_s = (traj.t_ns - traj.t_ns[0]) / 1e9 if n else np.zeros(0)
    if n == 0:
        z = np.zeros(0, bool)
        return Motion(t_s, np.zeros(0), np.zeros(0), z, z, z, z, z)
    speed, travel = _position_speed(t_s, traj.x, traj.y, traj.segment)
    v = np.where(np.isfinite(traj.v), traj.v, 0.0)
    yaw, flipped = _deflip(t_s, traj.yaw, v, travel, speed, traj.segment)
    stationary = (speed < STATIONARY_MPS) & (np.abs(v) < STATIONARY_MPS)
    # Rotation while standing still: from the reported rate and from the cleaned heading.
    dyaw = np.zeros(n)
    if n > 1:
        dt = np.maximum(np.diff(t_s), 1e-3)
        dyaw[1:] = np.diff(yaw) / dt
        dyaw[np.concatenate([[True], traj.segment[1:] != traj.segment[:-1]])] = 0.0
    w = np.where(np.isfinite(traj.w), traj.w, 0.0)
    rot = np.maximum(np.abs(_rolling_mean(w, t_s, 0.25)), np.abs(_rolling_mean(dyaw, t_s, 0.25)))
    spin = stationary & (rot > ROTATING_RADPS)
    reversing = _rolling_mean(v, t_s, 0.25) < -0.1
    gps_jump = _gps_jumps(t_s, traj.x, traj.y, traj.gps_e, traj.gps_n, traj.gps_valid)
    return Motion(t_s, yaw, speed, stationary, flipped, spin, reversing, gps_jump)
