"""The serialisable scene: a static sidewalk world plus pedestrians as a function of time.

A :class:`Scene` is plain data (arrays and lists) that :meth:`Scene.to_dict`
turns into JSON and :meth:`Scene.from_dict` reads back; everything the
renderer derives from it (the ground raster, the night light map) is rebuilt
from that data, so a scene stored in a log re-renders identically from any
pose at any time.

World frame: ENU metres, z up; the road surface is at z = 0 and raised ground
(curbs, sidewalks, grass, driveways) at ``z = RAISED_H``. Everything is
axis-aligned (a Manhattan grid), which keeps ray casting exact and cheap.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.semantics import CocoClass

if TYPE_CHECKING:
    import numpy.typing as npt

RAISED_H = 0.15
"""Height of curbs, sidewalks and grass above the road surface (metres)."""
RASTER_RES = 0.1
"""Ground raster cell size (metres); ground rectangles are snapped to it."""

# -- ground codes (internal, one uint8 per raster cell) ---------------------------
G_ROAD, G_MARK_WHITE, G_MARK_YELLOW, G_GUTTER, G_XWALK_STRIPE, G_XWALK_GAP = 0, 1, 2, 3, 4, 5
G_CURB, G_SIDEWALK, G_GRASS, G_DRIVEWAY, G_RAMP, G_TACTILE, G_PLAZA, G_FLOOR = 6, 7, 8, 9, 10, 11, 12, 13
N_GROUND = 14
# class id, raised (1) or road level (0), albedo (linear rgb)
GROUND_TABLE = [
    (CocoClass.GROUND_ROAD, 0, (0.16, 0.16, 0.17)),
    (CocoClass.GROUND_ROAD, 0, (0.78, 0.78, 0.76)),
    (CocoClass.GROUND_ROAD, 0, (0.80, 0.62, 0.18)),
    (CocoClass.GROUND_ROAD_GUTTER, 0, (0.36, 0.35, 0.33)),
    (CocoClass.GROUND_CROSSWALK, 0, (0.80, 0.80, 0.78)),
    (CocoClass.GROUND_CROSSWALK, 0, (0.17, 0.17, 0.18)),
    (CocoClass.GROUND_CURB, 1, (0.55, 0.54, 0.51)),
    (CocoClass.GROUND_SIDEWALK, 1, (0.46, 0.45, 0.43)),
    (CocoClass.GROUND_NATURAL, 1, (0.13, 0.24, 0.07)),
    (CocoClass.GROUND_DRIVEWAY, 1, (0.40, 0.38, 0.35)),
    (CocoClass.GROUND_SIDEWALK, 0, (0.48, 0.47, 0.45)),
    (CocoClass.GROUND_SIDEWALK, 0, (0.70, 0.55, 0.12)),
    (CocoClass.GROUND_SIDEWALK, 1, (0.42, 0.37, 0.33)),
    (CocoClass.STATIC_STRUCTURE, 1, (0.30, 0.28, 0.26)),
]
GROUND_CLASS = np.array([int(r[0]) for r in GROUND_TABLE], np.uint8)
GROUND_RAISED = np.array([r[1] for r in GROUND_TABLE], np.uint8)
GROUND_ALBEDO = np.array([r[2] for r in GROUND_TABLE], np.float32)

# -- materials of solid primitives ------------------------------------------------
(
    M_FACADE,
    M_TRUNK,
    M_FOLIAGE,
    M_POLE,
    M_HYDRANT,
    M_BENCH,
    M_BIN,
    M_SCOOTER,
    M_FOD,
    M_CAR,
    M_CAR_GLASS,
    M_TRAFFIC_LIGHT,
    M_LAMP,
    M_PED_LEGS,
    M_PED_TORSO,
    M_PED_HEAD,
) = range(16)
N_MATERIALS = 16
MATERIAL_CLASS = np.array(
    [
        CocoClass.STATIC_STRUCTURE,
        CocoClass.VEGETATION_OBSTACLE,
        CocoClass.VEGETATION_OBSTACLE,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.OBJECT_FOD,
        CocoClass.ACTOR_VEHICLE,
        CocoClass.ACTOR_VEHICLE,
        CocoClass.OBJECT_TRAFFIC_LIGHT,
        CocoClass.OBJECT_OBSTACLE,
        CocoClass.ACTOR_PERSON,
        CocoClass.ACTOR_PERSON,
        CocoClass.ACTOR_PERSON,
    ],
    np.uint8,
)
LIGHTINGS = ("day", "dusk", "night")


def _smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class Pedestrian:
    """A person walking back and forth along a polyline (``speed`` 0: standing).

    path: (K, 2) world metres; speed m/s; phase: metres along the ping-pong
    cycle (length 2 x path length) at scene time 0; height metres; colours rgb.

    detours: sidesteps off the path, each ``[t0_s, t1_s, ramp_s, dx, dy]``: the
    person is displaced by the world vector (dx, dy) metres from scene time
    ``t0_s`` to ``t1_s``, easing in over the ``ramp_s`` seconds before and out
    over those after (smoothstep); overlapping detours add. Recorded logs use
    them to keep people clear of the robot (:mod:`mimic_core.sim.clearance`).
    """

    path: np.ndarray
    speed: float
    phase: float
    height: float = 1.7
    shirt: tuple = (0.5, 0.1, 0.1)
    pants: tuple = (0.1, 0.1, 0.2)
    skin: tuple = (0.6, 0.45, 0.35)
    kind: str = "along"
    detours: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.path = np.asarray(self.path, np.float64).reshape(-1, 2)
        self.detours = [[float(v) for v in d] for d in self.detours]
        for d in self.detours:
            if len(d) != 5 or not (d[0] <= d[1] and d[2] > 0 and all(math.isfinite(v) for v in d)):
                raise ConfigError(f"Pedestrian: a detour is [t0_s, t1_s, ramp_s > 0, dx, dy] with t0 <= t1, got {d!r}")
        seg = np.linalg.norm(np.diff(self.path, axis=0), axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def offset(self, t_s: float) -> tuple[float, float]:
        """The sidestep (dx, dy) metres off the path at scene time ``t_s`` (the sum of the detours)."""
        dx = dy = 0.0
        for t0, t1, ramp, ox, oy in self.detours:
            if t0 - ramp < t_s < t1 + ramp:
                w = _smoothstep((t_s - (t0 - ramp)) / ramp) if t_s < t0 else _smoothstep(((t1 + ramp) - t_s) / ramp)
                dx += w * ox
                dy += w * oy
        return dx, dy

    def state(self, t_s: float) -> tuple[float, float, float, float]:
        """(x, y, heading, distance walked) at scene time ``t_s`` seconds (detours included)."""
        x, y, hd, walked = self.path_state(t_s)
        if self.detours:
            dx, dy = self.offset(t_s)
            x, y = x + dx, y + dy
        return x, y, hd, walked

    def path_state(self, t_s: float) -> tuple[float, float, float, float]:
        """(x, y, heading, distance walked) on the path at scene time ``t_s`` seconds, without detours."""
        L = self.length
        walked = self.phase + self.speed * t_s
        if L < 1e-6:
            return float(self.path[0, 0]), float(self.path[0, 1]), 0.0, walked
        s = walked % (2.0 * L)
        back = s > L
        if back:
            s = 2.0 * L - s
        i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._cum) - 2))
        a, b = self.path[i], self.path[i + 1]
        seg = max(self._cum[i + 1] - self._cum[i], 1e-9)
        p = a + (b - a) * ((s - self._cum[i]) / seg)
        d = (a - b) if back else (b - a)
        return float(p[0]), float(p[1]), math.atan2(d[1], d[0]), walked

    def to_dict(self) -> dict:
        return {
            "path": self.path.tolist(),
            "speed": float(self.speed),
            "phase": float(self.phase),
            "height": float(self.height),
            "shirt": [float(v) for v in self.shirt],
            "pants": [float(v) for v in self.pants],
            "skin": [float(v) for v in self.skin],
            "kind": self.kind,
            **({"detours": [list(d) for d in self.detours]} if self.detours else {}),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Pedestrian:
        return cls(
            path=np.array(d["path"]),
            speed=d["speed"],
            phase=d["phase"],
            height=d["height"],
            shirt=tuple(d["shirt"]),
            pants=tuple(d["pants"]),
            skin=tuple(d["skin"]),
            kind=d.get("kind", "along"),
            detours=d.get("detours", []),
        )


_ARRAYS = {  # name -> (columns, dtype)
    "ground_rects": (5, np.float64),
    "boxes": (6, np.float64),
    "box_mat": (None, np.int32),
    "box_rgb": (3, np.float32),
    "cyls": (5, np.float64),
    "cyl_mat": (None, np.int32),
    "cyl_rgb": (3, np.float32),
    "spheres": (4, np.float64),
    "sph_mat": (None, np.int32),
    "sph_rgb": (3, np.float32),
    "lights": (3, np.float64),
    "route": (2, np.float64),
}


@dataclass
class Scene:
    """Static world plus pedestrians; re-renderable from any pose at any time.

    Arrays (world metres):

    - ground_rects: (M, 5) ``[code, x0, y0, x1, y1]`` painted in order onto
      the ground raster (codes ``G_*``).
    - boxes: (Nb, 6) axis-aligned ``[x0, y0, z0, x1, y1, z1]``; box_mat (Nb,)
      material ids ``M_*``; box_rgb (Nb, 3) albedo.
    - cyls: (Nc, 5) vertical cylinders ``[cx, cy, r, z0, z1]``; cyl_mat, cyl_rgb.
    - spheres: (Ns, 4) ``[cx, cy, cz, r]``; sph_mat, sph_rgb.
    - lights: (Nl, 3) street-lamp positions (lit at dusk and night).
    - route: (K, 2) the robot's planned route (polyline through the blocks).

    ``t0_ns`` is scene time zero: pedestrians are at ``state((t_ns - t0_ns)/1e9)``.
    """

    seed: int
    lighting: str
    t0_ns: int
    bounds: tuple
    layout: dict
    ground_rects: np.ndarray
    boxes: np.ndarray
    box_mat: np.ndarray
    box_rgb: np.ndarray
    cyls: np.ndarray
    cyl_mat: np.ndarray
    cyl_rgb: np.ndarray
    spheres: np.ndarray
    sph_mat: np.ndarray
    sph_rgb: np.ndarray
    lights: np.ndarray
    route: np.ndarray
    pedestrians: list = field(default_factory=list)
    geo_origin: tuple = (34.0522, -118.2437, 90.0)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.lighting not in LIGHTINGS:
            raise ConfigError(f"Scene: lighting must be one of {LIGHTINGS}, got {self.lighting!r}")
        for name, (cols, dt) in _ARRAYS.items():
            a = np.asarray(getattr(self, name), dtype=dt)
            a = a.reshape(-1) if cols is None else a.reshape(-1, cols)
            setattr(self, name, a)
        self.bounds = tuple(float(b) for b in self.bounds)

    # -- serialisation -------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "format": "mimic.sim.Scene/1",
            "seed": int(self.seed),
            "lighting": self.lighting,
            "t0_ns": int(self.t0_ns),
            "bounds": list(self.bounds),
            "layout": self.layout,
            "geo_origin": list(self.geo_origin),
        }
        for name in _ARRAYS:
            a = getattr(self, name)
            d[name] = a.tolist()  # lossless: re-rendering from the JSON gives the same pixels
        d["pedestrians"] = [p.to_dict() for p in self.pedestrians]
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        if not isinstance(d, dict) or d.get("format") != "mimic.sim.Scene/1":
            got = d.get("format") if isinstance(d, dict) else None
            raise ConfigError(f"Scene.from_dict: not a mimic.sim.Scene/1 description (format={got!r})")
        kw = {name: np.array(d[name]) for name in _ARRAYS}
        return cls(
            seed=d["seed"],
            lighting=d["lighting"],
            t0_ns=d["t0_ns"],
            bounds=tuple(d["bounds"]),
            layout=d["layout"],
            geo_origin=tuple(d["geo_origin"]),
            pedestrians=[Pedestrian.from_dict(p) for p in d["pedestrians"]],
            **kw,
        )

    @classmethod
    def from_json(cls, text: str) -> Scene:
        return cls.from_dict(json.loads(text))

    def with_lighting(self, lighting: str) -> Scene:
        """The same world under another lighting (``day``, ``dusk``, ``night``)."""
        d = self.to_dict()
        d["lighting"] = lighting
        return Scene.from_dict(d)

    # -- derived data ----------------------------------------------------------
    @property
    def raster(self) -> np.ndarray:
        """(Ny, Nx) uint8 ground codes; cell (j, i) covers x0 + i*res, y0 + j*res."""
        r = self._cache.get("raster")
        if r is None:
            x0, y0, x1, y1 = self.bounds
            nx, ny = int(round((x1 - x0) / RASTER_RES)), int(round((y1 - y0) / RASTER_RES))
            r = np.full((ny, nx), G_GRASS, np.uint8)
            for code, a0, b0, a1, b1 in self.ground_rects:
                i0, i1 = (int(round((v - x0) / RASTER_RES)) for v in (a0, a1))
                j0, j1 = (int(round((v - y0) / RASTER_RES)) for v in (b0, b1))
                r[max(j0, 0) : max(j1, 0), max(i0, 0) : max(i1, 0)] = int(code)
            self._cache["raster"] = r
        return r

    def ground_code(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Ground codes at world points (broadcast arrays)."""
        x0, y0, _, _ = self.bounds
        r = self.raster
        i = np.clip(((np.asarray(x) - x0) * (1.0 / RASTER_RES)).astype(np.int64), 0, r.shape[1] - 1)
        j = np.clip(((np.asarray(y) - y0) * (1.0 / RASTER_RES)).astype(np.int64), 0, r.shape[0] - 1)
        return r[j, i]

    def ground_height(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Ground surface height (metres) at world points: 0 (road level) or RAISED_H."""
        return GROUND_RAISED[self.ground_code(x, y)] * RAISED_H

    def ground_class(self, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        """Coco class id of the ground at world points."""
        return GROUND_CLASS[self.ground_code(x, y)]

    def pedestrian_states(self, t_ns: int) -> np.ndarray:
        """(Np, 4) x, y, heading, walked-distance of every pedestrian at ``t_ns``."""
        t = (int(t_ns) - int(self.t0_ns)) * 1e-9
        if not self.pedestrians:
            return np.zeros((0, 4))
        return np.array([p.state(t) for p in self.pedestrians], np.float64)

    def dynamic_primitives(self, t_ns: int) -> tuple:
        """Pedestrian bodies at ``t_ns``: (cyls (n, 5), cyl_mat, cyl_rgb, spheres (m, 4), sph_mat, sph_rgb)."""
        st = self.pedestrian_states(t_ns)
        cyls, cmat, crgb, sph, smat, srgb = [], [], [], [], [], []
        for p, (x, y, hd, walked) in zip(self.pedestrians, st):
            z0 = float(self.ground_height(x, y))
            h = p.height
            fx, fy, lx, ly = math.cos(hd), math.sin(hd), -math.sin(hd), math.cos(hd)
            swing = 0.2 * math.sin(walked * math.pi / 0.7) if p.speed > 0 else 0.0
            for side in (-1.0, 1.0):
                cx = x + side * 0.1 * lx + side * swing * fx
                cy = y + side * 0.1 * ly + side * swing * fy
                cyls.append((cx, cy, 0.075, z0, z0 + 0.50 * h))
                cmat.append(M_PED_LEGS)
                crgb.append(p.pants)
            cyls.append((x, y, 0.19, z0 + 0.47 * h, z0 + 0.83 * h))
            cmat.append(M_PED_TORSO)
            crgb.append(p.shirt)
            sph.append((x, y, z0 + 0.91 * h, 0.11))
            smat.append(M_PED_HEAD)
            srgb.append(p.skin)
        return (
            np.array(cyls, np.float64).reshape(-1, 5),
            np.array(cmat, np.int32),
            np.array(crgb, np.float32).reshape(-1, 3),
            np.array(sph, np.float64).reshape(-1, 4),
            np.array(smat, np.int32),
            np.array(srgb, np.float32).reshape(-1, 3),
        )
