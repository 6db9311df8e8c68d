"""The route's safe path: its polyline, shifted sideways round the obstacles in the lane.

A route runs along the sidewalk ring lines and crosswalks, where parked
scooters, debris, bins and benches can stand in the robot's way. The safe path
is the route densified every ``STEP_M`` metres with a lateral offset (left +,
within ``+-MAX_OFFSET_M``) chosen by dynamic programming: as near the centre
line as possible, never where the footprint (grown by ``CLEARANCE_M``) touches
a static solid or the centre leaves walkable ground, changing by at most one
``LATERAL_STEP_M`` per step. It is what the scripted oracle follows and where an
intervention puts the robot back. People are not part of it (they move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimic_core.eval.closed_loop.collision import Collider

STEP_M = 0.1
MAX_OFFSET_M = 1.0
LATERAL_STEP_M = 0.04
CLEARANCE_M = 0.08
_BLOCKED = 1e6


@dataclass
class SafePath:
    """Dense poses along a route: ``xy`` (N, 2) m, ``yaw`` (N,) rad, ``s`` (N,) arc length of the route (m)."""

    xy: np.ndarray
    yaw: np.ndarray
    s: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def project(self, x: float, y: float, near: int | None = None, back_m: float = 10.0, ahead_m: float = 20.0) -> int:
        """Index of the nearest path point, searched around index ``near`` (whole path if None)."""
        if near is None:
            lo, hi = 0, len(self.xy)
        else:
            n_back, n_ahead = int(back_m / STEP_M), int(ahead_m / STEP_M)
            lo, hi = max(near - n_back, 0), min(near + n_ahead, len(self.xy))
        d = np.sum((self.xy[lo:hi] - (x, y)) ** 2, axis=1)
        return lo + int(np.argmin(d))

    def plan_ahead(self, x: float, y: float, yaw: float, s0: float, speed: float, steps: int, dt: float) -> np.ndarray:
        """(steps, 3) ``[x, y, psi]`` in the ego frame of pose (x, y, yaw): the path from arc length ``s0``
        on at ``speed`` m/s, a point every ``dt`` s (clamped at the path's end, so it stops there)."""
        s = s0 + speed * dt * np.arange(1, steps + 1)
        pts = self.at_s(s)
        c, sn = np.cos(yaw), np.sin(yaw)
        dx, dy = pts[:, 0] - x, pts[:, 1] - y
        psi = np.interp(np.clip(s, 0, self.length), self.s, np.unwrap(self.yaw)) - yaw
        psi = (psi + np.pi) % (2 * np.pi) - np.pi
        return np.stack([c * dx + sn * dy, -sn * dx + c * dy, psi], -1)

    def at_s(self, s: np.ndarray) -> np.ndarray:
        """(..., 2) points at route arc lengths ``s`` (clamped to the path)."""
        s = np.clip(np.asarray(s, np.float64), 0.0, self.length)
        return np.stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])], -1)


def densify(polyline: np.ndarray, step: float = STEP_M) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 2), segment heading (N,), arc length (N,)) every ~``step`` m along a polyline (K, 2)."""
    pts, yaws = [polyline[:1]], []
    for a, b in zip(polyline[:-1], polyline[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        pts.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
        yaws.append(np.full(n, np.arctan2(b[1] - a[1], b[0] - a[0])))
    yaw = np.concatenate([yaws[0][:1]] + yaws)
    p = np.concatenate(pts)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return p, yaw, s


def plan_safe_path(polyline: np.ndarray, collider: Collider) -> SafePath | None:
    """The safe path along ``polyline`` (K, 2), or None where the obstacles leave no way through."""
    p, yaw, s = densify(np.asarray(polyline, np.float64))
    n = np.stack([-np.sin(yaw), np.cos(yaw)], 1)
    offs = np.arange(-MAX_OFFSET_M, MAX_OFFSET_M + 1e-9, LATERAL_STEP_M)
    centre = int(np.argmin(np.abs(offs)))
    cand = p[:, None, :] + n[:, None, :] * offs[None, :, None]  # (N, M, 2)
    free = collider.walkable(cand[..., 0], cand[..., 1])
    for k in _points_near_solids(p, collider):
        idx = np.flatnonzero(free[k])
        poses = np.concatenate([cand[k, idx], np.full((len(idx), 1), yaw[k])], axis=1)
        hits = collider.static_hits(poses, margin=CLEARANCE_M)
        free[k, idx[[h is not None for h in hits]]] = False
    if not (free[0, centre] and free[-1, centre]):
        return None
    cost = np.where(free, np.abs(offs)[None, :], _BLOCKED)
    total = np.full_like(cost, np.inf)
    back = np.zeros(cost.shape, np.int64)
    total[0, centre] = cost[0, centre]
    M = len(offs)
    for k in range(1, len(p)):
        prev = total[k - 1]
        stacked = np.stack([np.concatenate([[np.inf], prev[:-1]]), prev, np.concatenate([prev[1:], [np.inf]])])
        j = np.argmin(stacked, axis=0)
        total[k] = stacked[j, np.arange(M)] + cost[k]
        back[k] = np.arange(M) + (j - 1)
    if total[-1, centre] >= _BLOCKED:
        return None
    m = np.empty(len(p), np.int64)
    m[-1] = centre
    for k in range(len(p) - 1, 0, -1):
        m[k - 1] = back[k, m[k]]
    xy = p + n * offs[m][:, None]
    d = np.gradient(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    return SafePath(xy=xy, yaw=heading, s=s)


def _points_near_solids(p: np.ndarray, collider: Collider, reach: float = MAX_OFFSET_M + 1.0) -> np.ndarray:
    """Indices of path points with a static solid within ``reach`` (+ its own size) metres."""
    near = np.zeros(len(p), bool)
    if len(collider.circles):
        c = collider.circles
        for lo in range(0, len(p), 2048):
            q = p[lo : lo + 2048]
            d = np.hypot(q[:, None, 0] - c[None, :, 0], q[:, None, 1] - c[None, :, 1]) - c[None, :, 2]
            near[lo : lo + 2048] |= (d < reach).any(axis=1)
    if len(collider.boxes):
        b = collider.boxes
        for lo in range(0, len(p), 2048):
            q = p[lo : lo + 2048]
            dx = np.maximum(np.maximum(b[None, :, 0] - q[:, None, 0], q[:, None, 0] - b[None, :, 2]), 0.0)
            dy = np.maximum(np.maximum(b[None, :, 1] - q[:, None, 1], q[:, None, 1] - b[None, :, 3]), 0.0)
            near[lo : lo + 2048] |= (np.hypot(dx, dy) < reach).any(axis=1)
    return np.flatnonzero(near)


__all__ = ["SafePath", "densify", "plan_safe_path"]
