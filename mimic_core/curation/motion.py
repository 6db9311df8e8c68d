"""Robust motion estimates from a recorded (noisy, quirky) trajectory.

Real and simulated logs carry headings flipped by 180 degrees, rotation
reported while the robot stands still, GPS jumps, and noise. Everything here
works on the full-rate trajectory arrays, vectorised, and returns per-sample
masks and cleaned signals that classification and filtering build on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.geometry import wrap_angle

if TYPE_CHECKING:
    from mimic_core.io.trajectory import EgoTrajectory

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


def gps_jump_fixes(
    fix_t_s: np.ndarray, res_e: np.ndarray, res_n: np.ndarray, step_m: float = GPS_JUMP_MIN_M, max_s: float = 10.0
) -> np.ndarray:
    """Which GPS fixes sit on a jump, from the GPS-minus-odometry residual at each fix (M,).

    GPS noise wanders slowly and odometry drifts slowly, so their residual
    changes little between consecutive fixes; a jump is a step of more than
    ``step_m`` away and (usually) a matching step back. Fixes from the step
    away up to the step back (or until the residual returns near its level
    before the jump, at most ``max_s``) are marked. Loops run over the few
    step events only.
    """
    m = len(fix_t_s)
    out = np.zeros(m, bool)
    if m < 3:
        return out
    d = np.stack([np.diff(res_e), np.diff(res_n)], 1)
    mag = np.hypot(d[:, 0], d[:, 1])
    steps = list(np.flatnonzero(mag > step_m) + 1)  # fix index right after each step
    used = set()
    for a_i, a in enumerate(steps):
        if a in used:
            continue
        before = np.array([res_e[a - 1], res_n[a - 1]])
        end = None
        for b in steps[a_i + 1 :]:
            if fix_t_s[b] - fix_t_s[a] > max_s:
                break
            back = d[b - 1] + d[a - 1]
            if b not in used and np.hypot(*back) < max(2.0, 0.4 * mag[a - 1]):
                end = b
                used.add(b)
                break
        if end is None:
            off = np.hypot(res_e[a:] - before[0], res_n[a:] - before[1])
            within = fix_t_s[a:] - fix_t_s[a] <= max_s
            back_idx = np.flatnonzero((off < step_m) | ~within)
            end = a + (back_idx[0] if len(back_idx) else len(off))
        out[a:end] = True
        used.add(a)
    return out


def _gps_jumps(traj: EgoTrajectory) -> np.ndarray:
    """Per trajectory sample: True while the GPS fix in force sits on a jump."""
    n = len(traj)
    out = np.zeros(n, bool)
    ft = traj.fix_t_ns
    if len(ft) < 3 or n < 2 or bool(traj.pose_from_gps[0]):
        return out
    base = traj.t_ns[0]
    fts = (ft - base) / 1e9
    tts = (traj.t_ns - base) / 1e9
    ox, oy = np.interp(fts, tts, traj.x), np.interp(fts, tts, traj.y)
    jump = gps_jump_fixes(fts, traj.fix_e - ox, traj.fix_n - oy)
    # A pose sample takes the flag of the latest fix at or before it.
    j = np.searchsorted(ft, traj.t_ns, "right") - 1
    ok = j >= 0
    out[ok] = jump[j[ok]]
    return out


def _rolling_median_abs(x: np.ndarray, t_s: np.ndarray, half_s: float) -> np.ndarray:
    """Median of |x| over about +-``half_s`` of every sample, in samples at the median spacing of ``t_s``: unlike a
    mean it keeps a run's edges where they are and drops a lone spike."""
    n = len(x)
    a = np.abs(x)
    if n < 2:
        return a
    h = int(round(half_s / max(float(np.median(np.diff(t_s))), 1e-3)))
    if h < 1:
        return a
    p = np.pad(a, h, mode="edge")
    out = np.empty(n)
    for s in range(0, n, 65536):  # windows (rows, 2h+1) a block at a time: an hour at 100 Hz stays small
        e = min(s + 65536, n)
        out[s:e] = np.median(np.lib.stride_tricks.sliding_window_view(p[s : e + 2 * h], 2 * h + 1), axis=1)
    return out


def turn_rate(t_s: np.ndarray, yaw: np.ndarray, w: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """(N,) rad/s, how fast the recorded heading turns: of the reported yaw rate ``w`` (NaN: none) and the
    slope of the cleaned (de-flipped) heading ``yaw``, the larger in magnitude.
    A spin in place shows in either: a log may report no rate while its heading turns (or, across a
    heading flip, the rate of the wheels, not of the heading). The reported rate is the median of its
    magnitude over +-0.1 s, signed as its mean there: a turn out and back (0.3 s left, 0.3 s right) does
    not cancel and a spin keeps its length. The heading's slope, from differences of a noisier signal, is
    a mean over +-0.1 s (the heading's change over 0.2 s). ``t_s`` (N,) s ascending, ``segment`` (N,) ids;
    NaN where ``yaw`` is NaN."""
    n = len(t_s)
    dyaw = np.zeros(n)
    if n > 1:
        dyaw[1:] = np.diff(yaw) / np.maximum(np.diff(t_s), 1e-3)
        dyaw[np.concatenate([[True], segment[1:] != segment[:-1]])] = 0.0
    w0 = np.where(np.isfinite(w), w, 0.0)
    a_mag = _rolling_median_abs(w0, t_s, 0.1)
    a = np.where(_rolling_mean(w0, t_s, 0.1) < 0.0, -a_mag, a_mag)
    b = _rolling_mean(np.where(np.isfinite(dyaw), dyaw, 0.0), t_s, 0.1)
    return np.where(np.isfinite(yaw), np.where(np.abs(a) >= np.abs(b), a, b), np.nan)


def estimate_motion(traj: EgoTrajectory) -> Motion:
    """Cleaned motion of a :class:`~mimic_core.io.trajectory.EgoTrajectory`."""
    n = len(traj)
    t_s = (traj.t_ns - traj.t_ns[0]) / 1e9 if n else np.zeros(0)
    if n == 0:
        z = np.zeros(0, bool)
        return Motion(t_s, np.zeros(0), np.zeros(0), z, z, z, z, z)
    speed, travel = _position_speed(t_s, traj.x, traj.y, traj.segment)
    v = np.where(np.isfinite(traj.v), traj.v, 0.0)
    yaw, flipped = _deflip(t_s, traj.yaw, v, travel, speed, traj.segment)
    stationary = (speed < STATIONARY_MPS) & (np.abs(v) < STATIONARY_MPS)
    spin = stationary & (np.abs(turn_rate(t_s, yaw, traj.w, traj.segment)) > ROTATING_RADPS)
    reversing = _rolling_mean(v, t_s, 0.25) < -0.1
    gps_jump = _gps_jumps(traj)
    return Motion(t_s, yaw, speed, stationary, flipped, spin, reversing, gps_jump)
