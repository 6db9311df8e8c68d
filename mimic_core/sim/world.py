"""Procedural sidewalk neighbourhood from a seed: :func:`generate_scene`.

A grid of blocks (the outer ring is scenery, the robot's route runs around and
between the inner blocks). From each block's edge inwards: curb, an optional
grass strip, the sidewalk, a front yard or a plaza, then buildings. Roads have
gutters, dashed centre lines and zebra crosswalks where the sidewalks meet the
road, with lowered curb ramps (tactile pads) at both ends. Street furniture:
lamps, trees, hydrants, benches, bins, parked scooters, debris, traffic lights,
parked cars. Pedestrians walk along the route (towards and away from the
robot), across the crosswalks, or stand at the edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.sim.crossers import crossing_walk
from mimic_core.sim.scene import (
    G_CURB,
    G_DRIVEWAY,
    G_GRASS,
    G_GUTTER,
    G_MARK_YELLOW,
    G_PLAZA,
    G_RAMP,
    G_ROAD,
    G_SIDEWALK,
    G_TACTILE,
    G_XWALK_GAP,
    G_XWALK_STRIPE,
    LIGHTINGS,
    M_BENCH,
    M_BIN,
    M_CAR,
    M_CAR_GLASS,
    M_FACADE,
    M_FOD,
    M_FOLIAGE,
    M_HYDRANT,
    M_LAMP,
    M_POLE,
    M_SCOOTER,
    M_TRAFFIC_LIGHT,
    M_TRUNK,
    RAISED_H,
    RASTER_RES,
    Pedestrian,
    Scene,
)

_FACADES = [
    (0.45, 0.22, 0.16),
    (0.55, 0.30, 0.20),
    (0.62, 0.56, 0.46),
    (0.70, 0.66, 0.58),
    (0.50, 0.50, 0.50),
    (0.80, 0.78, 0.72),
    (0.45, 0.50, 0.55),
    (0.62, 0.52, 0.38),
    (0.36, 0.30, 0.28),
    (0.70, 0.60, 0.50),
]
_CARS = [
    (0.55, 0.05, 0.05),
    (0.05, 0.10, 0.35),
    (0.75, 0.75, 0.75),
    (0.08, 0.08, 0.08),
    (0.85, 0.85, 0.82),
    (0.30, 0.32, 0.35),
    (0.10, 0.25, 0.12),
]
_SHIRTS = [
    (0.55, 0.08, 0.08),
    (0.08, 0.15, 0.45),
    (0.75, 0.75, 0.72),
    (0.08, 0.08, 0.08),
    (0.15, 0.40, 0.20),
    (0.70, 0.55, 0.10),
    (0.45, 0.25, 0.50),
    (0.35, 0.35, 0.38),
]
_PANTS = [(0.08, 0.10, 0.22), (0.06, 0.06, 0.06), (0.35, 0.30, 0.22), (0.25, 0.25, 0.27), (0.15, 0.18, 0.35)]
_SKINS = [(0.75, 0.55, 0.42), (0.55, 0.38, 0.26), (0.36, 0.24, 0.16), (0.80, 0.62, 0.50), (0.10, 0.08, 0.06)]


def _snap(v: float) -> float:
    return round(round(v / RASTER_RES) * RASTER_RES, 4)


class _Builder:
    def __init__(self) -> None:
        self.rects: list = []
        self.boxes: list = []
        self.cyls: list = []
        self.sph: list = []
        self.lights: list = []

    def rect(self, code, x0, y0, x1, y1):
        self.rects.append((code, _snap(min(x0, x1)), _snap(min(y0, y1)), _snap(max(x0, x1)), _snap(max(y0, y1))))

    def box(self, x0, y0, z0, x1, y1, z1, mat, rgb):
        self.boxes.append(((min(x0, x1), min(y0, y1), z0, max(x0, x1), max(y0, y1), z1), mat, rgb))

    def cyl(self, cx, cy, r, z0, z1, mat, rgb):
        self.cyls.append(((cx, cy, r, z0, z1), mat, rgb))

    def sphere(self, cx, cy, cz, r, mat, rgb):
        self.sph.append(((cx, cy, cz, r), mat, rgb))


def _jitter(rgb, rng, amount=0.08):
    return tuple(float(np.clip(c * (1.0 + rng.uniform(-amount, amount)), 0.0, 1.0)) for c in rgb)


def generate_scene(
    seed: int,
    lighting: str = "day",
    route_length_m: float = 400.0,
    t0_ns: int = 0,
    n_blocks: int = 5,
    n_pedestrians: int | None = None,
) -> Scene:
    """Build a neighbourhood and a route through it, deterministically from ``seed``.

    n_blocks: blocks per side (>= 3; the outer ring is scenery). route_length_m:
    the route is at least this long. t0_ns: scene time zero (pedestrians).
    """
    if n_blocks < 3:
        raise ConfigError(f"generate_scene: n_blocks must be >= 3, got {n_blocks}")
    if lighting not in LIGHTINGS:
        raise ConfigError(f"generate_scene: lighting must be one of {LIGHTINGS}, got {lighting!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5157]))
    BW, BH, RW = _snap(rng.uniform(48, 72)), _snap(rng.uniform(38, 58)), _snap(rng.uniform(8.5, 11.5))
    curb_w = 0.3
    grass_w = _snap(rng.uniform(0.9, 1.8)) if rng.random() < 0.75 else 0.0
    sw = _snap(rng.uniform(1.9, 2.8))
    s_off = round(curb_w + grass_w + sw / 2.0, 4)
    px, py = BW + RW, BH + RW
    ox, oy = _snap(-(n_blocks * px - RW) / 2.0), _snap(-(n_blocks * py - RW) / 2.0)
    bx0 = [round(ox + i * px, 4) for i in range(n_blocks)]
    by0 = [round(oy + j * py, 4) for j in range(n_blocks)]
    bounds = (_snap(ox - RW), _snap(oy - RW), _snap(ox + n_blocks * px), _snap(oy + n_blocks * py))
    b = _Builder()
    b.rect(G_ROAD, *bounds)

    # centre lines: dashed yellow along each road, between intersections
    for i in range(n_blocks + 1):
        xc = ox + i * px - RW / 2.0
        for j in range(n_blocks):
            for y in np.arange(by0[j] + 2.0, by0[j] + BH - 2.0, 6.0):
                b.rect(G_MARK_YELLOW, xc - 0.05, y, xc + 0.05, min(y + 3.0, by0[j] + BH - 2.0))
    for j in range(n_blocks + 1):
        yc = oy + j * py - RW / 2.0
        for i in range(n_blocks):
            for x in np.arange(bx0[i] + 2.0, bx0[i] + BW - 2.0, 6.0):
                b.rect(G_MARK_YELLOW, x, yc - 0.05, min(x + 3.0, bx0[i] + BW - 2.0), yc + 0.05)

    blocks = [_Block(i, j, bx0[i], by0[j], bx0[i] + BW, by0[j] + BH) for i in range(n_blocks) for j in range(n_blocks)]
    for _, _, x0, y0, x1, y1 in blocks:
        b.rect(G_GUTTER, x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5)

    # crosswalks on the continuation of every ring line across the roads
    xw = 3.0
    for i in range(n_blocks - 1):
        xa, xb = bx0[i] + BW, bx0[i + 1]
        for j in range(n_blocks):
            for yl in (by0[j] + s_off, by0[j] + BH - s_off):
                b.rect(G_XWALK_GAP, xa, yl - xw / 2, xb, yl + xw / 2)
                for x in np.arange(xa + 0.3, xb - 0.5, 1.0):
                    b.rect(G_XWALK_STRIPE, x, yl - xw / 2, x + 0.5, yl + xw / 2)
    for j in range(n_blocks - 1):
        ya, yb = by0[j] + BH, by0[j + 1]
        for i in range(n_blocks):
            for xl in (bx0[i] + s_off, bx0[i] + BW - s_off):
                b.rect(G_XWALK_GAP, xl - xw / 2, ya, xl + xw / 2, yb)
                for y in np.arange(ya + 0.3, yb - 0.5, 1.0):
                    b.rect(G_XWALK_STRIPE, xl - xw / 2, y, xl + xw / 2, y + 0.5)

    street = _Street(
        curb_w=curb_w, grass_w=grass_w, sidewalk_w=sw, ring_offset=s_off, crosswalk_w=xw, n_blocks=n_blocks
    )
    for blk in blocks:
        _block(b, rng, street, blk)

    # the route: a walk on the lattice of ring-line corners of the inner blocks
    X = sorted(v for i in range(1, n_blocks - 1) for v in (bx0[i] + s_off, bx0[i] + BW - s_off))
    Y = sorted(v for j in range(1, n_blocks - 1) for v in (by0[j] + s_off, by0[j] + BH - s_off))
    route = _route(rng, X, Y, route_length_m)

    scene = Scene(
        seed=int(seed),
        lighting=lighting,
        t0_ns=int(t0_ns),
        bounds=bounds,
        layout={
            "block_w": BW,
            "block_h": BH,
            "road_w": RW,
            "n_blocks": n_blocks,
            "origin": [ox, oy],
            "curb_w": curb_w,
            "grass_w": grass_w,
            "sidewalk_w": sw,
            "ring_offset": s_off,
            "raised_h": RAISED_H,
            "crosswalk_w": xw,
        },
        ground_rects=np.array(b.rects, np.float64).reshape(-1, 5),
        boxes=np.array([r[0] for r in b.boxes]).reshape(-1, 6),
        box_mat=np.array([r[1] for r in b.boxes], np.int32),
        box_rgb=np.array([r[2] for r in b.boxes], np.float32).reshape(-1, 3),
        cyls=np.array([r[0] for r in b.cyls]).reshape(-1, 5),
        cyl_mat=np.array([r[1] for r in b.cyls], np.int32),
        cyl_rgb=np.array([r[2] for r in b.cyls], np.float32).reshape(-1, 3),
        spheres=np.array([r[0] for r in b.sph]).reshape(-1, 4),
        sph_mat=np.array([r[1] for r in b.sph], np.int32),
        sph_rgb=np.array([r[2] for r in b.sph], np.float32).reshape(-1, 3),
        lights=np.array(b.lights).reshape(-1, 3),
        route=route,
        geo_origin=(round(34.05 + rng.uniform(-0.05, 0.05), 6), round(-118.25 + rng.uniform(-0.05, 0.05), 6), 90.0),
    )
    scene.pedestrians = _pedestrians(rng, scene, route, sw, n_pedestrians)
    return scene


@dataclass(frozen=True)
class _Street:
    """The cross-section of every block's edge (metres; the same for the whole world, ``Scene.layout``)."""

    curb_w: float
    """The curb, the outermost strip of a block."""
    grass_w: float
    """The grass strip between curb and sidewalk (0: none)."""
    sidewalk_w: float
    ring_offset: float
    """From the block's edge to the middle of the sidewalk (the ring line the route follows)."""
    crosswalk_w: float
    n_blocks: int
    """Blocks per side of the grid (the outer ring is scenery)."""

    @property
    def inner(self) -> float:
        """From the block's edge to the inner edge of the sidewalk (where yards or plazas begin)."""
        return self.curb_w + self.grass_w + self.sidewalk_w


