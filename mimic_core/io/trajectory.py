"""The ego trajectory of a log: cleaned pose/velocity/GPS samples and interpolation.

Problems in the raw samples (out-of-order or duplicate timestamps, NaN or
infinite values, time gaps) are repaired here and reported as Issues, so
nothing downstream is fed them silently.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import Issue
from mimic_core.geometry import LocalENU

if TYPE_CHECKING:
    import polars as pl

#: A gap in the pose stream longer than this (and than 5 median periods) splits the log.
GAP_MIN_S = 0.5
#: GPS is interpolated only between fixes closer than this.
GPS_MAX_GAP_S = 2.0

#: How a trajectory is split at time gaps: cleaned pose times (N,) int64 ns -> (segment number (N,) int32,
#: gaps [(t_ns before, t_ns after)]); :func:`split_at_gaps` by default
SegmentRule = Callable[[np.ndarray], tuple[np.ndarray, list[tuple[int, int]]]]

TRAJECTORY_COLUMNS = (
    "t_ns",
    "x",
    "y",
    "z",
    "yaw",
    "v",
    "w",
    "lat",
    "lon",
    "gps_e",
    "gps_n",
    "segment",
    "twist_measured",
    "gps_valid",
    "pose_from_gps",
)


@dataclass
class EgoTrajectory:
    """The ego trajectory read from a log: cleaned samples sorted by time; all arrays (N,).

    ``yaw`` is unwrapped (continuous), radians; ``v`` forward speed m/s; ``w``
    yaw rate rad/s; ``gps_e/gps_n`` the GPS fix in the local ENU frame (m),
    interpolated onto the pose times (NaN where no fix is near);
    ``segment`` increments after every time gap.
    """

    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    w: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    gps_e: np.ndarray
    gps_n: np.ndarray
    segment: np.ndarray
    twist_measured: np.ndarray
    gps_valid: np.ndarray
    pose_from_gps: np.ndarray
    gaps: list[tuple[int, int]]  # (t_ns before, t_ns after) of every gap
    #: the GPS fixes themselves (M,): time, ENU east/north (m), reported horizontal std (m, NaN if unknown)
    fix_t_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    fix_e: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fix_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fix_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (lat, lon, alt) of the local ENU frame's origin, None without GPS
    enu_origin: tuple[float, float, float] | None = None

    def __len__(self) -> int:
        return len(self.t_ns)

    def to_polars(self) -> pl.DataFrame:
        """The trajectory as a polars DataFrame with :data:`TRAJECTORY_COLUMNS`."""
        import polars as pl

        return pl.DataFrame({c: getattr(self, c) for c in TRAJECTORY_COLUMNS})

    def distance_m(self) -> float:
        """Path length (m) within segments (jumps across gaps are not counted)."""
        if len(self) < 2:
            return 0.0
        d = np.hypot(np.diff(self.x), np.diff(self.y))
        same = np.diff(self.segment) == 0
        return float(np.sum(d[same & np.isfinite(d)]))

    def states_at(self, t_ns: np.ndarray) -> dict[str, np.ndarray]:
        """Interpolated state at each of ``t_ns`` (M,): dict of (M,) arrays.

        ``valid`` is False where t is outside the trajectory or inside a gap.
        """
        t_ns = np.asarray(t_ns, dtype=np.int64)
        out: dict[str, np.ndarray] = {"t_ns": t_ns}
        if len(self) == 0:
            nan = np.full(len(t_ns), np.nan)
            for c in ("x", "y", "z", "yaw", "v", "w", "lat", "lon", "gps_e", "gps_n"):
                out[c] = nan
            out["valid"] = np.zeros(len(t_ns), bool)
            return out
        base = self.t_ns[0]
        tq = (t_ns - base).astype(np.float64)
        tt = (self.t_ns - base).astype(np.float64)
        for c in ("x", "y", "z", "yaw", "v", "w", "lat", "lon", "gps_e", "gps_n"):
            out[c] = np.interp(tq, tt, getattr(self, c))
        j = np.searchsorted(self.t_ns, t_ns, side="right")
        inside = (t_ns >= self.t_ns[0]) & (t_ns <= self.t_ns[-1])
        jj = np.clip(j, 1, len(self) - 1)
        same_seg = self.segment[jj] == self.segment[jj - 1] if len(self) > 1 else np.ones(len(t_ns), bool)
        exact = self.t_ns[np.clip(j - 1, 0, len(self) - 1)] == t_ns
        out["valid"] = inside & (same_seg | exact)
        return out


def _clean_times(
    t: np.ndarray, values: np.ndarray, what: str, source: str, issues: list[Issue], check: slice = slice(None)
):
    """Sort by time, drop rows non-finite in columns ``check`` and duplicate timestamps; report each."""
    finite = np.all(np.isfinite(values[:, check]), axis=1)
    n_bad = int((~finite).sum())
    if n_bad:
        issues.append(Issue("bad_values", f"{source}: dropped {n_bad} {what} samples with NaN or infinite values"))
        t, values = t[finite], values[finite]
    if len(t) > 1 and np.any(np.diff(t) < 0):
        n = int(np.sum(np.diff(t) < 0))
        issues.append(Issue("out_of_order", f"{source}: {n} {what} timestamps out of order; sorted"))
        order = np.argsort(t, kind="stable")
        t, values = t[order], values[order]
    if len(t) > 1:
        dup = np.concatenate([[False], np.diff(t) == 0])
        if dup.any():
            issues.append(
                Issue("duplicate_time", f"{source}: dropped {int(dup.sum())} {what} samples with duplicate timestamps")
            )
            t, values = t[~dup], values[~dup]
    return t, values


def yaw_from_quaternions(q_wxyz: np.ndarray) -> np.ndarray:
    """Yaw (rad) of (N, 4) wxyz quaternions (ZYX convention, z up).

    Same formula as :func:`mimic_core.geometry.yaw_from_quat`, without its
    normalisation: a recorded zero quaternion must not abort reading a whole
    log (atan2 of unnormalised components gives the same yaw otherwise).
    """
    w, x, y, z = q_wxyz.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def build_trajectory(
    pose_t: np.ndarray,
    pose: np.ndarray,
    gps_t: np.ndarray,
    gps: np.ndarray,
    source: str,
    enu_origin: tuple[float, float, float] | None = None,
    issues: list[Issue] | None = None,
    segments: SegmentRule | None = None,
) -> EgoTrajectory:
    """Clean and assemble the trajectory.

    pose_t: (N,) int64 ns; pose: (N, 10) rows of adapters.POSE_FIELDS (velocity
    columns NaN when not measured); gps_t: (M,) int64; gps: (M, 4) lat, lon,
    alt, std. ``enu_origin`` (lat, lon, alt) defaults to the first fix;
    ``segments`` defaults to :func:`split_at_gaps` (gaps reported to ``issues``).
    """
    issues = issues if issues is not None else []
    pose_t = np.asarray(pose_t, np.int64)
    pose = np.asarray(pose, np.float64).reshape(-1, 10)
    gps_t = np.asarray(gps_t, np.int64)
    gps = np.asarray(gps, np.float64).reshape(-1, 4)

    # GPS: valid fixes only (std may be NaN: unknown, that is fine).
    if len(gps_t):
        gps_t, gps = _clean_times(gps_t, gps, "GPS", source, issues, check=slice(0, 3))
    enu = None
    origin = None
    gps_en = np.zeros((0, 2))
    if len(gps_t):
        origin = enu_origin or (float(gps[0, 0]), float(gps[0, 1]), float(gps[0, 2]))
        enu = LocalENU(*origin)
        gps_en = enu.to_enu(gps[:, 0], gps[:, 1], gps[:, 2])[:, :2]

    pose_from_gps = False
    if len(pose_t):
        twist_cols = pose[:, 7:10]
        measured = np.all(np.isfinite(twist_cols), axis=1)
        # NaN velocities mean "not measured" (pose-only schemas); infinities are bad values.
        n_inf = int(np.any(np.isinf(twist_cols), axis=1).sum())
        if n_inf:
            issues.append(
                Issue(
                    "bad_values",
                    f"{source}: {n_inf} pose samples have infinite velocities; "
                    "speed and yaw rate there are derived from the positions instead",
                )
            )
        # Only position and orientation must be finite; missing velocities are derived.
        rows = np.column_stack([pose[:, :7], np.where(measured[:, None], twist_cols, 0.0), measured])
        pose_t, vals_clean = _clean_times(pose_t, rows, "pose", source, issues)
        x, y, z = vals_clean[:, 0], vals_clean[:, 1], vals_clean[:, 2]
        yaw = yaw_from_quaternions(vals_clean[:, 3:7])
        measured = vals_clean[:, 10] > 0.5
        v, w = vals_clean[:, 7].copy(), vals_clean[:, 9].copy()
    elif len(gps_t):
        # No pose topic: positions from GPS, heading from the direction of travel.
        pose_from_gps = True
        pose_t = gps_t
        x, y = gps_en[:, 0], gps_en[:, 1]
        z = np.zeros(len(x))
        yaw = _heading_from_path(pose_t, x, y)
        measured = np.zeros(len(x), bool)
        v, w = np.zeros(len(x)), np.zeros(len(x))
    else:
        empty = np.zeros(0)
        return EgoTrajectory(
            np.zeros(0, np.int64),
            *(empty,) * 10,
            np.zeros(0, np.int32),
            np.zeros(0, bool),
            np.zeros(0, bool),
            np.zeros(0, bool),
            [],
        )

    yaw = np.unwrap(yaw)
    segment, gaps = segments(pose_t) if segments is not None else split_at_gaps(pose_t, source, issues)
    if not measured.all():
        dv, dw = _differentiate(pose_t, x, y, yaw, segment)
        v = np.where(measured, v, dv)
        w = np.where(measured, w, dw)

    n = len(pose_t)
    lat = np.full(n, np.nan)
    lon = np.full(n, np.nan)
    ge = np.full(n, np.nan)
    gn = np.full(n, np.nan)
    gvalid = np.zeros(n, bool)
    if len(gps_t):
        ge, gn, lat, lon, gvalid = _gps_onto(pose_t, gps_t, gps, gps_en)
    fixes = {}
    if len(gps_t):
        fixes = {"fix_t_ns": gps_t, "fix_e": gps_en[:, 0], "fix_n": gps_en[:, 1], "fix_std": gps[:, 3]}
    return EgoTrajectory(
        pose_t,
        x,
        y,
        z,
        yaw,
        v,
        w,
        lat,
        lon,
        ge,
        gn,
        segment,
        measured,
        gvalid,
        np.full(n, pose_from_gps),
        gaps,
        **fixes,
        enu_origin=origin,
    )


def split_at_gaps(t: np.ndarray, source: str, issues: list[Issue]) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Segment numbers (N,) int32 of cleaned pose times ``t`` (N,), split after every gap longer than
    :data:`GAP_MIN_S` and 5 median periods, and the gaps; a ``time_gap`` Issue names them."""
    if len(t) < 2:
        return np.zeros(len(t), np.int32), []
    dt = np.diff(t)
    thresh = max(GAP_MIN_S * 1e9, 5.0 * float(np.median(dt)))
    gap = dt > thresh
    gaps = [(int(t[i]), int(t[i + 1])) for i in np.flatnonzero(gap)]
    if gaps:
        longest = max(b - a for a, b in gaps) / 1e9
        first = (gaps[0][0] - t[0]) / 1e9
        issues.append(
            Issue(
                "time_gap",
                f"{source}: {len(gaps)} time gap(s) in the pose stream "
                f"(longest {longest:.2f} s, first at {first:.2f} s); the trajectory is split there",
            )
        )
    return np.concatenate([[0], np.cumsum(gap)]).astype(np.int32), gaps


