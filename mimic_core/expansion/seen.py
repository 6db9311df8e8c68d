"""Which pixels of a view from a shifted pose some frame of the log saw (the audit's "seen" mask).

A view synthesised from a pose the robot never took shows, besides what the
recorded frames saw, surfaces no frame saw: the far side of a post, the ground
behind a person, a doorway opened by the shift. No method can know what is
there, so the audit scores the synthesis twice: over every pixel, and over the
pixels some source frame saw (the sky, with no surface, counts as seen).

A pixel counts as seen when its true surface point (the simulator's depth of
the shifted view, at the view's time) projects inside a recorded frame within
:data:`SEEN_WINDOW_S` of the view, in front of its camera, at a depth that
agrees with that frame's depth there (within :data:`DEPTH_TOL_REL` and
:data:`DEPTH_TOL_M`: the surface is the one the frame saw, not one hidden
behind what it saw). A moving person seen somewhere else at another time does
not count. The mask is computed on every :data:`SEEN_GRID`-th pixel of the
camera's image and resized (nearest) to the audit's output size.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimic_core.expansion.cloud import depth_points
from mimic_core.expansion.synth import resize_labels
from mimic_core.geometry import SE2, SE3

if TYPE_CHECKING:
    from mimic_core.io.log import Log

#: Recorded frames within this many seconds of the view are its possible sources.
SEEN_WINDOW_S = 5.0
#: Of those, every n-th frame is looked at (neighbouring frames see nearly the same).
SEEN_FRAME_STEP = 2
#: The mask is computed on every n-th pixel in each direction of the camera's image.
SEEN_GRID = 4
#: A point agrees with a frame's depth within this share of that depth, or this many metres.
DEPTH_TOL_REL = 0.05
DEPTH_TOL_M = 0.10


class SeenMask:
    """For views of one simulated log: which of their pixels a recorded frame saw.

    truth: frame -> true ego pose (x, y, z, yaw) in the scene frame (the audit's ``_truth_poses``).
    """

    def __init__(self, log: Log, truth: dict[int, tuple[float, float, float, float]]):
        self.log, self.truth = log, truth
        self.camera, self.T_ego_cam = log.camera, log.mount.T_ego_cam
        self._depth: dict[int, np.ndarray | None] = {}

    def sources(self, k: int) -> list[int]:
        """The recorded frames that may have seen what the view at frame ``k``'s time shows."""
        t = self.log.frames.t_ns
        lo = int(np.searchsorted(t, t[k] - SEEN_WINDOW_S * 1e9))
        hi = int(np.searchsorted(t, t[k] + SEEN_WINDOW_S * 1e9, "right"))
        return [j for j in range(lo, hi, SEEN_FRAME_STEP) if j in self.truth]

    def _source_depths(self, sources: list[int]) -> dict[int, np.ndarray | None]:
        """The source frames' depth images (H, W) metres, each read once while consecutive views share it:
        frames no longer among the sources are dropped, so the cache holds one view's sources at most."""
        keep = set(sources)
        self._depth = {j: d for j, d in self._depth.items() if j in keep}
        for j in sources:
            if j not in self._depth:
                self._depth[j] = self.log.frames.depth(j)
        return self._depth

    def seen(self, T_world_ego: SE3, depth: np.ndarray, k: int, size: tuple[int, int]) -> np.ndarray:
        """(size[1], size[0]) bool: the pixels of the view from ``T_world_ego`` at frame ``k``'s time, whose
        true camera-z depth is ``depth`` (H, W) metres at the camera's size, that a source frame saw."""
        H, W = int(self.camera.height), int(self.camera.width)
        grid = np.zeros((H, W), bool)
        grid[::SEEN_GRID, ::SEEN_GRID] = True
        cam_pts, pix = depth_points(depth, self.camera, np.flatnonzero(grid))
        # a pixel without a surface (the sky, nothing within range) is seen: every frame looking that way sees it
        seen_grid = grid.reshape(-1).copy()
        seen_grid[pix] = False
        if len(pix):
            world = (T_world_ego @ self.T_ego_cam).apply(cam_pts)
            hit = np.zeros(len(pix), bool)
            sources = self.sources(k)
            depths = self._source_depths(sources)
            for j in sources:
                d = depths[j]
                if d is None:
                    continue
                x, y, z, yaw = self.truth[j]
                T_cam_world = (SE3.from_se2(SE2(x, y, yaw), z) @ self.T_ego_cam).inverse()
                todo = ~hit
                p = T_cam_world.apply(world[todo])
                uv, ok = self.camera.project_with_mask(p)
                u = np.clip(np.round(uv[:, 0]).astype(np.int64), 0, W - 1)
                v = np.clip(np.round(uv[:, 1]).astype(np.int64), 0, H - 1)
                dj = d[v, u]
                agree = ok & (dj > 0) & (np.abs(p[:, 2] - dj) <= np.maximum(DEPTH_TOL_REL * dj, DEPTH_TOL_M))
                hit[np.flatnonzero(todo)[agree]] = True
                if hit.all():
                    break
            seen_grid[pix[hit]] = True
        # each grid pixel stands for its SEEN_GRID x SEEN_GRID block (nearest), then the output size
        block = seen_grid.reshape(H, W)[::SEEN_GRID, ::SEEN_GRID]
        full = np.repeat(np.repeat(block, SEEN_GRID, 0), SEEN_GRID, 1)[:H, :W]
        return resize_labels(full.astype(np.uint8), size).astype(bool)


__all__ = ["DEPTH_TOL_M", "DEPTH_TOL_REL", "SEEN_FRAME_STEP", "SEEN_GRID", "SEEN_WINDOW_S", "SeenMask"]