class _Block(NamedTuple):
    """A block of the grid: its grid index (i, j) and its curb edge, the rectangle x0..x1, y0..y1 (m)."""

    i: int
    j: int
    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class _Side:
    """One side of a block as a frame: u runs along the edge (world x or y, from u0 to u1), d is the inset
    from the edge into the block (m; negative: out on the road)."""

    along_x: bool
    """The edge runs along world x (it is the block's bottom or top side)."""
    u0: float
    u1: float
    c: float
    """The edge's world coordinate across (y for a side along x)."""
    n: int
    """+1 or -1: the direction into the block, in world coordinates."""

    def point(self, u, d) -> tuple:
        """World (x, y) of side coordinate u, inset d."""
        return (u, self.c + self.n * d) if self.along_x else (self.c + self.n * d, u)

    def box(self, b: _Builder, u, d, along, across, z0, z1, mat, rgb) -> None:
        """An axis-aligned box centred at side coordinates (u, d): ``along`` x ``across`` m, from z0 to z1."""
        x, y = self.point(u, d)
        hx, hy = (along / 2, across / 2) if self.along_x else (across / 2, along / 2)
        b.box(x - hx, y - hy, z0, x + hx, y + hy, z1, mat, rgb)


def _block(b: _Builder, rng: np.random.Generator, street: _Street, blk: _Block) -> None:
    """Build one block of the grid into ``b``: its ground, and the solids and street lights on it.

    From the curb edge (the rectangle of ``blk``, m) inwards: the ground layers (curb, grass strip,
    sidewalk, yard or plaza; :func:`_block_ground`) and the curb ramps towards the crosswalks; along
    each of its four sides buildings, street lamps, trees, street furniture, clutter on the sidewalk
    and cars parked on the road; traffic lights at its corners. Appends ground rectangles (code,
    x0, y0, x1, y1), boxes (x0, y0, z0, x1, y1, z1), cylinders (x, y, r, z0, z1), spheres (x, y, z, r)
    and lamp positions (x, y, z): metres, z up from road level (raised ground at ``RAISED_H``).

    Draws from ``rng`` in a fixed order (the world of a seed depends on it): keep the order of the
    steps, and of the draws in each, when changing them.
    """
    commercial, d_b = _block_ground(b, rng, street, blk)
    _curb_ramps(b, street, blk)
    x0, y0, x1, y1 = blk.x0, blk.y0, blk.x1, blk.y1
    for side in (
        _Side(True, x0, x1, y0, +1),
        _Side(True, x0, x1, y1, -1),
        _Side(False, y0, y1, x0, +1),
        _Side(False, y0, y1, x1, -1),
    ):
        _buildings(b, rng, street, side, commercial, d_b)
        lo, hi = side.u0 + 6.0, side.u1 - 6.0  # the furnished stretch of the side, clear of the corners
        if hi <= lo:
            continue
        _street_lamps(b, rng, street, side, lo, hi)
        if street.grass_w > 0:
            _trees(b, rng, street, side, lo, hi)
        _street_furniture(b, rng, street, side, lo, hi)
        _sidewalk_clutter(b, rng, street, side, lo, hi)
        _parked_cars(b, rng, side)
    _traffic_lights(b, rng, street, blk)