def _differentiate(t, x, y, yaw, segment):
    """Forward speed and yaw rate by central differences within segments."""
    n = len(t)
    v = np.zeros(n)
    w = np.zeros(n)
    if n < 2:
        return v, w
    ts = (t - t[0]) / 1e9
    for s in np.unique(segment):
        idx = np.flatnonzero(segment == s)
        if len(idx) < 2:
            continue
        tt = ts[idx]
        vx = np.gradient(x[idx], tt)
        vy = np.gradient(y[idx], tt)
        v[idx] = vx * np.cos(yaw[idx]) + vy * np.sin(yaw[idx])
        w[idx] = np.gradient(yaw[idx], tt)
    return v, w


def _heading_from_path(t, x, y):
    if len(t) < 2:
        return np.zeros(len(t))
    dx, dy = np.gradient(x), np.gradient(y)
    yaw = np.arctan2(dy, dx)
    # Hold the last heading while (nearly) stationary.
    moving = np.hypot(dx, dy) > 0.05
    if moving.any():
        idx = np.where(moving, np.arange(len(t)), 0)
        np.maximum.accumulate(idx, out=idx)
        first = np.flatnonzero(moving)[0]
        idx[:first] = first
        yaw = yaw[idx]
    return yaw


def _gps_onto(pose_t, gps_t, gps, gps_en):
    """Interpolate GPS (lat, lon, ENU) onto pose times, only between close fixes."""
    base = pose_t[0]
    tq = (pose_t - base).astype(np.float64)
    tg = (gps_t - base).astype(np.float64)
    ge = np.interp(tq, tg, gps_en[:, 0])
    gn = np.interp(tq, tg, gps_en[:, 1])
    lat = np.interp(tq, tg, gps[:, 0])
    lon = np.interp(tq, tg, gps[:, 1])
    j = np.searchsorted(gps_t, pose_t, side="right")
    lo = np.clip(j - 1, 0, len(gps_t) - 1)
    hi = np.clip(j, 0, len(gps_t) - 1)
    near = (pose_t >= gps_t[0]) & (pose_t <= gps_t[-1]) & ((gps_t[hi] - gps_t[lo]) <= GPS_MAX_GAP_S * 1e9)
    for a in (ge, gn, lat, lon):
        a[~near] = np.nan
    return ge, gn, lat, lon, near
