"""Where a person who crosses a sidewalk leg walks: along its yard side, then across to the curb.

Both kinds of world use this one rule: the people of recorded logs who cross a route leg
(:mod:`mimic_core.sim.world`) and the crossing pedestrians of the closed-loop routes
(:mod:`mimic_core.eval.closed_loop.pedestrians`). Such a person walks along the yard side of
the sidewalk (away from the road), turns, crosses the robot's path to the curb and comes back.

Where the yard is open (a lawn), the lane along it is ``YARD_STEP_M`` beyond the sidewalk's
edge. Where the yard is built up (a facade on the edge of the sidewalk), that lane would run
inside the building: the person would walk through the wall unseen and step out of it in front
of the robot, which no camera can see coming. There the lane is ``EDGE_INSET_M`` inside the
sidewalk's edge, along the wall (twice that where a bench or a bin stands by the wall). The
curb end moves inside the edge the same way if a pole, a tree or a parked car stands where it
would be.
"""

from __future__ import annotations

import numpy as np

from mimic_core.sim.scene import Scene

YARD_STEP_M = 0.4
"""How far beyond the sidewalk's yard edge the lane runs where the yard is open (m)."""
EDGE_INSET_M = 0.35
"""How far inside the sidewalk's edge the lane (or the curb end) runs where beyond it is solid (m)."""
PERSON_CLEARANCE_M = 0.3
"""A person's half width and a little: a lane point closer than this to a solid is blocked (m)."""
_BAND = (0.3, 1.2)
"""Solids count when they reach into this band above the ground (m): a body's, not feet or heads."""


def yard_side(scene: Scene, p: np.ndarray, normal: np.ndarray, sidewalk_w: float) -> float:
    """+1 if the yard (raised ground away from the road) lies along ``normal`` from the centre-line
    point ``p``, else -1 (probed 2.5 m beyond the sidewalk's edges)."""
    probe = sidewalk_w / 2 + 2.5
    left = scene.ground_height(*(p + normal * probe)) > 0
    right = scene.ground_height(*(p - normal * probe)) > 0
    return 1.0 if left and not right else -1.0 if right and not left else (1.0 if left else -1.0)


def blocked(scene: Scene, points: np.ndarray, clearance: float = PERSON_CLEARANCE_M) -> np.ndarray:
    """(N,) whether each world point (N, 2) is within ``clearance`` m of a box's or cylinder's
    footprint that reaches into a standing person's body band (facades, cars, poles, trunks, benches)."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    out = np.zeros(len(pts), bool)
    if not len(pts):
        return out
    g = np.asarray(scene.ground_height(pts[:, 0], pts[:, 1]), np.float64).reshape(-1, 1)
    x, y = pts[:, 0:1], pts[:, 1:2]
    b = scene.boxes
    if len(b):
        band = (b[None, :, 2] < g + _BAND[1]) & (b[None, :, 5] > g + _BAND[0])
        dx = np.maximum(np.maximum(b[None, :, 0] - x, x - b[None, :, 3]), 0.0)
        dy = np.maximum(np.maximum(b[None, :, 1] - y, y - b[None, :, 4]), 0.0)
        out |= (band & (np.hypot(dx, dy) < clearance)).any(axis=1)
    c = scene.cyls
    if len(c):
        band = (c[None, :, 3] < g + _BAND[1]) & (c[None, :, 4] > g + _BAND[0])
        d = np.hypot(c[None, :, 0] - x, c[None, :, 1] - y) - c[None, :, 2]
        out |= (band & (d < clearance)).any(axis=1)
    return out


def crossing_walk(
    scene: Scene, p: np.ndarray, tangent: np.ndarray, sidewalk_w: float, lead: float, curb_step: float
) -> tuple[np.ndarray, float]:
    """The (3, 2) path ``[start, yard, curb]`` of someone who crosses the leg at centre-line point
    ``p`` (world m; ``tangent``: the leg's unit direction), and the yard end's distance from the
    centre line (m). Draws no random numbers: a world's other people stay as they were.

    ``lead``: metres along ``tangent`` from the yard end to where the walk starts (negative: behind);
    ``curb_step``: how far beyond the road-side edge the crossing ends where that is clear. The lane
    along the yard runs ``YARD_STEP_M`` beyond the yard edge unless any of it is :func:`blocked`,
    then ``EDGE_INSET_M`` (or twice that) inside the edge."""
    p, t = np.asarray(p, np.float64), np.asarray(tangent, np.float64)
    n = np.array([-t[1], t[0]])
    side = yard_side(scene, p, n, sidewalk_w)
    along = np.linspace(0.0, lead, max(2, int(abs(lead) / 0.25) + 1))[:, None] * t
    lanes = [sidewalk_w / 2 + YARD_STEP_M] + [sidewalk_w / 2 - k * EDGE_INSET_M for k in (1, 2)]
    hits = [int(blocked(scene, p + n * side * off + along).sum()) for off in lanes]
    yard_off = lanes[hits.index(min(hits))]  # the outermost clear lane, else the least blocked
    curb = p - n * side * (sidewalk_w / 2 + curb_step)
    if blocked(scene, curb[None])[0]:
        curb = p - n * side * (sidewalk_w / 2 - EDGE_INSET_M)
    yard = p + n * side * yard_off
    return np.stack([yard + t * lead, yard, curb]), float(yard_off)


__all__ = ["EDGE_INSET_M", "PERSON_CLEARANCE_M", "YARD_STEP_M", "blocked", "crossing_walk", "yard_side"]