def _block_ground(b: _Builder, rng: np.random.Generator, street: _Street, blk: _Block) -> tuple[bool, float]:
    """The ground layers of a block, from its edge inwards: (commercial block, inset of its buildings (m)).

    Curb, grass strip (if the world has one), sidewalk, then a plaza (commercial block, buildings at
    the sidewalk) or a grass yard (residential, buildings set back 2-6 m).
    """
    x0, y0, x1, y1 = blk.x0, blk.y0, blk.x1, blk.y1
    b.rect(G_CURB, x0, y0, x1, y1)
    g = street.curb_w
    if street.grass_w > 0:
        b.rect(G_GRASS, x0 + g, y0 + g, x1 - g, y1 - g)
        g += street.grass_w
    b.rect(G_SIDEWALK, x0 + g, y0 + g, x1 - g, y1 - g)
    inner = street.inner
    commercial = rng.random() < 0.4
    setback = 0.0 if commercial else _snap(rng.uniform(2.0, 6.0))
    b.rect(G_PLAZA if commercial else G_GRASS, x0 + inner, y0 + inner, x1 - inner, y1 - inner)
    return commercial, inner + setback


def _curb_ramps(b: _Builder, street: _Street, blk: _Block) -> None:
    """Lowered curb ramps, with a tactile pad at the road, where the ring lines leave the block (to the
    crosswalks; none towards the world's edge)."""
    x0, y0, x1, y1 = blk.x0, blk.y0, blk.x1, blk.y1
    s_off, xw, nb = street.ring_offset, street.crosswalk_w, street.n_blocks
    for yl in (y0 + s_off, y1 - s_off):
        if blk.i > 0:
            b.rect(G_RAMP, x0, yl - xw / 2, x0 + s_off, yl + xw / 2)
            b.rect(G_TACTILE, x0, yl - xw / 2, x0 + 0.6, yl + xw / 2)
        if blk.i < nb - 1:
            b.rect(G_RAMP, x1 - s_off, yl - xw / 2, x1, yl + xw / 2)
            b.rect(G_TACTILE, x1 - 0.6, yl - xw / 2, x1, yl + xw / 2)
    for xl in (x0 + s_off, x1 - s_off):
        if blk.j > 0:
            b.rect(G_RAMP, xl - xw / 2, y0, xl + xw / 2, y0 + s_off)
            b.rect(G_TACTILE, xl - xw / 2, y0, xl + xw / 2, y0 + 0.6)
        if blk.j < nb - 1:
            b.rect(G_RAMP, xl - xw / 2, y1 - s_off, xl + xw / 2, y1)
            b.rect(G_TACTILE, xl - xw / 2, y1 - 0.6, xl + xw / 2, y1)


