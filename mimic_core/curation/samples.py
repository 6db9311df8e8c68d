"""The per-log pipeline: 5 Hz samples, behaviour classes, abnormal flags, goals, balancing.

All steps are vectorised over the samples of one log; the result is a polars
DataFrame with one row per sample (its columns: :data:`~mimic_core.curation.catalog.CATALOG_COLUMNS`).
"""

from __future__ import annotations

import numpy as np

from mimic_core.curation.config import ABNORMAL_KINDS, CurationConfig
from mimic_core.curation.motion import Motion
from mimic_core.geometry import SE2

#: priority when several quirks overlap (first wins)
KIND_PRIORITY = ("heading_flip", "spin_in_place", "reversing", "gps_jump", "time_gap")


def sample_grid(
    frame_t_ns: np.ndarray, traj_t_ns: np.ndarray, segment: np.ndarray, hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Pick camera frames on a ``hz`` grid inside each trajectory segment.

    Returns (frame indices (S,), segment of each sample (S,)). A grid point
    with no frame within half a grid period is skipped (a dropped frame).
    """
    if not len(frame_t_ns) or not len(traj_t_ns):
        return np.zeros(0, np.int64), np.zeros(0, np.int32)
    period = int(round(1e9 / hz))
    frames, segs = [], []
    for s in np.unique(segment):
        ts = traj_t_ns[segment == s]
        grid = np.arange(ts[0], ts[-1] + 1, period, dtype=np.int64)
        j = np.clip(np.searchsorted(frame_t_ns, grid), 0, len(frame_t_ns) - 1)
        jm = np.clip(j - 1, 0, len(frame_t_ns) - 1)
        near = np.where(np.abs(frame_t_ns[jm] - grid) < np.abs(frame_t_ns[j] - grid), jm, j)
        ok = np.abs(frame_t_ns[near] - grid) <= period // 2
        near = np.unique(near[ok])
        near = near[(frame_t_ns[near] >= ts[0]) & (frame_t_ns[near] <= ts[-1])]
        frames.append(near)
        segs.append(np.full(len(near), s, np.int32))
    return np.concatenate(frames), np.concatenate(segs)


def _interp(t_q, t, values):
    return np.interp(t_q, t, values)


def classify(t_q: np.ndarray, t_s: np.ndarray, v: np.ndarray, motion: Motion, cfg: CurationConfig) -> np.ndarray:
    """Behaviour over [t, t + horizon] for each query time t_q (s): array of class names (S,).

    distance: integral of |v| (odometry speed; position noise does not inflate
    it); reversing: mean forward speed; turning: change of the de-flipped
    heading, counting rotation only while the robot moves (rotation reported
    while standing still is a sensor artefact in these logs, and a stop has
    precedence anyway).
    """
    h = cfg.behavior_horizon_s
    dt = np.diff(t_s, prepend=t_s[0])
    dist_c = np.concatenate([[0.0], np.cumsum(np.abs(v) * dt)])
    v_c = np.concatenate([[0.0], np.cumsum(v * dt)])
    dyaw = np.diff(motion.yaw, prepend=motion.yaw[0])
    dyaw = np.where(motion.stationary, 0.0, dyaw)
    yaw_c = np.concatenate([[0.0], np.cumsum(dyaw)])
    a = np.searchsorted(t_s, t_q, "right")
    b = np.searchsorted(t_s, t_q + h, "right")
    dist = dist_c[b] - dist_c[a]
    span = np.maximum(t_s[np.clip(b - 1, 0, len(t_s) - 1)] - t_s[np.clip(a - 1, 0, len(t_s) - 1)], 1e-3)
    mean_v = (v_c[b] - v_c[a]) / span
    turn = np.degrees(yaw_c[b] - yaw_c[a])
    out = np.full(len(t_q), "straight", dtype=object)
    out[turn > cfg.turn_min_deg] = "turn_left"
    out[turn < -cfg.turn_min_deg] = "turn_right"
    out[mean_v < cfg.reversing_max_mps] = "reversing"
    out[dist < cfg.stopped_max_m] = "stopped"
    return out


def abnormal_kinds(t_q: np.ndarray, motion: Motion, gaps_s: list[tuple[float, float]], margin_s: float) -> np.ndarray:
    """Per query time: the kind of quirk detected within +-margin_s, else None (array of object)."""
    t_s = motion.t_s
    masks = {
        "heading_flip": motion.heading_flip,
        "spin_in_place": motion.spin,
        "reversing": motion.reversing,
        "gps_jump": motion.gps_jump,
    }
    out = np.full(len(t_q), None, dtype=object)
    lo = np.searchsorted(t_s, t_q - margin_s, "left")
    hi = np.searchsorted(t_s, t_q + margin_s, "right")
    found = {}
    for kind, m in masks.items():
        c = np.concatenate([[0], np.cumsum(m)])
        found[kind] = (c[hi] - c[lo]) > 0
    gap_near = np.zeros(len(t_q), bool)
    for a, b in gaps_s:
        gap_near |= (t_q >= a - margin_s) & (t_q <= b + margin_s)
    found["time_gap"] = gap_near
    for kind in reversed(KIND_PRIORITY):
        out[found[kind]] = kind
    assert set(k for k in out if k is not None) <= set(ABNORMAL_KINDS)
    return out


def goals(
    sample_idx: np.ndarray,
    seg_of_sample: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    yaws: np.ndarray,
    cfg: CurationConfig,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Goal per sample by one of three strategies, chosen at random per sample.

    ``xs, ys, yaws``: the 5 Hz sample poses (S,). Strategy ``waypoint``
    (probability ``goal_waypoint_probability``): the current waypoint of the
    route through the segment's corners, by the closed loop's own rule
    (:func:`~mimic_core.curation.route_goals.route_goals_along`). Otherwise one
    of the paper's two: ``ahead`` (probability ``goal_ahead_probability``), the
    pose 5-20 samples ahead (clamped to the segment's end), or with
    ``goal_ahead_by_distance`` the point as far along the path as 5-20 samples
    cover at the segment's median moving speed (a parked robot's goal is then
    where it will drive, not under it); ``segment``, the
    route (each contiguous segment) split into N in [3, 7] equal-length pieces,
    the goal the nearest piece endpoint ahead of the robot.
    Returns dict of (S,) arrays: strategy, goal_x, goal_y, goal_d, goal_cos, goal_sin.
    """
    from mimic_core.curation.route_goals import route_goals_along

    S = len(sample_idx)
    gx, gy = np.empty(S), np.empty(S)
    strategy = np.where(rng.random(S) < cfg.goal_ahead_probability, "ahead", "segment").astype(object)
    if cfg.goal_waypoint_probability > 0:  # without waypoint goals, the random draws are the paper-only ones
        strategy[rng.random(S) < cfg.goal_waypoint_probability] = "waypoint"
    ahead = rng.integers(cfg.goal_ahead_min, cfg.goal_ahead_max + 1, S)
    for s in np.unique(seg_of_sample):
        idx = np.flatnonzero(seg_of_sample == s)
        px, py = xs[idx], ys[idx]
        step = np.hypot(np.diff(px), np.diff(py))
        arc = np.concatenate([[0.0], np.cumsum(step)])
        # ahead: by time (the paper), or by the distance that time covers at the segment's cruise speed
        if cfg.goal_ahead_by_distance:
            moving = step[step > 0.02 / cfg.sample_hz]
            cruise = float(np.median(moving)) if len(moving) else 0.0  # metres per sample
            s_goal = np.minimum(arc + ahead[idx] * cruise, arc[-1])
            ax, ay = np.interp(s_goal, arc, px), np.interp(s_goal, arc, py)
        else:
            j = np.minimum(np.arange(len(idx)) + ahead[idx], len(idx) - 1)
            ax, ay = px[j], py[j]
        # segment endpoints
        n_seg = int(rng.integers(cfg.goal_segments_min, cfg.goal_segments_max + 1))
        ends = np.linspace(0, arc[-1], n_seg + 1)[1:]
        k = np.clip(np.searchsorted(ends, arc + 1e-6, "right"), 0, n_seg - 1)
        end_s = ends[k]
        ex, ey = np.interp(end_s, arc, px), np.interp(end_s, arc, py)
        route = route_goals_along(np.stack([px, py], -1))
        use_ahead, use_route = strategy[idx] == "ahead", strategy[idx] == "waypoint"
        gx[idx] = np.where(use_route, route[:, 0], np.where(use_ahead, ax, ex))
        gy[idx] = np.where(use_route, route[:, 1], np.where(use_ahead, ay, ey))
    ego = SE2(xs, ys, yaws).inverse().apply(np.stack([gx, gy], axis=-1))  # goal in each sample's ego frame
    d = np.hypot(ego[:, 0], ego[:, 1])
    phi = np.arctan2(ego[:, 1], ego[:, 0])
    return {
        "goal_strategy": strategy,
        "goal_x": gx,
        "goal_y": gy,
        "goal_d": d,
        "goal_cos": np.where(d > 1e-6, np.cos(phi), 1.0),
        "goal_sin": np.where(d > 1e-6, np.sin(phi), 0.0),
    }


def full_window(seg_of_sample: np.ndarray, cfg: CurationConfig) -> np.ndarray:
    """True where the sample has T_h - 1 samples of history and T of future in its own segment."""
    S = len(seg_of_sample)
    out = np.zeros(S, bool)
    for s in np.unique(seg_of_sample):
        idx = np.flatnonzero(seg_of_sample == s)
        pos = np.arange(len(idx))
        out[idx] = (pos >= cfg.history_frames - 1) & (pos + cfg.future_frames <= len(idx) - 1)
    return out


def window_touches(flag: np.ndarray, cfg: CurationConfig) -> np.ndarray:
    """True where any sample of the (T_h + T) window around a sample is flagged.

    Windows are not cut at segment boundaries: only full-window samples (which lie
    inside one segment) are kept for training anyway.
    """
    S = len(flag)
    c = np.concatenate([[0], np.cumsum(flag)])
    i = np.arange(S)
    lo = np.maximum(i - (cfg.history_frames - 1), 0)
    hi = np.minimum(i + cfg.future_frames, S - 1) + 1
    return (c[hi] - c[lo]) > 0


def balance(behavior: np.ndarray, eligible: np.ndarray, cfg: CurationConfig, rng: np.random.Generator) -> np.ndarray:
    """Downsample straight samples to ``straight_keep``; returns the selection mask (S,)."""
    u = rng.random(len(behavior))
    return eligible & ((behavior != "straight") | (u < cfg.straight_keep))
