"""Coloured point clouds from depth and RGB through the camera model, and multi-frame fusion.

A :class:`PointCloud` holds points (N, 3) float32 in one frame (usually the
source camera's), their colours (N, 3) uint8, optional semantic labels (N,)
uint8 and a ``far`` flag (N,) for pixels whose depth is unknown: those are
placed :data:`FAR_M` along their ray, so that re-rendering moves them by the
rotation alone (the sky, distant facades) and any real point hides them.

Depth becomes points in one place, :func:`ray_points` (camera-z depth along
the pixels' rays): :func:`frame_cloud`, the expansion's cloud of every pixel,
and :func:`depth_points`, the cloud a viewer draws (the Rerun ``cloud``
layer, the web UI), which keeps only known depth within a range on rays
that look forward.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from mimic_core.errors import ShapeError, check_shape
from mimic_core.expansion.depth import DepthMap, pixel_rays
from mimic_core.geometry import SE3, Camera, CameraMount
from mimic_core.semantics import DYNAMIC_IDS

#: Distance (m) at which points of unknown depth are placed (parallax-free at robot scale).
FAR_M = 1.0e4
#: A viewer's cloud leaves out the pixels whose unit ray has a smaller z (more than ~87 deg off the optical axis,
#: or behind the lens: a fisheye sees past 180 deg), where a z-depth says little about the distance.
MIN_RAY_Z = 0.05


@dataclass
class PointCloud:
    """points (N, 3) float32, colors (N, 3) uint8, far (N,) bool, labels (N,) uint8 or None."""

    points: np.ndarray
    colors: np.ndarray
    far: np.ndarray
    labels: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_shape("points", self.points, (None, 3))
        n = self.points.shape[0]
        check_shape("colors", self.colors, (n, 3))
        check_shape("far", self.far, (n,))
        if self.labels is not None:
            check_shape("labels", self.labels, (n,))
        self.points = np.ascontiguousarray(self.points, np.float32)
        self.colors = np.ascontiguousarray(self.colors, np.uint8)
        self.far = np.ascontiguousarray(self.far, bool)

    def __len__(self) -> int:
        return self.points.shape[0]

    def transformed(self, T: SE3, mask: np.ndarray | None = None) -> PointCloud:
        """The same cloud with every point mapped through ``T`` (far points keep their direction);
        with ``mask`` (N,) bool, only the points it selects (one pass: the neighbour fusion's hot path)."""
        R = np.ascontiguousarray(T.rotation, np.float64)
        t = np.ascontiguousarray(T.translation, np.float64)
        keep = np.ones(len(self), bool) if mask is None else np.asarray(mask, bool)
        n = int(keep.sum())
        pts = np.empty((n, 3), np.float32)
        _transform_selected(self.points, self.far, keep, R, t, pts)
        return PointCloud(pts, self.colors[keep], self.far[keep], None if self.labels is None else self.labels[keep])

    def select(self, mask: np.ndarray) -> PointCloud:
        return PointCloud(
            self.points[mask], self.colors[mask], self.far[mask], None if self.labels is None else self.labels[mask]
        )

    @staticmethod
    def concat(clouds: list[PointCloud]) -> PointCloud:
        clouds = [c for c in clouds if c is not None]
        if not clouds:
            return PointCloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8), np.zeros(0, bool))
        labels = None
        if all(c.labels is not None for c in clouds):
            labels = np.concatenate([c.labels for c in clouds])
        return PointCloud(
            np.concatenate([c.points for c in clouds]),
            np.concatenate([c.colors for c in clouds]),
            np.concatenate([c.far for c in clouds]),
            labels,
        )