def _buildings(
    b: _Builder, rng: np.random.Generator, street: _Street, side: _Side, commercial: bool, d_b: float
) -> None:
    """A row of buildings along a side, inset d_b m (one depth for the row), and driveways in the wider gaps
    between residential ones. Commercial: taller, nearly wall to wall."""
    H = RAISED_H
    u0, u1, inner = side.u0, side.u1, street.inner
    u = u0 + d_b + rng.uniform(0, 4)
    depth = rng.uniform(10, 16)
    while u < u1 - d_b - 6:
        w = min(rng.uniform(8, 24), u1 - d_b - u)
        h = rng.uniform(6, 18) if commercial else rng.uniform(4.5, 9)
        rgb = _jitter(_FACADES[rng.integers(len(_FACADES))], rng)
        side.box(b, u + w / 2, d_b + depth / 2, w, depth, H, H + h, M_FACADE, rgb)
        gap = rng.uniform(0.0, 1.5) if commercial else rng.uniform(2.0, 6.0)
        gu = u + w + gap / 2
        if not commercial and gap > 3.2 and u0 + inner + 6 < gu < u1 - inner - 6 and rng.random() < 0.7:
            _driveway(b, street, side, gu, d_b)
        u += w + gap


def _driveway(b: _Builder, street: _Street, side: _Side, gu: float, d_b: float) -> None:
    """A 3 m driveway at side coordinate gu: across the curb, and from the sidewalk to 4 m past the buildings'
    front (the sidewalk between stays sidewalk)."""
    for d_a, d_b2 in ((0.0, street.curb_w + street.grass_w), (street.inner, d_b + 4)):
        xa, ya = side.point(gu - 1.5, d_a)
        xb, yb = side.point(gu + 1.5, d_b2)
        b.rect(G_DRIVEWAY, xa, ya, xb, yb)


