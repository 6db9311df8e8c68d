"""What the simulated robot can hit, and where it may drive.

The robot's footprint is a rectangle ``FOOTPRINT_LENGTH x FOOTPRINT_WIDTH``
metres centred on its pose, long side along its heading. It collides with:

- ``person``: a pedestrian of the scene at that time (a vertical cylinder of
  ``PERSON_RADIUS`` round the walker's centre);
- ``vehicle``: a parked car; ``building``: a facade;
- ``pole``: lamp and traffic-light poles, tree trunks;
- ``obstacle``: hydrants, benches, bins, parked scooters, debris.

Solids count when they reach into the robot's height band (from 3 cm above
the ground to ``ROBOT_HEIGHT``), so lamp heads and foliage overhead do not.
The walkable area is the paved ground a sidewalk robot may use: sidewalks,
curb ramps and their tactile pads, crosswalks, plazas, driveways. Road,
gutters, curbs and grass are not; the robot has left the walkable area when its
centre is on them.
"""

from __future__ import annotations

import math

import numpy as np

from mimic_core.sim.scene import (
    G_DRIVEWAY,
    G_FLOOR,
    G_PLAZA,
    G_RAMP,
    G_SIDEWALK,
    G_TACTILE,
    G_XWALK_GAP,
    G_XWALK_STRIPE,
    M_BENCH,
    M_BIN,
    M_CAR,
    M_FACADE,
    M_FOD,
    M_HYDRANT,
    M_POLE,
    M_SCOOTER,
    M_TRAFFIC_LIGHT,
    M_TRUNK,
    Scene,
)

FOOTPRINT_LENGTH = 0.7
FOOTPRINT_WIDTH = 0.5
ROBOT_HEIGHT = 0.7
PERSON_RADIUS = 0.25
WALKABLE_CODES = np.array([G_SIDEWALK, G_RAMP, G_TACTILE, G_XWALK_STRIPE, G_XWALK_GAP, G_PLAZA, G_DRIVEWAY, G_FLOOR])
_KIND_OF_MATERIAL = {
    M_FACADE: "building",
    M_CAR: "vehicle",
    M_POLE: "pole",
    M_TRUNK: "pole",
    M_TRAFFIC_LIGHT: "pole",
    M_HYDRANT: "obstacle",
    M_BENCH: "obstacle",
    M_BIN: "obstacle",
    M_SCOOTER: "obstacle",
    M_FOD: "obstacle",
}
COLLISION_KINDS = ("person", "vehicle", "building", "pole", "obstacle")


def _in_band(scene: Scene, x, y, z0, z1) -> np.ndarray:
    g = scene.ground_height(x, y)
    return (z1 > g + 0.03) & (z0 < g + ROBOT_HEIGHT)