@njit(cache=True)
def _transform_selected(points, far, keep, R, t, out):  # pragma: no cover - numba
    """out (K, 3) float32 = R points[keep] + t (t only for points not far), K = keep.sum()."""
    j = 0
    for i in range(points.shape[0]):
        if not keep[i]:
            continue
        x, y, z = np.float64(points[i, 0]), np.float64(points[i, 1]), np.float64(points[i, 2])
        nf = 0.0 if far[i] else 1.0
        out[j, 0] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + nf * t[0]
        out[j, 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + nf * t[1]
        out[j, 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + nf * t[2]
        j += 1


def ray_points(rays: np.ndarray, z: np.ndarray, known: np.ndarray | bool = True) -> np.ndarray:
    """Points (..., 3) float64 along unit rays (..., 3) at camera-z depth ``z`` (...,) where ``known``, and
    :data:`FAR_M` along the ray elsewhere (a ray's z is floored at 1e-6 in magnitude)."""
    rz = np.where(np.abs(rays[..., 2]) > 1e-6, rays[..., 2], 1e-6)
    return rays * np.where(known, z / rz, FAR_M)[..., None]


def depth_points(
    depth: np.ndarray,
    camera: Camera,
    pixels: np.ndarray | None = None,
    *,
    max_m: float = math.inf,
    min_ray_z: float = MIN_RAY_Z,
) -> tuple[np.ndarray, np.ndarray]:
    """The points a viewer draws of a depth image: (N, 3) float64 in the camera frame (OpenCV, metres) and the
    flat pixel indices (N,) they come from, to colour them.

    ``depth``: (H, W) camera-z metres, 0 or NaN where unknown (a depth image of another size is resized to the
    camera's, nearest); ``pixels``: the flat indices into (H, W) to look at (default every pixel). Kept:
    finite depth in (0, ``max_m``) on rays with z above ``min_ray_z`` (:data:`MIN_RAY_Z`)."""
    H, W = int(camera.height), int(camera.width)
    d = np.asarray(depth)
    if d.shape != (H, W):
        d = cv2.resize(d, (W, H), interpolation=cv2.INTER_NEAREST)
    rays = pixel_rays(camera).reshape(-1, 3)
    pix = np.arange(H * W) if pixels is None else np.asarray(pixels, np.int64)
    r = rays[pix]
    z = d.reshape(-1)[pix].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = (r[:, 2] > min_ray_z) & np.isfinite(z) & (z > 0) & (z < max_m)
    return ray_points(r[ok], z[ok]), pix[ok]


def frame_cloud(
    rgb: np.ndarray,
    depth: DepthMap,
    camera: Camera,
    *,
    stride: int = 1,
    unknown: str = "far",
    semantic: np.ndarray | None = None,
) -> PointCloud:
    """One frame's cloud in its camera frame.

    rgb: (H, W, 3) uint8; depth: a :class:`DepthMap` of the same size (camera
    z); unknown: ``far`` (place unknown pixels at :data:`FAR_M`) or ``drop``.
    """
    H, W = int(camera.height), int(camera.width)
    check_shape("rgb", rgb, (H, W, 3))
    check_shape("depth", depth.depth, (H, W))
    if unknown not in ("far", "drop"):
        raise ShapeError(f"frame_cloud: unknown must be 'far' or 'drop', got {unknown!r}")
    rays = pixel_rays(camera)
    sl = (slice(None, None, stride), slice(None, None, stride))
    r, z, ok = rays[sl], depth.depth[sl].astype(np.float64), depth.valid[sl]
    pts = ray_points(r, z, ok)
    keep = np.ones(ok.shape, bool) if unknown == "far" else ok
    keep &= np.isfinite(pts).all(-1)
    lab = None if semantic is None else np.asarray(semantic)[sl][keep]
    return PointCloud(pts[keep].astype(np.float32), rgb[sl][keep], ~ok[keep], lab)


def depth_edges(depth: np.ndarray, ratio: float = 1.15) -> np.ndarray:
    """Pixels at a depth discontinuity: (H, W) bool, from depth (H, W) camera z (0 = unknown, taken as far).

    A pixel is an edge when the farthest and nearest depths of its 3 x 3 neighbourhood differ by more
    than ``ratio``. Silhouette pixels mix the colours of both surfaces (and their depth is either's):
    seen from elsewhere they draw a dark or light outline where the other view shows only one surface.
    """
    d = np.where(np.asarray(depth, np.float32) > 0, depth, FAR_M).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    return cv2.dilate(d, k) > ratio * cv2.erode(d, k)


def camera_poses(ego_poses: SE3, mount: CameraMount) -> SE3:
    """T_world_cam for ego poses T_world_ego (batched)."""
    return ego_poses @ mount.T_ego_cam


def fuse_neighbours(
    primary_T_world_cam: SE3, neighbours: list[tuple[PointCloud, SE3]], dynamic_classes: Collection[int] = DYNAMIC_IDS
) -> PointCloud:
    """Neighbour frames' clouds (each with its T_world_cam) brought into the primary camera frame.

    Far points and points of moving classes (when labelled) are left out: the
    first are the primary's own, the second would be ghosts at the wrong place.
    """
    inv = primary_T_world_cam.inverse()
    out = []
    for cloud, T in neighbours:
        keep = ~cloud.far
        if cloud.labels is not None and dynamic_classes:
            dyn = np.zeros(256, bool)
            dyn[np.asarray(dynamic_classes, np.int64)] = True
            keep &= ~dyn[cloud.labels]
        out.append(cloud.transformed(inv @ T, keep))
    return PointCloud.concat(out)
