"""The sidewalk network of a simulated world: a lattice graph and shortest paths on it.

Every block of :func:`~mimic_core.sim.world.generate_scene` has a ring line
(the centre line of its sidewalk, ``ring_offset`` metres in from the block's
edge) and zebra crossings continue every ring line across the roads. The
network's nodes are the lattice points where these lines meet: x = each
block's left and right ring line, y = its bottom and top one. Two lattice
neighbours are joined by a ``sidewalk`` edge (both in one block: along its
sidewalk) or a ``crossing`` edge (in neighbouring blocks: over the road on a
crosswalk). All lengths are metres in the world (scene) frame.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from mimic_core.errors import ConfigError


@dataclass(frozen=True)
class NetworkPoint:
    """A point on the network: on the edge from node ``a`` to node ``b``, ``t`` in [0, 1] of the way."""

    a: tuple[int, int]
    b: tuple[int, int]
    t: float


class SidewalkNetwork:
    """The lattice of ring lines of a scene (``scene.layout``).

    xs: (Nx,) and ys: (Ny,) the lattice lines (sorted, metres); node (i, j)
    is at (xs[i], ys[j]). Edges join (i, j) to (i +- 1, j) and (i, j +- 1).
    """

    def __init__(self, layout: dict):
        try:
            bw, bh, rw = float(layout["block_w"]), float(layout["block_h"]), float(layout["road_w"])
            n = int(layout["n_blocks"])
            ox, oy = (float(v) for v in layout["origin"])
            off = float(layout["ring_offset"])
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"sidewalk network: the scene layout lacks {e}") from None
        self.xs = np.array(
            sorted(v for i in range(n) for v in (ox + i * (bw + rw) + off, ox + i * (bw + rw) + bw - off))
        )
        self.ys = np.array(
            sorted(v for j in range(n) for v in (oy + j * (bh + rw) + off, oy + j * (bh + rw) + bh - off))
        )

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.xs), len(self.ys)

    def xy(self, node: tuple[int, int]) -> np.ndarray:
        return np.array([self.xs[node[0]], self.ys[node[1]]])

    def neighbours(self, node: tuple[int, int]) -> list[tuple[int, int]]:
        i, j = node
        nx, ny = self.shape
        return [(a, b) for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)) if 0 <= a < nx and 0 <= b < ny]

    @staticmethod
    def edge_kind(a: tuple[int, int], b: tuple[int, int]) -> str:
        """``sidewalk`` (both ends in one block) or ``crossing`` (over a road)."""
        if a[0] != b[0]:
            return "sidewalk" if min(a[0], b[0]) % 2 == 0 else "crossing"
        return "sidewalk" if min(a[1], b[1]) % 2 == 0 else "crossing"

    def point_xy(self, p: NetworkPoint) -> np.ndarray:
        return self.xy(p.a) + (self.xy(p.b) - self.xy(p.a)) * p.t

    def shortest_path(self, start: NetworkPoint, goal: NetworkPoint) -> np.ndarray:
        """(K, 2) polyline of the shortest walk from ``start`` to ``goal`` along the network.

        Dijkstra over the lattice from both ends of the start's edge to both
        ends of the goal's edge (ties broken by node order, so deterministic);
        a start and goal on the same edge are joined directly.
        """
        s_xy, g_xy = self.point_xy(start), self.point_xy(goal)
        if {start.a, start.b} == {goal.a, goal.b}:
            return np.stack([s_xy, g_xy])
        dist: dict = {}
        prev: dict = {}
        heap = []
        for n in (start.a, start.b):
            d0 = float(np.linalg.norm(self.xy(n) - s_xy))
            if d0 < dist.get(n, math.inf):
                dist[n] = d0
                prev[n] = None
                heapq.heappush(heap, (d0, n))
        while heap:
            d, n = heapq.heappop(heap)
            if d > dist[n]:
                continue
            for m in self.neighbours(n):
                dm = d + float(np.linalg.norm(self.xy(m) - self.xy(n)))
                if dm < dist.get(m, math.inf) - 1e-9:
                    dist[m] = dm
                    prev[m] = n
                    heapq.heappush(heap, (dm, m))
        end = min((goal.a, goal.b), key=lambda n: (dist[n] + float(np.linalg.norm(self.xy(n) - g_xy)), n))
        nodes = []
        n = end
        while n is not None:
            nodes.append(n)
            n = prev[n]
        pts = [s_xy] + [self.xy(n) for n in reversed(nodes)] + [g_xy]
        return _dedupe(np.array(pts))


def _dedupe(pts: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Drop consecutive duplicate points of a polyline (K, 2)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > tol])
    return pts[keep]


def polyline_length(pts: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


__all__ = ["NetworkPoint", "SidewalkNetwork", "polyline_length"]
