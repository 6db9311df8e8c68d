"""People who cross a sidewalk leg walk beside it, never through the buildings that front it.

Real worlds of the simulator and real closed-loop routes: a crosser whose yard side is a facade
used to walk inside the building and step out of the wall in front of the robot."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_core.eval.closed_loop import make_route
from mimic_core.eval.closed_loop.pedestrians import add_pedestrians
from mimic_core.sim.crossers import EDGE_INSET_M, YARD_STEP_M, blocked, crossing_walk
from mimic_core.sim.scene import M_FACADE, Scene
from mimic_core.sim.world import generate_scene


def _in_facade(scene: Scene, pts: np.ndarray, margin: float = 0.2) -> np.ndarray:
    """(N,) whether each point is within ``margin`` m of a facade box's footprint."""
    b = scene.boxes[scene.box_mat == M_FACADE]
    x, y = pts[:, 0:1], pts[:, 1:2]
    return ((x > b[:, 0] - margin) & (x < b[:, 3] + margin) & (y > b[:, 1] - margin) & (y < b[:, 4] + margin)).any(1)


def _walk_points(path: np.ndarray) -> np.ndarray:
    """Points every 10 cm along a pedestrian's polyline."""
    out = []
    for a, b in zip(path[:-1], path[1:]):
        out.append(a + np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 0.1)))[:, None] * (b - a))
    return np.concatenate(out)


def _distance_to_polyline(q: np.ndarray, poly: np.ndarray) -> float:
    a, b = poly[:-1], poly[1:]
    u = np.clip(np.einsum("ij,ij->i", q - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + u[:, None] * (b - a) - q).T)))


@pytest.fixture(scope="module")
def crossing_routes():
    routes = []
    for i in range(20):
        r = make_route(2, i, "short")
        add_pedestrians(r, 2)
        if r.crossing_pedestrians:
            routes.append(r)
    return routes


def test_closed_loop_crossers_walk_along_walls_not_through_them(crossing_routes):
    offsets = []
    for r in crossing_routes:
        sw = float(r.scene.layout["sidewalk_w"])
        for k, _s in r.crossing_pedestrians:
            path = r.scene.pedestrians[k].path
            assert not _in_facade(r.scene, _walk_points(path)).any(), (r.index, path)
            # the yard end's distance from the route's centre line, relative to the sidewalk's edge
            offsets.append(_distance_to_polyline(path[1], r.polyline) - sw / 2)
    offsets = np.array(offsets)
    assert len(offsets) >= 6
    # both kinds of yard occur on these routes: lawns (the lane beyond the edge) and facades (inside it)
    assert np.isclose(offsets, YARD_STEP_M, atol=0.05).any()
    assert (offsets < 0).any() and (offsets >= -2 * EDGE_INSET_M - 0.05).all()


def test_recorded_worlds_crossers_keep_out_of_buildings():
    crossers = 0
    for seed in (0, 1, 2, 3):
        sc = generate_scene(seed, route_length_m=260)
        for p in sc.pedestrians:
            if p.kind == "across_path":
                crossers += 1
                assert not _in_facade(sc, _walk_points(p.path)).any(), (seed, p.path)
    assert crossers >= 4


def test_a_walk_moves_inside_the_edge_only_where_beyond_it_is_solid(crossing_routes):
    seen = set()
    for r in crossing_routes:
        sw = float(r.scene.layout["sidewalk_w"])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r.polyline, axis=0), axis=1))])
        for k, s_c in r.crossing_pedestrians:
            start, yard, curb = r.scene.pedestrians[k].path
            leg = int(np.searchsorted(cum, s_c, "right") - 1)
            t = (r.polyline[leg + 1] - r.polyline[leg]) / (cum[leg + 1] - cum[leg])
            p = r.polyline[leg] + t * (s_c - cum[leg])  # where it crosses the centre line
            yard_off = float(np.linalg.norm(yard - p))
            lead = float(np.dot(start - yard, t))
            outer_lane = p + (yard - p) / yard_off * (sw / 2 + YARD_STEP_M) + np.linspace(0, lead, 40)[:, None] * t
            moved_in = yard_off < sw / 2
            assert moved_in == bool(blocked(r.scene, outer_lane).any()), (r.index, yard_off)
            again, off = crossing_walk(r.scene, p, t, sw, lead, curb_step=0.6)
            assert np.allclose(again[:2], [start, yard], atol=1e-6) and np.isclose(off, yard_off, atol=1e-6)
            seen.add(moved_in)
    assert seen == {True, False}
