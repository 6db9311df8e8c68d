"""People on a route: the simulator's :class:`~mimic_core.sim.scene.Pedestrian`, each on its own path.

With ``--pedestrians`` a route's world gets, from a seed of its own:

- a *crossing* pedestrian on half of the short routes (``CROSSING_SHARE``; a
  collection may ask for more) and one every
  ``LONG_CROSSING_EVERY_M`` metres of a long route: someone who walks along
  the yard side of the sidewalk, turns and crosses the robot's path to the
  curb, and back (and, much later, again), timed to be on the route's centre line
  when a robot cruising at ``NOMINAL_SPEED`` would get there, never in the
  route's first ``MIN_NOTICE_M`` metres;
- ``along`` walkers on the route's sidewalks, towards or away from the robot,
  at the side of the sidewalk (a robot on the centre line passes them).

People move whatever the robot does (the simulator's people do not react),
so a policy avoids them by slowing, waiting or going round.
"""

from __future__ import annotations

import math

import numpy as np

from mimic_core.eval.closed_loop.routes import Route
from mimic_core.sim.crossers import crossing_walk
from mimic_core.sim.scene import Pedestrian

NOMINAL_SPEED = 1.2
"""m/s: the cruise speed the crossings are timed for (the routes start at it)."""
LONG_CROSSING_EVERY_M = 60.0
CROSSING_SHARE = 0.5
"""The share of short routes with a crossing pedestrian (the closed-loop suites' rule)."""
PEOPLE_VERSION = 2
"""Part of every closed-loop result's and collection's settings, so results and drives made with older
people are not reused. 2: a crosser's walk along the yard side runs along the wall where the yard is
built up (:func:`~mimic_core.sim.crossers.crossing_walk`); before, it ran inside the building, and
the person stepped out of the wall in front of the robot."""
MIN_NOTICE_M = 6.0
"""No one crosses the route in its first metres (at 1.2 m/s: 5 s to see them and yield)."""
_SHIRTS = [(0.55, 0.08, 0.08), (0.08, 0.15, 0.45), (0.75, 0.75, 0.72), (0.15, 0.40, 0.20), (0.70, 0.55, 0.10)]
_PANTS = [(0.08, 0.10, 0.22), (0.06, 0.06, 0.06), (0.35, 0.30, 0.22), (0.25, 0.25, 0.27)]
_SKINS = [(0.75, 0.55, 0.42), (0.55, 0.38, 0.26), (0.36, 0.24, 0.16), (0.80, 0.62, 0.50)]


def _look(rng) -> dict:
    return dict(
        height=float(rng.uniform(1.55, 1.9)),
        shirt=_SHIRTS[rng.integers(len(_SHIRTS))],
        pants=_PANTS[rng.integers(len(_PANTS))],
        skin=_SKINS[rng.integers(len(_SKINS))],
    )


def _sidewalk_spans(route: Route, margin: float = 1.0) -> list[tuple[float, float, int]]:
    """(s0, s1, polyline segment) of the route's sidewalk legs, ``margin`` m clear of their ends."""
    out, s = [], 0.0
    poly = route.polyline
    for k, (a, b) in enumerate(zip(poly[:-1], poly[1:])):
        L = float(np.linalg.norm(b - a))
        mid = (a + b) / 2
        if route.scene.ground_height(*mid) > 0 and 2 * margin + 0.5 < L:
            out.append((s + margin, s + L - margin, k))
        s += L
    return out