def _street_lamps(b: _Builder, rng: np.random.Generator, street: _Street, side: _Side, lo: float, hi: float) -> None:
    """Street lamps at the curb every 24-32 m of side coordinates lo..hi: a 5.5 m pole, a head over the
    sidewalk, and the light (for the renderer's light map) just under it."""
    H, curb_w = RAISED_H, street.curb_w
    for ul in np.arange(lo + rng.uniform(0, 8), hi, rng.uniform(24, 32)):
        x, y = side.point(ul, curb_w + 0.35)
        b.cyl(x, y, 0.08, H, H + 5.5, M_POLE, (0.25, 0.26, 0.27))
        side.box(b, ul, curb_w + 0.7, 0.35, 0.8, H + 5.35, H + 5.55, M_LAMP, (0.3, 0.3, 0.3))
        lx, ly = side.point(ul, curb_w + 0.9)
        b.lights.append((lx, ly, H + 5.3))


def _trees(b: _Builder, rng: np.random.Generator, street: _Street, side: _Side, lo: float, hi: float) -> None:
    """Trees in the grass strip every 8-14 m of lo..hi (a quarter of the places left empty): trunk and crown."""
    H, curb_w, grass_w = RAISED_H, street.curb_w, street.grass_w
    for ut in np.arange(lo + rng.uniform(2, 6), hi, rng.uniform(8, 14)):
        if rng.random() < 0.25:
            continue
        x, y = side.point(ut, curb_w + grass_w / 2)
        th, r = rng.uniform(2.0, 3.0), rng.uniform(1.3, 2.4)  # trunk height, crown radius
        b.cyl(x, y, rng.uniform(0.11, 0.18), H, H + th + r * 0.5, M_TRUNK, _jitter((0.22, 0.15, 0.09), rng))
        b.sphere(x, y, H + th + r * 0.7, r, M_FOLIAGE, _jitter((0.10, 0.22, 0.06), rng, 0.25))


