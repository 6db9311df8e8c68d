"""Route-style goals: the waypoints a deployed robot (and the closed loop) is handed, and which is current.

One home for the rule that both the closed-loop runner and curation's ``waypoint``
goal strategy follow, so that a policy trains on the goals it will be given:

- a route is a polyline; its **waypoints** are its corners (and its end), each
  leg split evenly so that no waypoint is more than ``WAYPOINT_SPACING_M`` from
  the next (:func:`waypoints_of`);
- the **current** waypoint is the first one not yet reached: within
  ``WAYPOINT_REACHED_M`` of the robot, or passed along the route (the robot's arc
  length is within ``WAYPOINT_PASS_M`` of it) (:func:`current_waypoint`).

Curation has no route, only the recorded path, so :func:`path_corners` recovers
one: the path simplified (Douglas-Peucker) to its corners, which is what a route
planner would have drawn for that drive.
"""

from __future__ import annotations

import math

import numpy as np

#: no waypoint is farther than this from the next (metres)
WAYPOINT_SPACING_M = 12.0
#: a waypoint within this of the robot is reached (metres); also the closed loop's goal radius
WAYPOINT_REACHED_M = 1.5
#: a waypoint is passed once the robot's arc length along the route is within this of it (metres)
WAYPOINT_PASS_M = 1.0
#: Douglas-Peucker tolerance that turns a recorded drive into its route's corners (metres): above the
#: driver's weaving and obstacle detours' lateral size, below a block corner's cut
CORNER_TOLERANCE_M = 1.2


def waypoints_of(poly: np.ndarray, spacing: float = WAYPOINT_SPACING_M) -> tuple[np.ndarray, np.ndarray]:
    """``poly`` (K, 2) m -> (waypoints (W, 2), their arc lengths (W,)): its corners and end, each leg
    split evenly into pieces of at most ``spacing`` m."""
    out, out_s, s0 = [], [], 0.0
    for a, b in zip(poly[:-1], poly[1:]):
        L = float(np.linalg.norm(b - a))
        n = max(int(math.ceil(L / spacing - 1e-9)), 1)
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
            out_s.append(s0 + L * k / n)
        s0 += L
    return np.array(out, np.float64).reshape(-1, 2), np.array(out_s, np.float64)


def current_waypoint(
    s: float, x: float, y: float, waypoints: np.ndarray, waypoint_s: np.ndarray, start: int = 0
) -> int:
    """Index of the first waypoint from ``start`` on that the robot at arc length ``s`` (m) and position
    (x, y) has neither reached nor passed; the last waypoint if it has done both to every other."""
    last = len(waypoints) - 1
    wp = int(start)
    while wp < last and (
        s >= waypoint_s[wp] - WAYPOINT_PASS_M
        or math.hypot(waypoints[wp][0] - x, waypoints[wp][1] - y) < WAYPOINT_REACHED_M
    ):
        wp += 1
    return wp


def path_corners(xy: np.ndarray, tolerance: float = CORNER_TOLERANCE_M) -> np.ndarray:
    """Indices into ``xy`` (N, 2) of the Douglas-Peucker simplification's vertices (first and last included)."""
    n = len(xy)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        p, q = xy[a], xy[b]
        d = q - p
        L = float(np.hypot(*d))
        seg = xy[a + 1 : b] - p
        dist = np.abs(d[0] * seg[:, 1] - d[1] * seg[:, 0]) / L if L > 1e-9 else np.hypot(seg[:, 0], seg[:, 1])
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            m = a + 1 + k
            keep[m] = True
            stack += [(a, m), (m, b)]
    return np.flatnonzero(keep)


def route_goals_along(
    xy: np.ndarray, spacing: float = WAYPOINT_SPACING_M, tolerance: float = CORNER_TOLERANCE_M
) -> np.ndarray:
    """For every pose of a recorded path ``xy`` (N, 2) m (in driving order), the (N, 2) route goal the
    closed loop would hand the robot there: the current waypoint of the route through the path's corners.

    The robot's progress along that route is its projection onto the route's leg it is on (as the closed
    loop projects onto its path), not the path's own arc length, which the driver's weaving, GPS noise
    and reversing would inflate until waypoints count as passed too early.
    """
    n = len(xy)
    if n == 0:
        return np.zeros((0, 2))
    step = np.hypot(*np.diff(xy, axis=0).T) if n > 1 else np.zeros(0)
    moving = np.concatenate([[True], step > 1e-3])  # parked poses add no corner
    idx = np.flatnonzero(moving)
    if len(idx) < 2:
        return np.repeat(xy[-1:], n, axis=0)
    corners = idx[path_corners(xy[idx], tolerance)]
    corners[0], corners[-1] = 0, n - 1
    poly = xy[corners]
    legs = np.diff(poly, axis=0)
    leg_len = np.hypot(legs[:, 0], legs[:, 1])
    leg_s = np.concatenate([[0.0], np.cumsum(leg_len)])
    # the leg each pose is on: between the corners its index lies between
    k = np.clip(np.searchsorted(corners, np.arange(n), "right") - 1, 0, len(legs) - 1)
    u = legs[k] / np.maximum(leg_len[k], 1e-9)[:, None]
    along = np.clip(np.einsum("ij,ij->i", xy - poly[k], u), 0.0, leg_len[k])
    s = leg_s[k] + along
    wps, wps_s = waypoints_of(poly, spacing)
    out = np.empty((n, 2))
    wp = 0
    for i in range(n):
        wp = current_waypoint(s[i], xy[i, 0], xy[i, 1], wps, wps_s, wp)
        out[i] = wps[wp]
    return out


__all__ = [
    "CORNER_TOLERANCE_M",
    "WAYPOINT_PASS_M",
    "WAYPOINT_REACHED_M",
    "WAYPOINT_SPACING_M",
    "current_waypoint",
    "path_corners",
    "route_goals_along",
    "waypoints_of",
]
