"""The ground height under a shifted pose, from the log's own depth (curbs: a shift can leave the sidewalk).

A history frame's shifted robot stands somewhere the recorded robot did not:
half a metre to the side of a sidewalk's edge it stands on the road, a curb
lower. Its camera must stand that much lower too, or the re-rendered view
looks down on the road from the sidewalk's height. The ground there is not
under the recorded robot, but the log saw it: earlier frames looked at it
when it was ahead (the fisheye sees the ground from about half a metre ahead
of the camera).

:class:`GroundSamples` keeps, per camera frame, a sparse set of its depth's
points in the world frame (every ``stride``-th pixel, within ``max_range_m``
of the camera and within ``band_m`` of the frame's own ground, so walls and
bodies above stay out; where the log has semantics, as the synthesis uses
them, only pixels of ground classes, so that the top of a low obstacle is not
taken for a level of the ground). :func:`footprint_height` is the ground height at a
position: the levels the samples within ``radius_m`` of it show (peaks of
their height histogram with ``min_points`` samples at least) are candidates,
and each is checked against the free space the frames saw: a camera whose ray
toward the candidate point met something farther looked through it, so no
ground is there; a candidate some camera saw is kept, one more cameras looked
through than saw is dropped, and of those kept the one seen most wins. That
settles a position next to a curb's edge on its low side, which the cameras
on the sidewalk do not see (the curb hides it) while they see the sidewalk's
edge a few centimetres away: the sidewalk's level there is looked through,
the road's is hidden, not contradicted. NaN where no candidate stands.
:func:`ground_step` is what a shifted frame's camera
moves up (m): the footprint height under the shifted centre less the one
under the recorded centre, both from the same samples (a bias common to both,
a depth scale or a pose height error, cancels); 0 (the recorded height) where
either lacks support or the step is larger than ``max_step_m`` (no wheeled
robot climbs that: an obstacle, not ground).

Assumes a level robot (roll = pitch = 0 in the poses, as the logs' odometry
gives them) and ground that does not move.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np

from mimic_core.expansion.cloud import depth_points
from mimic_core.geometry import SE3, Camera, CameraMount
from mimic_core.semantics import GROUND_IDS

#: a ground position (x, y), world metres
_XY: TypeAlias = Sequence[float] | np.ndarray
#: a view of the ground: (depth (H, W) camera z, 0 = unknown; T_cam_world)
_View: TypeAlias = tuple[np.ndarray, SE3]
#: a frame's ground samples: (samples (N, 3) world, depth (H, W) or None, T_cam_world or None)
_Entry: TypeAlias = tuple[np.ndarray, np.ndarray | None, SE3 | None]

_GROUND = np.zeros(256, bool)
_GROUND[list(GROUND_IDS)] = True


@dataclass(frozen=True)
class GroundConfig:
    """Which earlier frames look: up to ``frames`` of the latest ones, every ``step_s`` back to
    ``lookback_s``, whose robot stood ``min_dist_m`` to ``max_dist_m`` from the shifted frame's (near
    enough for dense depth, far enough to see the ground beside it: a robot that stood waiting
    looks back to where it came from); stride: pixel subsampling;
    max_range_m: farther depth is left out (sparse, grazing); band_m: samples this far above or below
    their frame's own ground height are left out; radius_m, min_points: a footprint's support;
    max_step_m: larger steps are not trusted."""

    lookback_s: float = 20.0
    step_s: float = 0.2
    frames: int = 10
    min_dist_m: float = 0.5
    max_dist_m: float = 4.0
    stride: int = 4
    max_range_m: float = 6.0
    band_m: float = 0.4
    radius_m: float = 0.25
    min_points: int = 12
    bin_m: float = 0.03
    max_step_m: float = 0.3


def world_samples(
    depth: np.ndarray,
    camera: Camera,
    T_world_cam: SE3,
    ground_z: float,
    cfg: GroundConfig,
    labels: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 3) float32 world points of depth (H, W) camera z (0 = unknown), every ``cfg.stride``-th pixel,
    nearer than ``cfg.max_range_m`` and within ``cfg.band_m`` of ``ground_z`` (the frame's ground, m);
    with labels (H, W) class ids, only pixels of :data:`~mimic_core.semantics.GROUND_IDS`."""
    s, W = int(cfg.stride), int(camera.width)
    pix = (np.arange(0, int(camera.height), s)[:, None] * W + np.arange(0, W, s)[None, :]).reshape(-1)
    if labels is not None and labels.shape == depth.shape:
        pix = pix[_GROUND[np.asarray(labels).reshape(-1)[pix]]]
    p, _ = depth_points(depth, camera, pix, min_ray_z=1e-3)
    p = p[np.einsum("ij,ij->i", p, p) < cfg.max_range_m**2]
    w = p @ np.asarray(T_world_cam.rotation, np.float64).T + np.asarray(T_world_cam.translation, np.float64)
    return w[np.abs(w[:, 2] - ground_z) < cfg.band_m].astype(np.float32)


