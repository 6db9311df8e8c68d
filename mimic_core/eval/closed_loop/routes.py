"""Seeded routes on the sidewalk network of a simulated world (:func:`make_route`).

Each route gets its own world (:func:`~mimic_core.sim.world.generate_scene`
from a seed drawn from the suite's seed and the route's index, so every policy
faces the same routes and, by default, worlds that no training log came from).

- ``short``: about 20 m with a turn (round a block corner, 8-12 m before it,
  the rest after it) or a crossing (3-5 m of sidewalk, the crosswalk, then the
  sidewalk in line beyond); start and goal on sidewalks. The route is the
  network's shortest path between them.
- ``long``: about 400 m, a walk along the network that turns at random
  corners (never back the way it came, never on a node twice), many turns and
  crossings; it ends on a sidewalk.

The route's polyline is what the robot is asked to follow (the GPS route of
a real deployment): its waypoints are the polyline's corners, split so that
none is more than ``WAYPOINT_SPACING_M`` from the next, and its length is the
shortest way through them (SPL's shortest path). A route is accepted only if
its safe path (:mod:`.safe_path`) exists, so a policy that follows the route
well can always succeed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mimic_core.curation.route_goals import WAYPOINT_SPACING_M, waypoints_of
from mimic_core.errors import ConfigError
from mimic_core.eval.closed_loop.collision import Collider
from mimic_core.eval.closed_loop.network import NetworkPoint, SidewalkNetwork, _dedupe, polyline_length
from mimic_core.eval.closed_loop.safe_path import SafePath, plan_safe_path
from mimic_core.sim.scene import Scene
from mimic_core.sim.world import generate_scene

LENGTHS = ("short", "long")
SHORT_M = 20.0
LONG_M = 400.0
START_NS = 1_750_000_000 * 10**9
"""Wall-clock time of every route's start (the scene's time zero)."""
_TRIES = 60


@dataclass
class Route:
    """One route in its world.

    polyline: (K, 2) world metres; waypoints: (W, 2) the goals handed to the
    policy in turn (the last is the goal); waypoint_s: (W,) their arc lengths;
    length: metres; kind: ``turn`` / ``crossing`` (short) or ``walk`` (long).
    crossing_pedestrians: (index into ``scene.pedestrians``, route arc length m)
    of each person who crosses the robot's path (set by :func:`~.pedestrians.add_pedestrians`).
    """

    index: int
    length_class: str
    kind: str
    world_seed: int
    scene: Scene
    polyline: np.ndarray
    path: SafePath
    waypoints: np.ndarray
    waypoint_s: np.ndarray
    collider: Collider
    crossing_pedestrians: list[tuple[int, float]] = field(default_factory=list)

    @property
    def length(self) -> float:
        return self.path.length

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]

    @property
    def start_pose(self) -> tuple[float, float, float]:
        return float(self.path.xy[0, 0]), float(self.path.xy[0, 1]), float(self.path.yaw[0])

    @property
    def n_turns(self) -> int:
        d = np.diff(self.polyline, axis=0)
        a = np.arctan2(d[:, 1], d[:, 0])
        return int(np.sum(np.abs((np.diff(a) + math.pi) % (2 * math.pi) - math.pi) > 0.3))

    @property
    def n_crossings(self) -> int:
        mids = (self.polyline[:-1] + self.polyline[1:]) / 2
        return int(np.sum(self.scene.ground_height(mids[:, 0], mids[:, 1]) == 0))

    def describe(self) -> dict:
        """JSON-ready summary (results.json)."""
        return {
            "index": self.index,
            "length_class": self.length_class,
            "kind": self.kind,
            "world_seed": self.world_seed,
            "length_m": round(self.length, 3),
            "turns": self.n_turns,
            "crossings": self.n_crossings,
            "start": [round(v, 4) for v in self.start_pose],
            "goal": [round(float(v), 4) for v in self.goal],
            "waypoints": len(self.waypoints),
            "crossing_pedestrians": len(self.crossing_pedestrians),
            "polyline": np.round(self.polyline, 4).tolist(),
        }


def world_seed(seed: int, index: int) -> int:
    """The world of route ``index`` of a suite made with ``seed``."""
    return int(np.random.SeedSequence([int(seed), 0xC105ED, int(index)]).generate_state(1)[0] % 1_000_000_007)


def make_route(seed: int, index: int, length: str = "short", lighting: str = "day") -> Route:
    """Route ``index`` of the suite ``seed`` (deterministic), in its own world, without pedestrians."""
    if length not in LENGTHS:
        raise ConfigError(f"closed loop: --length must be short or long, got {length!r}")
    ws = world_seed(seed, index)
    scene = generate_scene(ws, lighting=lighting, t0_ns=START_NS, n_pedestrians=0)
    net = SidewalkNetwork(scene.layout)
    collider = Collider(scene)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x20A7E, int(index), LENGTHS.index(length)]))
    for _ in range(_TRIES):
        kind, poly = _short_polyline(net, rng) if length == "short" else _long_polyline(net, rng, scene)
        if poly is None:
            continue
        path = plan_safe_path(poly, collider)
        if path is None:
            continue
        wps, wps_s = waypoints_of(poly)
        return Route(
            index=index,
            length_class=length,
            kind=kind,
            world_seed=ws,
            scene=scene,
            polyline=poly,
            path=path,
            waypoints=wps,
            waypoint_s=wps_s,
            collider=collider,
        )
    raise ConfigError(f"closed loop: no drivable {length} route found in world {ws} after {_TRIES} tries")


def _on_sidewalk(net: SidewalkNetwork, a, b) -> bool:
    return net.edge_kind(a, b) == "sidewalk"


def _short_polyline(net: SidewalkNetwork, rng) -> tuple[str, np.ndarray | None]:
    nx, ny = net.shape
    node = (int(rng.integers(nx)), int(rng.integers(ny)))
    if rng.random() < 0.6:  # a turn round a block corner: both edges are the corner's sidewalks
        sides = [m for m in net.neighbours(node) if _on_sidewalk(net, node, m)]
        horiz = [m for m in sides if m[1] == node[1]]
        vert = [m for m in sides if m[0] == node[0]]
        if not horiz or not vert:
            return "turn", None
        u, w = (horiz[0], vert[0]) if rng.random() < 0.5 else (vert[0], horiz[0])
        a = float(rng.uniform(8.0, 12.0))
        b = SHORT_M - a + float(rng.uniform(-1.0, 1.0))
        la, lb = _edge_len(net, u, node), _edge_len(net, node, w)
        if a > la - 1.0 or b > lb - 1.0:
            return "turn", None
        start = NetworkPoint(u, node, 1.0 - a / la)
        goal = NetworkPoint(node, w, b / lb)
        return "turn", net.shortest_path(start, goal)
    # a crossing: sidewalk in line before and after the crosswalk
    crossings = [m for m in net.neighbours(node) if not _on_sidewalk(net, node, m)]
    if not crossings:
        return "crossing", None
    w = crossings[int(rng.integers(len(crossings)))]
    d = (w[0] - node[0], w[1] - node[1])
    before, after = (node[0] - d[0], node[1] - d[1]), (w[0] + d[0], w[1] + d[1])
    nx_, ny_ = net.shape
    if not (0 <= before[0] < nx_ and 0 <= before[1] < ny_ and 0 <= after[0] < nx_ and 0 <= after[1] < ny_):
        return "crossing", None
    c = _edge_len(net, node, w)
    a = float(rng.uniform(3.0, 5.0))
    b = max(SHORT_M - a - c, 2.0) + float(rng.uniform(0.0, 1.0))
    start = NetworkPoint(before, node, 1.0 - a / _edge_len(net, before, node))
    goal = NetworkPoint(w, after, b / _edge_len(net, w, after))
    return "crossing", net.shortest_path(start, goal)


def _edge_len(net: SidewalkNetwork, a, b) -> float:
    return float(np.linalg.norm(net.xy(b) - net.xy(a)))


def _long_polyline(net: SidewalkNetwork, rng, scene: Scene) -> tuple[str, np.ndarray | None]:
    """A self-avoiding walk from the middle of a sidewalk edge, cut at LONG_M on a sidewalk."""
    nx, ny = net.shape
    a = (int(rng.integers(nx)), int(rng.integers(ny)))
    sides = [m for m in net.neighbours(a) if _on_sidewalk(net, a, m)]
    if not sides:
        return "walk", None
    b = sides[int(rng.integers(len(sides)))]
    t0 = float(rng.uniform(0.3, 0.7))
    pts = [net.xy(a) + (net.xy(b) - net.xy(a)) * t0, net.xy(b)]
    seen = {a, b}
    prev, cur = a, b
    total = _edge_len(net, a, b) * (1.0 - t0)
    while total < LONG_M:
        d = (cur[0] - prev[0], cur[1] - prev[1])
        opts = [m for m in net.neighbours(cur) if m not in seen]
        if not opts:
            return "walk", None
        # straight on twice as likely as a turn: long legs, still many turns
        w = np.array([2.0 if (m[0] - cur[0], m[1] - cur[1]) == d else 1.0 for m in opts])
        nxt = opts[int(rng.choice(len(opts), p=w / w.sum()))]
        seen.add(nxt)
        pts.append(net.xy(nxt))
        total += _edge_len(net, cur, nxt)
        prev, cur = cur, nxt
    poly = np.array(pts)
    # cut at LONG_M; if the cut falls on a crossing, go on to the sidewalk beyond it
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    k = int(np.searchsorted(cum, LONG_M))
    seg_a, seg_b = poly[k - 1], poly[k]
    f = (LONG_M - cum[k - 1]) / max(cum[k] - cum[k - 1], 1e-9)
    end = seg_a + (seg_b - seg_a) * f
    if scene.ground_height(*((seg_a + seg_b) / 2)) == 0:  # a crossing edge: end 3 m past it
        return "walk", None if k + 1 >= len(poly) else _dedupe(
            np.concatenate(
                [
                    poly[: k + 1],
                    [poly[k] + (poly[k + 1] - poly[k]) / max(np.linalg.norm(poly[k + 1] - poly[k]), 1e-9) * 3.0],
                ]
            )
        )
    return "walk", _dedupe(np.concatenate([poly[:k], [end]]))


__all__ = [
    "LENGTHS",
    "LONG_M",
    "Route",
    "SHORT_M",
    "START_NS",
    "WAYPOINT_SPACING_M",
    "make_route",
    "polyline_length",
    "waypoints_of",
    "world_seed",
]