def _street_furniture(
    b: _Builder, rng: np.random.Generator, street: _Street, side: _Side, lo: float, hi: float
) -> None:
    """Somewhere in lo..hi: perhaps a hydrant at the curb and a bench at the sidewalk's inner edge, and up to
    two bins (at the inner edge or the curb)."""
    H, curb_w, inner = RAISED_H, street.curb_w, street.inner
    if rng.random() < 0.5:
        x, y = side.point(rng.uniform(lo, hi), curb_w + 0.4)
        b.cyl(x, y, 0.13, H, H + 0.6, M_HYDRANT, (0.60, 0.06, 0.04))
        b.sphere(x, y, H + 0.6, 0.11, M_HYDRANT, (0.60, 0.06, 0.04))
    if rng.random() < 0.4:
        u = rng.uniform(lo, hi)
        side.box(b, u, inner - 0.35, 1.6, 0.5, H + 0.2, H + 0.5, M_BENCH, _jitter((0.35, 0.20, 0.10), rng))
    for _ in range(rng.integers(0, 3)):
        d = inner - 0.35 if rng.random() < 0.6 else curb_w + 0.45
        u = rng.uniform(lo, hi)
        rgb = [(0.08, 0.25, 0.10), (0.1, 0.1, 0.1), (0.05, 0.12, 0.35)][rng.integers(3)]
        side.box(b, u, d, 0.55, 0.55, H, H + 1.0, M_BIN, rgb)


def _sidewalk_clutter(
    b: _Builder, rng: np.random.Generator, street: _Street, side: _Side, lo: float, hi: float
) -> None:
    """Obstacles on the sidewalk in lo..hi, some in the robot's lane: up to two parked scooters (deck, stem,
    handlebar) and a piece of debris."""
    H, sw, s_off = RAISED_H, street.sidewalk_w, street.ring_offset
    for _ in range(rng.integers(0, 3)):  # parked scooters
        us = rng.uniform(lo, hi)
        d = s_off + rng.choice([-1, 1]) * rng.uniform(0.2, sw / 2 - 0.3)
        rgb = [(0.1, 0.1, 0.1), (0.05, 0.45, 0.15), (0.85, 0.35, 0.05), (0.8, 0.8, 0.8)][rng.integers(4)]
        side.box(b, us, d, 1.1, 0.18, H + 0.06, H + 0.18, M_SCOOTER, rgb)
        x, y = side.point(us + 0.5, d)
        b.cyl(x, y, 0.025, H + 0.1, H + 1.1, M_SCOOTER, (0.15, 0.15, 0.15))
        side.box(b, us + 0.5, d, 0.05, 0.5, H + 1.05, H + 1.1, M_SCOOTER, (0.15, 0.15, 0.15))
    for _ in range(rng.integers(0, 2)):  # debris
        d = s_off + rng.uniform(-sw / 2 + 0.2, sw / 2 - 0.2)
        sz = rng.uniform(0.15, 0.4)
        u = rng.uniform(lo, hi)
        across = sz * rng.uniform(0.6, 1.2)
        rgb = [(0.45, 0.33, 0.2), (0.05, 0.05, 0.05), (0.7, 0.7, 0.68)][rng.integers(3)]
        side.box(b, u, d, sz, across, H, H + sz * 0.6, M_FOD, rgb)