def height_candidates(points: np.ndarray, xy: _XY, cfg: GroundConfig) -> list[float]:
    """The ground levels (m) the points (N, 3) within ``cfg.radius_m`` of ``xy`` (2,) show: the median z of
    each peak of their height histogram (``cfg.bin_m`` bins) holding ``cfg.min_points`` points at least."""
    if len(points) == 0:
        return []
    d2 = (points[:, 0] - xy[0]) ** 2 + (points[:, 1] - xy[1]) ** 2
    z = points[d2 < cfg.radius_m**2, 2].astype(np.float64)
    if len(z) < cfg.min_points:
        return []
    b = np.floor((z - z.min()) / cfg.bin_m).astype(np.int64)
    n = np.bincount(b)
    pad = np.concatenate([[0], n, [0]])
    peaks = np.flatnonzero((n >= cfg.min_points) & (n >= pad[:-2]) & (n > pad[2:]))
    return [float(np.median(z[np.abs(b - i) <= 1])) for i in peaks]


def visibility_votes(points: np.ndarray, views: Sequence[_View], camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(seen (C,), through (C,)) int: how many views saw each world point (C, 3) (their depth there within
    3 cm + 3 % of its own) and how many looked through it (their depth there farther).

    views: (depth (H, W) camera z of ``camera``'s size, 0 = unknown; T_cam_world SE3) pairs."""
    points = np.asarray(points, np.float64)
    if not len(views) or not len(points):
        return np.zeros(len(points), np.int64), np.zeros(len(points), np.int64)
    # every view at once: (V, C, 3) camera-frame points, one projection
    R = np.stack([np.asarray(T.rotation, np.float64) for _, T in views])
    t = np.stack([np.asarray(T.translation, np.float64) for _, T in views])
    pc = np.einsum("vij,cj->vci", R, points) + t[:, None, :]
    uv, ok = camera.project_with_mask(pc.reshape(-1, 3))
    uv = np.asarray(uv).reshape(len(views), len(points), 2)
    ok = np.asarray(ok, bool).reshape(len(views), len(points)) & (pc[..., 2] > 0.05)
    d = np.zeros(ok.shape)
    for i, (depth, _) in enumerate(views):
        H, W = depth.shape
        u = np.clip(np.floor(uv[i, :, 0]).astype(np.int64), 0, W - 1)
        v = np.clip(np.floor(uv[i, :, 1]).astype(np.int64), 0, H - 1)
        d[i] = np.where(ok[i], depth[v, u], 0.0)
    z = pc[..., 2]
    tol = 0.03 + 0.03 * z
    known = ok & (d > 0)
    seen = (known & (np.abs(d - z) <= tol)).sum(0)
    through = (known & (d > z + tol)).sum(0)
    return seen, through


def footprint_height(
    points: np.ndarray,
    xy: _XY,
    cfg: GroundConfig,
    views: Sequence[_View] = (),
    camera: Camera | None = None,
    prior: float | None = None,
) -> float:
    """The ground height (m) at ``xy`` (2,): of the candidate levels (:func:`height_candidates`) not looked
    through more often than seen (:func:`visibility_votes`), the one nearest ``prior`` (m) among those some
    view saw, else the one the views saw most (with no views: the only candidate); NaN where none stands.

    Within a few centimetres of a curb's edge the rays toward either level meet the curb: both are seen,
    and the prior (the level expected there) decides."""
    cands = height_candidates(points, xy, cfg)
    if not cands:
        return math.nan
    if not views or camera is None:
        return cands[0] if len(cands) == 1 else math.nan
    if len(cands) == 1 and prior is not None and abs(cands[0] - prior) < cfg.bin_m:
        return cands[0]  # one level, the expected one (flat ground, the common case): nothing to decide
    pts = np.array([[xy[0], xy[1], h] for h in cands], np.float64)
    seen, through = visibility_votes(pts, views, camera)
    ok = through <= seen
    if not ok.any():
        return math.nan
    if prior is not None and math.isfinite(prior) and (ok & (seen > 0)).any():
        i = int(np.argmin(np.where(ok & (seen > 0), np.abs(np.array(cands) - prior), np.inf)))
    else:
        i = int(np.argmax(np.where(ok, seen, -1)))
    return cands[i]


@dataclass
class Footprint:
    """The ground around one recorded robot: samples (N, 3) within ``reach`` m (plus the footprint radius)
    of its centre ``xy`` (2,), the views that made them, and the height under it (NaN: unknown)."""

    points: np.ndarray
    views: list[_View]
    xy: tuple[float, float]
    reach: float
    height: float
    cfg: GroundConfig
    camera: Camera | None = None

    @classmethod
    def around(
        cls,
        points: np.ndarray,
        xy: _XY,
        cfg: GroundConfig,
        views: Iterable[_View] = (),
        camera: Camera | None = None,
        recorded_z: float | None = None,
        reach: float = 1.0,
    ) -> Footprint:
        """From the samples (N, 3) near ``xy``; its height is the level nearest the recorded height
        ``recorded_z`` (m) where given (:func:`footprint_height`: the robot stands there, and a curb's edge
        beside it shows both levels)."""
        r = reach + cfg.radius_m
        m = (np.abs(points[:, 0] - xy[0]) <= r) & (np.abs(points[:, 1] - xy[1]) <= r)
        near = points[m]
        view_list = list(views)
        h = footprint_height(near, xy, cfg, view_list, camera, prior=recorded_z)
        return cls(near, view_list, (float(xy[0]), float(xy[1])), float(reach), h, cfg, camera)

    def step(self, shifted_xy: _XY) -> float:
        """How far (m) the ground under ``shifted_xy`` (2,) lies above the ground under the robot: the
        robot's level where the views saw it there, else the level they support; 0 where either is
        unknown, the step exceeds ``cfg.max_step_m`` or ``shifted_xy`` lies beyond ``reach``."""
        if not math.isfinite(self.height) or math.dist(self.xy, shifted_xy) > self.reach:
            return 0.0
        h_s = footprint_height(self.points, shifted_xy, self.cfg, self.views, self.camera, prior=self.height)
        if not math.isfinite(h_s) or abs(h_s - self.height) > self.cfg.max_step_m:
            return 0.0
        return h_s - self.height


def ground_step(
    points: np.ndarray,
    recorded_xy: _XY,
    shifted_xy: _XY,
    cfg: GroundConfig,
    views: Iterable[_View] = (),
    camera: Camera | None = None,
    recorded_z: float | None = None,
) -> float:
    """How far (m) the ground under ``shifted_xy`` (2,) lies above that under ``recorded_xy`` (2,), from the
    samples (N, 3) and the views that made them (:meth:`Footprint.step`)."""
    reach = math.dist(recorded_xy, shifted_xy)
    return Footprint.around(points, recorded_xy, cfg, views, camera, recorded_z, reach).step(shifted_xy)


class GroundSamples:
    """Per-frame world ground samples of one log (an LRU cache of :func:`world_samples`).

    depth_of(k) -> (H, W) camera-z depth of frame ``k`` (or None); pose_of(k) -> T_world_ego (SE3, or None
    where unknown); labels_of(k) -> (H, W) class ids or None (no semantics).
    """

    def __init__(
        self,
        camera: Camera,
        mount: CameraMount,
        depth_of: Callable[[int], np.ndarray | None],
        pose_of: Callable[[int], SE3 | None],
        labels_of: Callable[[int], np.ndarray | None] | None = None,
        cfg: GroundConfig | None = None,
        cache_frames: int = 48,
    ):
        self.camera, self.mount = camera, mount
        self.depth_of, self.pose_of, self.labels_of = depth_of, pose_of, labels_of
        self.cfg = cfg or GroundConfig()
        self._cache: OrderedDict[int, _Entry] = OrderedDict()
        self._n = cache_frames

    def entry(self, k: int) -> _Entry:
        """(samples (N, 3) world, depth (H, W) or None, T_cam_world or None) of frame ``k`` (cached)."""
        e = self._cache.get(k)
        if e is not None:
            self._cache.move_to_end(k)
            return e
        depth = self.depth_of(k)
        T_we = self.pose_of(k) if depth is not None else None
        if depth is None or T_we is None:
            e = (np.zeros((0, 3), np.float32), None, None)
        else:
            T_wc = T_we @ self.mount.T_ego_cam
            labels = self.labels_of(k) if self.labels_of is not None else None
            e = (
                world_samples(depth, self.camera, T_wc, float(T_we.translation[2]), self.cfg, labels),
                depth,
                T_wc.inverse(),
            )
        self._cache[k] = e
        while len(self._cache) > self._n:
            self._cache.popitem(last=False)
        return e

    def samples(self, k: int) -> np.ndarray:
        return self.entry(k)[0]

    def footprint(
        self, frames: Iterable[int], xy: _XY, recorded_z: float | None = None, reach: float = 1.0
    ) -> Footprint:
        """:meth:`Footprint.around` from the samples and views of ``frames`` (the earlier frames that saw
        the ground)."""
        es = [self.entry(int(j)) for j in frames]
        pts = np.concatenate([e[0] for e in es]) if es else np.zeros((0, 3), np.float32)
        views = [(depth, T) for _, depth, T in es if depth is not None and T is not None]
        return Footprint.around(pts, xy, self.cfg, views, self.camera, recorded_z, reach)


__all__ = [
    "Footprint",
    "GroundConfig",
    "GroundSamples",
    "footprint_height",
    "ground_step",
    "height_candidates",
    "visibility_votes",
    "world_samples",
]