def _frame_at(route: Route, s: float, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre-line point, tangent, left normal) of the route polyline at arc length ``s`` on segment ``k``."""
    poly = route.polyline
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    t = (poly[k + 1] - poly[k]) / max(cum[k + 1] - cum[k], 1e-9)
    p = poly[k] + t * (s - cum[k])
    return p, t, np.array([-t[1], t[0]])


def crossing_pedestrian(
    route: Route, s_cross: float, k: int, span: tuple[float, float], rng: np.random.Generator, eta_s: float
) -> Pedestrian:
    """Someone walking along the yard side of the leg (:func:`~mimic_core.sim.crossers.crossing_walk`),
    then across the route at ``s_cross``, reaching the centre line ``eta_s`` seconds after the route's start.

    The walk along the yard side stays on the leg ``span`` (route arc lengths),
    going the way with more room, so it never cuts across another leg."""
    sw = float(route.scene.layout["sidewalk_w"])
    p, t, _ = _frame_at(route, s_cross, k)
    ahead, behind = span[1] - s_cross, s_cross - span[0]
    direction = 1.0 if ahead >= behind else -1.0
    lead = float(np.clip(max(ahead, behind), 2.0, 20.0))
    path, yard_off = crossing_walk(route.scene, p, t, sw, direction * lead, curb_step=0.6)
    speed = float(rng.uniform(1.0, 1.4))
    to_centre = lead + yard_off
    period = 2.0 * float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    phase = (to_centre - speed * eta_s) % period
    return Pedestrian(path=path, speed=speed, phase=float(phase), kind="across", **_look(rng))


def along_pedestrian(route: Route, s0: float, s1: float, k: int, rng: np.random.Generator) -> Pedestrian:
    """Someone walking to and fro along a sidewalk leg of the route, at the side of the sidewalk."""
    sw = float(route.scene.layout["sidewalk_w"])
    a, t, n = _frame_at(route, s0, k)
    b = a + t * (s1 - s0)
    off = rng.choice([-1.0, 1.0]) * min(0.8, sw / 2 - 0.15)
    path = np.stack([a + n * off, b + n * off])
    return Pedestrian(
        path=path,
        speed=float(rng.uniform(0.9, 1.4)),
        phase=float(rng.uniform(0.0, 2 * (s1 - s0))),
        kind="along",
        **_look(rng),
    )


def add_pedestrians(route: Route, seed: int, crossing_share: float = CROSSING_SHARE) -> None:
    """Put this route's people into its scene (in place); records the crossing ones on the route
    as (index into ``scene.pedestrians``, route arc length where they cross).

    ``crossing_share``: the chance that a short route has a crossing pedestrian. Each route draws
    whether it has one first, from the same number, so a route with a crosser at a share keeps that
    very crosser (and its other people) at every higher share."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x9ED5, route.index]))
    spans = _sidewalk_spans(route)
    peds: list[Pedestrian] = []
    crossing: list[tuple[int, float]] = []
    if spans:
        if route.length_class == "short":
            targets = [float(rng.uniform(0.35, 0.75)) * route.length] if rng.random() < crossing_share else []
        else:
            targets = list(np.arange(LONG_CROSSING_EVERY_M / 2, route.length - 10.0, LONG_CROSSING_EVERY_M))
        # not in the first MIN_NOTICE_M: a robot must have room to see the person and yield
        later = [(max(s0, MIN_NOTICE_M), s1, k) for s0, s1, k in spans if s1 > MIN_NOTICE_M]
        for s_target in targets if later else []:
            s0, s1, k = min(
                later,
                key=lambda sp: 0.0 if sp[0] <= s_target <= sp[1] else min(abs(sp[0] - s_target), abs(sp[1] - s_target)),
            )
            s_c = float(np.clip(s_target, s0, s1))
            crossing.append((len(peds), s_c))
            peds.append(crossing_pedestrian(route, s_c, k, (s0, s1), rng, eta_s=s_c / NOMINAL_SPEED))
        n_along = int(rng.integers(1, 3)) if route.length_class == "short" else max(1, int(route.length / 40.0))
        for _ in range(n_along):
            s0, s1, k = spans[int(rng.integers(len(spans)))]
            peds.append(along_pedestrian(route, s0, s1, k, rng))
    route.scene.pedestrians = peds
    route.crossing_pedestrians = crossing


def crosses_path(route: Route, ped_index: int, t_ns: int) -> bool:
    """Whether the pedestrian is within a metre of the route's centre line at ``t_ns`` (for checks)."""
    x, y = route.scene.pedestrian_states(t_ns)[ped_index, :2]
    d = np.min(np.hypot(route.path.xy[:, 0] - x, route.path.xy[:, 1] - y))
    return bool(d < 1.0 and math.isfinite(d))


__all__ = [
    "CROSSING_SHARE",
    "LONG_CROSSING_EVERY_M",
    "MIN_NOTICE_M",
    "NOMINAL_SPEED",
    "PEOPLE_VERSION",
    "add_pedestrians",
    "along_pedestrian",
    "crossing_pedestrian",
    "crosses_path",
]