def _parked_cars(b: _Builder, rng: np.random.Generator, side: _Side) -> None:
    """Cars parked on the road along a side (half of the 5.5-9 m slots taken): body and glasshouse."""
    uc = side.u0 + 9.0 + rng.uniform(0, 4)
    while uc < side.u1 - 11.0:
        if rng.random() < 0.5:
            rgb = _jitter(_CARS[rng.integers(len(_CARS))], rng)
            side.box(b, uc, -1.45, 4.4, 1.8, 0.25, 1.0, M_CAR, rgb)
            side.box(b, uc - 0.2, -1.45, 2.4, 1.6, 1.0, 1.45, M_CAR_GLASS, (0.05, 0.06, 0.07))
        uc += rng.uniform(5.5, 9.0)


def _traffic_lights(b: _Builder, rng: np.random.Generator, street: _Street, blk: _Block) -> None:
    """A traffic light (pole and signal head) on half of the block's corners, just inside the curb."""
    H, curb_w = RAISED_H, street.curb_w
    for cx, sx in ((blk.x0, 1), (blk.x1, -1)):
        for cy, sy in ((blk.y0, 1), (blk.y1, -1)):
            if rng.random() < 0.5:
                px_, py_ = cx + sx * (curb_w + 0.3), cy + sy * (curb_w + 0.3)
                b.cyl(px_, py_, 0.1, H, H + 3.3, M_POLE, (0.2, 0.2, 0.18))
                b.box(
                    px_ - 0.16,
                    py_ - 0.16,
                    H + 2.5,
                    px_ + 0.16,
                    py_ + 0.16,
                    H + 3.4,
                    M_TRAFFIC_LIGHT,
                    (0.12, 0.12, 0.05),
                )