class Collider:
    """The scene's solids as 2-D footprints, for footprint tests at any pose and time.

    boxes: (Nb, 4) ``[x0, y0, x1, y1]`` with kinds (Nb,); circles: (Nc, 3)
    ``[cx, cy, r]`` with kinds (Nc,). People are read from the scene at each query.
    """

    def __init__(self, scene: Scene, margin: float = 0.0):
        self.scene = scene
        self.margin = float(margin)
        b = scene.boxes
        keep = np.array([int(m) in _KIND_OF_MATERIAL for m in scene.box_mat], bool)
        if len(b):
            keep &= _in_band(scene, (b[:, 0] + b[:, 3]) / 2, (b[:, 1] + b[:, 4]) / 2, b[:, 2], b[:, 5])
        self.boxes = b[keep][:, [0, 1, 3, 4]].reshape(-1, 4)
        self.box_kind = np.array([_KIND_OF_MATERIAL[int(m)] for m in scene.box_mat[keep]], object)
        c = scene.cyls
        keep = np.array([int(m) in _KIND_OF_MATERIAL for m in scene.cyl_mat], bool)
        if len(c):
            keep &= _in_band(scene, c[:, 0], c[:, 1], c[:, 3], c[:, 4])
        self.circles = c[keep][:, :3].reshape(-1, 3)
        self.circle_kind = np.array([_KIND_OF_MATERIAL[int(m)] for m in scene.cyl_mat[keep]], object)

    # -- the walkable area ---------------------------------------------------------
    def walkable(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Whether world points (broadcast arrays) are on walkable ground."""
        return np.isin(self.scene.ground_code(x, y), WALKABLE_CODES)

    # -- solids ----------------------------------------------------------------------
    def static_hit(self, x: float, y: float, yaw: float) -> str | None:
        """The kind of a static solid the footprint at (x, y, yaw) overlaps, or None."""
        return self.static_hits(np.array([[x, y, yaw]]))[0]

    def static_hits(self, poses: np.ndarray, margin: float | None = None) -> list[str | None]:
        """Per pose (P, 3) ``[x, y, yaw]``: the kind of a static solid its footprint (grown by
        ``margin``, default the collider's) overlaps, or None. Vectorised over poses close together."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        m = self.margin if margin is None else float(margin)
        out: list[str | None] = [None] * len(poses)
        if not len(poses):
            return out
        reach = 0.5 * math.hypot(FOOTPRINT_LENGTH, FOOTPRINT_WIDTH) + m
        lo, hi = poses[:, :2].min(0) - reach, poses[:, :2].max(0) + reach
        x, y, yaw = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
        for table, kinds, test in (
            (self.circles, self.circle_kind, _rect_circles),
            (self.boxes, self.box_kind, _rect_boxes),
        ):
            if not len(table):
                continue
            if test is _rect_circles:
                r = table[:, 2]
                near = np.flatnonzero(
                    (table[:, 0] + r > lo[0])
                    & (table[:, 0] - r < hi[0])
                    & (table[:, 1] + r > lo[1])
                    & (table[:, 1] - r < hi[1])
                )
            else:
                near = np.flatnonzero(
                    (table[:, 2] > lo[0]) & (table[:, 0] < hi[0]) & (table[:, 3] > lo[1]) & (table[:, 1] < hi[1])
                )
            if not near.size:
                continue
            hit = test(x, y, yaw, table[near], m)  # (P, n)
            for i in np.flatnonzero(hit.any(axis=1)):
                if out[i] is None:
                    out[i] = str(kinds[near[int(np.argmax(hit[i]))]])
        return out

    def person_hit(self, x: float, y: float, yaw: float, t_ns: int) -> int | None:
        """Index of a pedestrian (of ``scene.pedestrians``) the footprint overlaps at ``t_ns``, or None."""
        st = self.scene.pedestrian_states(t_ns)
        if not len(st):
            return None
        circles = np.concatenate([st[:, :2], np.full((len(st), 1), PERSON_RADIUS)], axis=1)
        hit = _rect_circles(np.array([[x]]), np.array([[y]]), np.array([[yaw]]), circles, self.margin)[0]
        return int(np.argmax(hit)) if hit.any() else None

    def hit(self, x: float, y: float, yaw: float, t_ns: int) -> tuple[str | None, int | None]:
        """(collision kind or None, pedestrian index if a person was hit)."""
        p = self.person_hit(x, y, yaw, t_ns)
        if p is not None:
            return "person", p
        return self.static_hit(x, y, yaw), None


def _rect_circles(x, y, yaw, circles: np.ndarray, margin: float) -> np.ndarray:
    """(P, n): whether footprints at x, y, yaw (P, 1), grown by ``margin``, overlap circles (n, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = circles[None, :, 0] - x, circles[None, :, 1] - y
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    hx, hy = FOOTPRINT_LENGTH / 2 + margin, FOOTPRINT_WIDTH / 2 + margin
    qx, qy = np.clip(lx, -hx, hx), np.clip(ly, -hy, hy)
    return (lx - qx) ** 2 + (ly - qy) ** 2 < circles[None, :, 2] ** 2


def _rect_boxes(x, y, yaw, boxes: np.ndarray, margin: float) -> np.ndarray:
    """(P, n): whether footprints (P, 1), grown by ``margin``, overlap axis-aligned boxes (n, 4): separating axes."""
    c, s = np.cos(yaw), np.sin(yaw)
    hx, hy = FOOTPRINT_LENGTH / 2 + margin, FOOTPRINT_WIDTH / 2 + margin
    ex, ey = np.abs(c) * hx + np.abs(s) * hy, np.abs(s) * hx + np.abs(c) * hy  # extent on the world axes
    bhx, bhy = (boxes[None, :, 2] - boxes[None, :, 0]) / 2, (boxes[None, :, 3] - boxes[None, :, 1]) / 2
    dx, dy = (boxes[None, :, 0] + boxes[None, :, 2]) / 2 - x, (boxes[None, :, 1] + boxes[None, :, 3]) / 2 - y
    sep = (np.abs(dx) > ex + bhx) | (np.abs(dy) > ey + bhy)
    for ax, ay, h in ((c, s, hx), (-s, c, hy)):  # the footprint's own axes
        sep |= np.abs(ax * dx + ay * dy) > h + np.abs(ax) * bhx + np.abs(ay) * bhy
    return ~sep


__all__ = [
    "COLLISION_KINDS",
    "Collider",
    "FOOTPRINT_LENGTH",
    "FOOTPRINT_WIDTH",
    "PERSON_RADIUS",
    "ROBOT_HEIGHT",
    "WALKABLE_CODES",
]
