"""Re-rendering a point cloud from a new camera pose: forward warping with a z-buffer, then hole filling.

The fast path is three numba kernels (compiled once, cached on disk):

1. ``_project``: every point through the relative pose and the camera model
   (Kannala-Brandt or pinhole), in parallel over points -> target pixel and range.
2. ``_splat``: a z-buffer on range; every point within ``tol`` (relative) of
   the nearest at its pixel is averaged into it (a soft z-buffer: sources
   denser than the target are anti-aliased instead of picked at random), then
   *bleed-through* is removed: a pixel much farther than most of its 8
   neighbours is background seen through a crack in a foreground surface,
   and becomes a hole.
3. ``_fill``: holes are filled from their known neighbours, background first
   (only neighbours at least ``bg_ratio`` of the farthest neighbour's range
   contribute), ring by ring, up to ``fill_radius`` pixels; what is still
   empty stays a reported hole.

:func:`warp_reference_torch` is a straightforward torch scatter z-buffer
(``scatter_reduce`` amin, then a gather): the reference the benchmark times.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from mimic_core.errors import ConfigError
from mimic_core.expansion.cloud import FAR_M, PointCloud
from mimic_core.geometry import SE3, KannalaBrandtCamera, PinholeCamera

#: project points on all cores (numba prange); off by default: on shared 2-core machines a
#: parallel loop waits for its slowest thread, and the serial loop was faster there
PARALLEL = os.environ.get("MIMIC_WARP_PARALLEL", "0") == "1"
#: "empty" range in the kernels (fastmath forbids inf)
BIG = np.float32(1e30)


@njit(fastmath=True, cache=True, inline="always")
def _atan_pos(x):  # pragma: no cover - numba
    """atan(x) for x >= 0, |error| < 1e-5 rad (minimax polynomial on [0, 1] with reciprocal reduction)."""
    inv = x > 1.0
    if inv:
        x = 1.0 / x
    x2 = x * x
    a = x * (0.99997726 + x2 * (-0.33262347 + x2 * (0.19354346 + x2 * (-0.11643287 + x2 * (0.05265332
                                                                                        + x2 * -0.01172120)))))
    return 1.5707963267948966 - a if inv else a


@njit(parallel=PARALLEL, fastmath=True, cache=True)
def _project(pts, R, t, far, model, fx, fy, cx, cy, d, lim, W, H, q0, qn, ab, rng, zc):  # pragma: no cover
    """Per point (in parallel): top-left bilinear pixel q0 and own pixel qn in the padded (H+2, W+2) grid
    (-1: not seen), bilinear fractions ab, range and camera z in the target camera."""
    N = pts.shape[0]
    Wp = W + 2
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    for i in prange(N):
        px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
        x = r00 * px + r01 * py + r02 * pz
        y = r10 * px + r11 * py + r12 * pz
        z = r20 * px + r21 * py + r22 * pz
        if not far[i]:
            x += t[0]
            y += t[1]
            z += t[2]
        q0[i] = -1
        u = -1.0
        v = -1.0
        if model == 0:  # Kannala-Brandt
            rho = math.sqrt(x * x + y * y)
            if z > 0.0:
                theta = _atan_pos(rho / z)
            else:
                theta = math.atan2(rho, z)
            if theta < lim:
                if rho < 1e-9:
                    u, v = cx, cy
                else:
                    t2 = theta * theta
                    s = theta * (1.0 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])))) / rho
                    u = fx * x * s + cx
                    v = fy * y * s + cy
        elif z > 1e-6:  # pinhole, Brown-Conrady (k1, k2, p1, p2, k3)
            a = x / z
            b = y / z
            r2 = a * a + b * b
            if r2 < lim * lim:
                rad = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))
                ab_ = a * b
                u = fx * (a * rad + 2.0 * d[2] * ab_ + d[3] * (r2 + 2.0 * a * a)) + cx
                v = fy * (b * rad + d[2] * (r2 + 2.0 * b * b) + 2.0 * d[3] * ab_) + cy
        if u >= 0.0 and u < W and v >= 0.0 and v < H:
            fu = u - 0.5
            fv = v - 0.5
            i0 = int(math.floor(fu))
            j0 = int(math.floor(fv))
            q0[i] = (j0 + 1) * Wp + (i0 + 1)
            qn[i] = (int(v) + 1) * Wp + (int(u) + 1)
            ab[i, 0] = fu - i0
            ab[i, 1] = fv - j0
            rng[i] = math.sqrt(x * x + y * y + z * z)
            zc[i] = 0.0 if far[i] else z


@njit(fastmath=True, cache=True)
def _splat(q0, qn, ab, rng, zc, colors, W, H, tol, crack, sharp, out_rgb, out_z, out_r, known, win):  # pragma: no cover
    """Soft z-buffer into the padded grid (no bounds checks in the point loops), then crack removal."""
    Wp = W + 2
    Pp = Wp * (H + 2)
    N = q0.shape[0]
    # z-buffers: zN over each point's own pixel, zB over the 2x2 pixels its bilinear footprint touches
    zN = np.full(Pp, BIG, np.float32)
    zB = np.full(Pp, BIG, np.float32)
    wn = np.full(Pp, -1, np.int64)
    for i in range(N):
        q = q0[i]
        if q < 0:
            continue
        r = rng[i]
        j = qn[i]
        if r < zN[j]:
            zN[j] = r
            wn[j] = i
        if r < zB[q]:
            zB[q] = r
        if r < zB[q + 1]:
            zB[q + 1] = r
        if r < zB[q + Wp]:
            zB[q + Wp] = r
        if r < zB[q + Wp + 1]:
            zB[q + Wp + 1] = r
    for j in range(Pp):
        if zN[j] >= BIG:
            zN[j] = zB[j]
        zN[j] *= 1.0 + tol
    acc = np.zeros((Pp, 5), np.float32)
    for i in range(N):
        q = q0[i]
        if q < 0:
            continue
        r = rng[i]
        a = ab[i, 0]
        b = ab[i, 1]
        if sharp != 1.0:  # sharpen the tent: weights toward the nearest pixel
            pa, qa = a**sharp, (1.0 - a) ** sharp
            pb, qb = b**sharp, (1.0 - b) ** sharp
            a = pa / (pa + qa)
            b = pb / (pb + qb)
        c0, c1, c2, zi = np.float32(colors[i, 0]), np.float32(colors[i, 1]), np.float32(colors[i, 2]), zc[i]
        for corner in range(4):
            qq = q + (corner & 1) + (corner >> 1) * Wp
            if r <= zN[qq]:
                w = ((a if corner & 1 else 1.0 - a) * (b if corner >> 1 else 1.0 - b)) + 1e-4
                acc[qq, 0] += w * c0
                acc[qq, 1] += w * c1
                acc[qq, 2] += w * c2
                acc[qq, 3] += w
                acc[qq, 4] += w * zi
    for v in range(H):
        for u in range(W):
            j = (v + 1) * Wp + u + 1
            wsum = acc[j, 3]
            if wsum > 0:
                inv = 1.0 / wsum
                out_rgb[v, u, 0] = acc[j, 0] * inv
                out_rgb[v, u, 1] = acc[j, 1] * inv
                out_rgb[v, u, 2] = acc[j, 2] * inv
                out_z[v, u] = acc[j, 4] * inv
                out_r[v, u] = zN[j] / (1.0 + tol)
                known[v, u] = True
                win[v * W + u] = wn[j]
            else:
                out_r[v, u] = BIG
                known[v, u] = False
    if crack:
        # background seen through a crack: most known neighbours are much nearer
        bad = np.zeros((H, W), np.bool_)
        for v in range(1, H - 1):
            for u in range(1, W - 1):
                if not known[v, u]:
                    continue
                lim = 0.85 * out_r[v, u]
                near = 0
                for dv in range(-1, 2):
                    for du in range(-1, 2):
                        if out_r[v + dv, u + du] < lim:
                            near += 1
                if near >= 5:
                    bad[v, u] = True
        for v in range(H):
            for u in range(W):
                if bad[v, u]:
                    known[v, u] = False
                    out_r[v, u] = BIG


@njit(fastmath=True, cache=True)
def _fill(rgb, z, r, known, radius, bg_ratio, far_r):  # pragma: no cover - numba
    H, W = known.shape
    holes = np.empty((H * W, 2), np.int32)
    n = 0
    for v in range(H):
        for u in range(W):
            if not known[v, u]:
                holes[n, 0] = v
                holes[n, 1] = u
                n += 1
    filled = np.zeros(n, np.bool_)
    for _ in range(radius):
        newly = np.zeros(n, np.bool_)
        any_new = False
        for h in range(n):
            if filled[h]:
                continue
            v, u = holes[h, 0], holes[h, 1]
            # farthest known neighbour, points of unknown depth (far) only if there is nothing else
            rmax = -1.0
            rfar = -1.0
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    vv, uu = v + dv, u + du
                    if vv >= 0 and vv < H and uu >= 0 and uu < W and known[vv, uu]:
                        if r[vv, uu] >= far_r:
                            rfar = r[vv, uu]
                        elif r[vv, uu] > rmax:
                            rmax = r[vv, uu]
            if rmax < 0.0:
                if rfar < 0.0:
                    continue
                rmax = far_r
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            sz = 0.0
            sr = 0.0
            w = 0.0
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    vv, uu = v + dv, u + du
                    if vv >= 0 and vv < H and uu >= 0 and uu < W and known[vv, uu] and r[vv, uu] >= bg_ratio * rmax \
                            and (r[vv, uu] < far_r or rmax >= far_r):
                        s0 += rgb[vv, uu, 0]
                        s1 += rgb[vv, uu, 1]
                        s2 += rgb[vv, uu, 2]
                        sz += z[vv, uu]
                        sr += r[vv, uu]
                        w += 1.0
            rgb[v, u, 0] = s0 / w
            rgb[v, u, 1] = s1 / w
            rgb[v, u, 2] = s2 / w
            z[v, u] = sz / w
            r[v, u] = sr / w
            newly[h] = True
            any_new = True
        if not any_new:
            break
        for h in range(n):
            if newly[h]:
                known[holes[h, 0], holes[h, 1]] = True
                filled[h] = True


def _camera_args(camera):
    if isinstance(camera, KannalaBrandtCamera):
        return 0, np.array([camera.k1, camera.k2, camera.k3, camera.k4, 0.0], np.float32), float(camera.theta_max)
    if isinstance(camera, PinholeCamera):
        return (1, np.array([camera.k1, camera.k2, camera.p1, camera.p2, camera.k3], np.float32),
                float(min(camera.r_max, 1e6)))
    raise ConfigError(f"forward_warp: unsupported camera {type(camera).__name__}")


@dataclass
class View:
    """A re-rendered view.

    image (H, W, 3) uint8; depth (H, W) float32 camera z (0 = unknown or far);
    hole (H, W) bool: no point landed there (before filling); unfilled (H, W)
    bool: still empty after filling (black in ``image``). ``hole & ~unfilled``
    are the filled pixels. semantic (H, W) uint8: the label of each pixel's
    nearest point (0 in holes) when the cloud is labelled.
    """

    image: np.ndarray
    depth: np.ndarray
    hole: np.ndarray
    unfilled: np.ndarray
    semantic: np.ndarray | None = None

    @property
    def hole_fraction(self) -> float:
        return float(self.hole.mean())

    @property
    def unfilled_fraction(self) -> float:
        return float(self.unfilled.mean())


def _relative(T_tgt_src: SE3 | None):
    if T_tgt_src is None:
        return np.eye(3, dtype=np.float32), np.zeros(3, np.float32)
    if not isinstance(T_tgt_src, SE3) or T_tgt_src.shape != ():
        raise ConfigError("forward_warp: T_tgt_src must be one SE3")
    return (np.ascontiguousarray(T_tgt_src.rotation, np.float32),
            np.ascontiguousarray(T_tgt_src.translation, np.float32))


def splat(cloud: PointCloud, T_tgt_src: SE3 | None, camera, *, tol: float = 0.03, crack: bool = True,
          sharp: float = 1.0):
    """Forward-warp ``cloud`` (in the source camera frame) into ``camera`` at ``T_tgt_src``.

    Returns (rgb (H, W, 3) float32, z (H, W) float32, range (H, W) float32
    (:data:`BIG` where empty), known (H, W) bool, labels (H, W) uint8 or None:
    the label of each pixel's nearest point) before hole filling.
    """
    R, t = _relative(T_tgt_src)
    model, d, lim = _camera_args(camera)
    W, H = int(camera.width), int(camera.height)
    N = len(cloud)
    q0 = np.empty(N, np.int64)
    qn = np.empty(N, np.int64)
    ab = np.empty((N, 2), np.float32)
    rng = np.empty(N, np.float32)
    zc = np.empty(N, np.float32)
    _project(cloud.points, R, t, cloud.far, model, float(camera.fx), float(camera.fy), float(camera.cx),
             float(camera.cy), d, lim, W, H, q0, qn, ab, rng, zc)
    rgb = np.zeros((H, W, 3), np.float32)
    z = np.zeros((H, W), np.float32)
    r = np.empty((H, W), np.float32)
    known = np.zeros((H, W), np.bool_)
    win = np.full(W * H, -1, np.int64)
    _splat(q0, qn, ab, rng, zc, cloud.colors, W, H, float(tol), bool(crack), float(sharp), rgb, z, r, known, win)
    labels = None
    if cloud.labels is not None:
        labels = np.where(win >= 0, cloud.labels[np.maximum(win, 0)], 0).astype(np.uint8).reshape(H, W)
    return rgb, z, r, known, labels


def forward_warp(cloud: PointCloud, T_tgt_src: SE3 | None, camera, *, secondary: PointCloud | None = None,
                 fill_radius: int = 8, bg_ratio: float = 0.8, tol: float = 0.03, crack: bool = True,
                 sharp: float = 1.0) -> View:
    """Re-render ``cloud`` from the target camera; holes filled up to ``fill_radius`` pixels.

    cloud / secondary: source-camera-frame clouds; ``secondary`` (e.g. fused
    neighbour frames) only fills pixels the primary cloud leaves empty.
    T_tgt_src maps source camera coordinates to target camera coordinates.
    """
    rgb, z, r, known, labels = splat(cloud, T_tgt_src, camera, tol=tol, crack=crack, sharp=sharp)
    if secondary is not None and len(secondary):
        rgb2, z2, r2, known2, labels2 = splat(secondary, T_tgt_src, camera, tol=tol, crack=crack, sharp=sharp)
        take = ~known & known2
        rgb[take], z[take], r[take] = rgb2[take], z2[take], r2[take]
        if labels is not None and labels2 is not None:
            labels[take] = labels2[take]
        known |= take
    hole = ~known
    if fill_radius > 0 and hole.any():
        _fill(rgb, z, r, known, int(fill_radius), float(bg_ratio), float(0.5 * FAR_M))
    unfilled = ~known
    rgb[unfilled] = 0.0
    z[unfilled] = 0.0
    z[z >= 0.5 * FAR_M] = 0.0
    image = np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
    if labels is not None:
        labels[unfilled] = 0
    return View(image, z, hole, unfilled, labels)


def warp_reference_torch(cloud: PointCloud, T_tgt_src: SE3 | None, camera):
    """Straightforward torch z-buffer (the benchmark's reference): project, ``scatter_reduce`` amin, gather.

    Returns (image (H, W, 3) uint8, hole (H, W) bool); no filling, no averaging.
    """
    import torch

    R, t = _relative(T_tgt_src)
    R, t = R.astype(np.float64), t.astype(np.float64)
    W, H = int(camera.width), int(camera.height)
    p = torch.from_numpy(cloud.points).double()
    far = torch.from_numpy(cloud.far)
    q = p @ torch.from_numpy(R).T + torch.where(far[:, None], 0.0, 1.0) * torch.from_numpy(t)
    uv = camera.project(q)
    rng = torch.linalg.norm(q, dim=1)
    ok = camera._in_front(q) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    idx = (uv[:, 1].clamp(0, H - 1).long() * W + uv[:, 0].clamp(0, W - 1).long())
    key = torch.where(ok, rng, torch.full_like(rng, float("inf")))
    zbuf = torch.full((W * H,), float("inf"), dtype=key.dtype).scatter_reduce(0, idx, key, "amin")
    win = ok & (key == zbuf[idx])
    img = torch.zeros((W * H, 3), dtype=torch.uint8)
    img[idx[win]] = torch.from_numpy(cloud.colors)[win]
    hole = torch.isinf(zbuf)
    return img.reshape(H, W, 3).numpy(), hole.reshape(H, W).numpy()


def warm_up() -> None:
    """Compile (or load from the cache) the kernels on a tiny input."""
    from mimic_core.geometry import coco_front_camera

    cam = coco_front_camera(16, 9)
    pts = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 2.0]], np.float32)
    c = PointCloud(pts, np.zeros((2, 3), np.uint8), np.zeros(2, bool))
    forward_warp(c, None, cam, secondary=c)
    forward_warp(c, None, PinholeCamera(16, 9, 10.0, 10.0, 8.0, 4.5))