def _route(rng, X, Y, length_m) -> np.ndarray:
    """A walk on the ring-corner lattice, no U-turns, at least ``length_m`` long."""
    nx, ny = len(X), len(Y)
    a, bb = int(rng.integers(nx)), int(rng.integers(ny))
    # start on a sidewalk segment: a and its neighbour are in the same block (a//2 pairs)
    dirs = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    d = dirs[int(rng.integers(4))]
    nodes = []
    # begin in the middle of a sidewalk edge behind the first corner
    if d[0] != 0:
        a = (a // 2) * 2 + (0 if d[0] > 0 else 1)
    else:
        bb = (bb // 2) * 2 + (0 if d[1] > 0 else 1)
    total = 0.0
    cur = (a, bb)
    prev_pt = None
    while total < length_m or len(nodes) < 3:
        pt = (X[cur[0]], Y[cur[1]])
        if prev_pt is not None:
            total += math.dist(pt, prev_pt)
        nodes.append(pt)
        prev_pt = pt
        opts = []
        for dd in dirs:
            if dd == (-d[0], -d[1]):
                continue
            na, nb = cur[0] + dd[0], cur[1] + dd[1]
            if 0 <= na < nx and 0 <= nb < ny:
                opts.append(dd)
        if not opts:
            opts = [(-d[0], -d[1])]
        w = np.array([2.2 if dd == d else 1.0 for dd in opts])
        d = opts[int(rng.choice(len(opts), p=w / w.sum()))]
        cur = (cur[0] + d[0], cur[1] + d[1])
    nodes = np.array(nodes, np.float64)
    # start in the middle of the first edge
    nodes[0] = (nodes[0] + nodes[1]) / 2.0
    return nodes


def _pedestrians(rng, scene: Scene, route: np.ndarray, sw: float, n: int | None) -> list:
    peds = []
    n_default = n is None
    n = int(rng.integers(10, 22)) if n is None else n
    seg = np.diff(route, axis=0)
    seglen = np.linalg.norm(seg, axis=1)
    mids = (route[:-1] + route[1:]) / 2
    walkable = [k for k in range(len(seg)) if seglen[k] > 8 and scene.ground_height(*mids[k]) > 0]
    crossings = [k for k in range(len(seg)) if scene.ground_height(*mids[k]) == 0]
    wlen = seglen[walkable] / seglen[walkable].sum() if walkable else None

    def look():
        return dict(
            height=float(rng.uniform(1.5, 1.9)),
            shirt=_SHIRTS[rng.integers(len(_SHIRTS))],
            pants=_PANTS[rng.integers(len(_PANTS))],
            skin=_SKINS[rng.integers(len(_SKINS))],
        )

    for _ in range(n):
        r = rng.random()
        if r < 0.6 and walkable:
            k = walkable[int(rng.choice(len(walkable), p=wlen))]
            dvec = seg[k] / seglen[k]
            nrm = np.array([-dvec[1], dvec[0]])
            off = rng.uniform(-0.6, 0.6) * min(1.0, sw / 2.4)
            a = rng.uniform(0, seglen[k] * 0.5)
            bnd = min(seglen[k], a + rng.uniform(8, 40))
            path = [route[k] + dvec * a + nrm * off, route[k] + dvec * bnd + nrm * off]
            peds.append(
                Pedestrian(
                    path=path,
                    speed=float(rng.uniform(0.9, 1.5)),
                    phase=float(rng.uniform(0, 80)),
                    kind="along",
                    **look(),
                )
            )
        elif r < 0.8 and crossings:
            k = crossings[int(rng.integers(len(crossings)))]
            dvec = seg[k] / seglen[k]
            nrm = np.array([-dvec[1], dvec[0]])
            off = rng.uniform(-1.0, 1.0)
            path = [route[k] - dvec * 1.0 + nrm * off, route[k + 1] + dvec * 1.0 + nrm * off]
            peds.append(
                Pedestrian(
                    path=path,
                    speed=float(rng.uniform(1.1, 1.6)),
                    phase=float(rng.uniform(0, 60)),
                    kind="across",
                    **look(),
                )
            )
        elif walkable:
            k = walkable[int(rng.integers(len(walkable)))]
            dvec = seg[k] / seglen[k]
            nrm = np.array([-dvec[1], dvec[0]])
            off = rng.choice([-1, 1]) * (sw / 2 + 0.1)
            p = route[k] + dvec * rng.uniform(3, seglen[k] - 3) + nrm * off
            peds.append(Pedestrian(path=[p], speed=0.0, phase=0.0, kind="standing", **look()))
    if n_default and walkable:
        peds += _path_crossers(rng, scene, route, sw, walkable, look)
    return peds


def _path_crossers(rng, scene: Scene, route: np.ndarray, sw: float, walkable: list, look) -> list:
    """People who walk to and fro across the sidewalk of a route leg, between the yard side and the curb
    (one per 30 m on average, up to 6 per world, on the first half of the route, which a log's drive
    covers): the robot meets them crossing its path and must yield, as in the closed loop. Where a
    building fronts the sidewalk they walk along its wall (:func:`~mimic_core.sim.crossers.crossing_walk`)."""
    seg = np.diff(route, axis=0)
    seglen = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seglen)])
    out = []
    span = max(0.5 * cum[-1] - 10.0, 0.0)
    for s in np.sort(rng.uniform(10.0, 10.0 + span, min(int(rng.poisson(span / 30.0)), 6))):
        k = int(np.clip(np.searchsorted(cum, s, "right") - 1, 0, len(seg) - 1))
        if k not in walkable or not 3.0 < s - cum[k] < seglen[k] - 3.0:
            continue
        dvec = seg[k] / seglen[k]
        p = route[k] + dvec * (s - cum[k])
        # along the yard side first (the way with more room), then across to the curb and back
        room_ahead, room_behind = seglen[k] - (s - cum[k]), s - cum[k]
        lead = float(np.clip(rng.uniform(5.0, 15.0), 2.0, max(room_ahead, room_behind) - 1.0))
        path, _ = crossing_walk(scene, p, dvec, sw, lead if room_ahead >= room_behind else -lead, curb_step=0.5)
        out.append(
            Pedestrian(
                path=path,
                speed=float(rng.uniform(0.9, 1.4)),
                phase=float(rng.uniform(0, 2 * (lead + np.linalg.norm(path[1] - path[2])))),
                kind="across_path",
                **look(),
            )
        )
    return out
