"""Re-rendering a point cloud from a new camera pose: forward warping with a z-buffer, then hole filling.

The fast path is numba kernels (compiled once, cached on disk):

1. ``_project``: every point through the relative pose and the camera model
   (Kannala-Brandt or pinhole) -> target pixel and range; branch-free float32
   on flat arrays so that LLVM vectorises it.
2. ``_splat``: a z-buffer on range; every point within ``tol`` (relative) of
   the nearest at its pixel is averaged into it (a soft z-buffer: sources
   denser than the target are anti-aliased instead of picked at random), then
   *bleed-through* is removed: a pixel much farther than most of its 8
   neighbours is background seen through a crack in a foreground surface:
   it takes the nearer surface when that surface's footprints cover it (a
   magnified surface's points, about a pixel apart, leave some pixels to a
   point behind them) and becomes a hole otherwise. Its buffers are per-thread scratch kept between calls.
   ``_mesh_fill`` then draws a one-point-per-pixel cloud's grid as triangles
   (2 x 2 blocks on one surface) into the gaps a magnified surface leaves.
3. ``_resample`` (when the source image is given): each pixel's colour looked
   up in the source where its surface point projects (same surface only).
4. ``_fill``: holes are filled from their known neighbours, from the background
   side (only neighbours at least ``bg_ratio`` of the farthest range along the
   row within reach contribute), ring by ring, up to ``fill_radius`` pixels;
   what is still empty stays a reported hole.

:func:`warp_reference_torch` is a straightforward torch scatter z-buffer
(``scatter_reduce`` amin, then a gather): the reference the benchmark times.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

from mimic_core.errors import ConfigError
from mimic_core.expansion.cloud import FAR_M, PointCloud
from mimic_core.geometry import SE3, Camera, KannalaBrandtCamera, PinholeCamera, coco_front_camera

#: project points on all cores (numba prange); off by default: on shared 2-core machines a
#: parallel loop waits for its slowest thread, and the serial loop was faster there
PARALLEL = os.environ.get("MIMIC_WARP_PARALLEL", "0") == "1"
#: "empty" range in the kernels (fastmath forbids inf)
BIG = np.float32(1e30)


#: float32 constants for the kernels: a Python float (float64) meeting a float32 value makes numba
#: compute in float64 (slower, and it keeps the loops from vectorising as wide)
_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_HALF = np.float32(0.5)
_HALF_PI = np.float32(math.pi / 2)
_PI = np.float32(math.pi)
_W_EPS = np.float32(1e-4)
_CRACK = np.float32(0.85)
#: positions of projected points beside the view are clamped to +-this many pixels
_OUT = np.float32(1e5)
#: ``_project``'s q0 for a point beside the image and for one the model cannot project
_BESIDE, _UNSEEN = np.int32(-2), np.int32(-1)
#: neighbouring source pixels whose ranges differ by more than this ratio are a depth edge: no mesh
#: triangle spans them (:func:`_mesh_fill`)
MESH_RATIO = 1.15
#: a mesh triangle spanning more target pixels than this (either way) is left out (a fold or a wrap)
MESH_MAX_PX = 32
#: source pixels with a neighbour this many times nearer are a silhouette's background side, of
#: mixed colour (:func:`background_edges`)
MIXED_RATIO = 2.0
#: mesh blocks spanning fewer target pixels than this both ways are left to the splat's footprints
MESH_MIN_PX = 1.5
#: camera models of ``_project``
KANNALA_BRANDT, PINHOLE = 0, 1


@njit(fastmath=True, cache=True, inline="always")
def _atan_unit(x):  # pragma: no cover - numba
    """atan(x) for 0 <= x <= 1 (float32), |error| < 1e-5 rad (minimax polynomial)."""
    x2 = x * x
    return x * (
        np.float32(0.99997726)
        + x2
        * (
            np.float32(-0.33262347)
            + x2
            * (
                np.float32(0.19354346)
                + x2 * (np.float32(-0.11643287) + x2 * (np.float32(0.05265332) + x2 * np.float32(-0.01172120)))
            )
        )
    )


@njit(fastmath=True, cache=True, inline="always")
def _ray_angle(rho, z):  # pragma: no cover - numba
    """atan2(rho, z) for rho >= 0, any z, without branches: one ratio in [0, 1] and selects."""
    az = abs(z)
    lo = min(rho, az)
    hi = max(rho, az)
    a = _atan_unit(lo / (hi if hi > _F0 else _F1))
    a = _HALF_PI - a if rho > az else a  # octant: the ratio was |z| / rho
    return _PI - a if z < _F0 else a


@njit(fastmath=True, cache=True, inline="always")
def _transform(pts, far, i, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2):  # pragma: no cover
    px, py, pz = pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]
    nf = _F0 if far[i] else _F1  # far points move by the rotation alone
    x = r00 * px + r01 * py + r02 * pz + nf * t0
    y = r10 * px + r11 * py + r12 * pz + nf * t1
    z = r20 * px + r21 * py + r22 * pz + nf * t2
    return x, y, z, nf


@njit(fastmath=True, cache=True, inline="always")
def _store(i, ok, u, v, x, y, z, nf, W, H, q0, pt):  # pragma: no cover - numba
    seen = ok & (u >= _F0) & (u < np.float32(W)) & (v >= _F0) & (v < np.float32(H))
    # unseen points get a harmless in-image position: no float -> int conversion out of range
    fu = (u if seen else _HALF) - _HALF
    fv = (v if seen else _HALF) - _HALF
    # fu, fv >= -0.5: truncating them + 1 floors them
    i0 = np.int32(fu + _F1) - 1
    j0 = np.int32(fv + _F1) - 1
    q0[i] = (j0 + 1) * (W + 2) + (i0 + 1) if seen else (_BESIDE if ok else _UNSEEN)
    # beside the view: the position itself (clamped), for mesh blocks that reach into the view;
    # ok is False for NaN / inf positions, which the clamp must not see
    # beside the view: the position itself (finite where ok), for mesh blocks reaching into the view
    pt[4 * i] = fu - np.float32(i0) if seen else u - _HALF
    pt[4 * i + 1] = fv - np.float32(j0) if seen else v - _HALF
    pt[4 * i + 2] = math.sqrt(x * x + y * y + z * z)
    pt[4 * i + 3] = z * nf


@njit(parallel=PARALLEL, fastmath=True, cache=True)
def _project(pts, far, R, t, model, cam, d, W, H, q0, pt):  # pragma: no cover - numba
    """Per point: top-left bilinear pixel q0 in the padded (H+2, W+2) grid and pt = (bilinear
    fractions a, b, range, camera z (0 for far points)) in the target camera. Points the model
    projects beside the image get q0 = -2 and their position (u - 0.5, v - 0.5, possibly huge) in
    place of the fractions; points it cannot project (behind the camera) q0 = -1.

    One loop per model, straight-line float32 code with selects instead of branches: LLVM
    vectorises it (8-16 points per instruction; the scalar loop was 7x slower).
    """
    N = far.shape[0]
    fx, fy, cx, cy, lim = cam[0], cam[1], cam[2], cam[3], cam[4]
    d0, d1, d2, d3, d4 = d[0], d[1], d[2], d[3], d[4]
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    t0, t1, t2 = t[0], t[1], t[2]
    two = np.float32(2.0)
    if model == KANNALA_BRANDT:
        for i in prange(N):
            x, y, z, nf = _transform(pts, far, i, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2)
            rho = math.sqrt(x * x + y * y)
            theta = _ray_angle(rho, z)
            th2 = theta * theta
            # on the axis theta_d / rho -> 1 / z
            axis = rho < np.float32(1e-9)
            s = theta * (_F1 + th2 * (d0 + th2 * (d1 + th2 * (d2 + th2 * d3)))) / (_F1 if axis else rho)
            s = (_F1 / (z if z > _F0 else _F1)) if axis else s
            ok = (theta < lim) & ~(axis & (z <= _F0))
            _store(i, ok, fx * x * s + cx, fy * y * s + cy, x, y, z, nf, W, H, q0, pt)
    else:  # pinhole, Brown-Conrady (k1, k2, p1, p2, k3)
        for i in prange(N):
            x, y, z, nf = _transform(pts, far, i, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2)
            ok = z > np.float32(1e-6)
            iz = _F1 / (z if ok else _F1)
            a = x * iz
            b = y * iz
            r2 = a * a + b * b
            ok = ok & (r2 < lim * lim)
            rad = _F1 + r2 * (d0 + r2 * (d1 + r2 * d4))
            ab_ = a * b
            u = fx * (a * rad + two * d2 * ab_ + d3 * (r2 + two * a * a)) + cx
            v = fy * (b * rad + d2 * (r2 + two * b * b) + two * d3 * ab_) + cy
            _store(i, ok, u, v, x, y, z, nf, W, H, q0, pt)


@njit(fastmath=True, cache=True, inline="always")
def _add(acc, j, w, c0, c1, c2, zi):  # pragma: no cover - numba
    k = 5 * j
    acc[k] += w * c0
    acc[k + 1] += w * c1
    acc[k + 2] += w * c2
    acc[k + 3] += w
    acc[k + 4] += w * zi


@njit(fastmath=True, cache=True, inline="always")
def _mend_cracks(zN, zB, wn, bad, W, H):  # pragma: no cover - numba
    """One pass of ``_splat``'s crack mending on the padded grid: zN (Pp,) each pixel's range (own
    point, or nearest footprint), zB (Pp,) the nearest footprint's, wn (Pp,) the own point; bad (H W,)
    scratch. A pixel whose range is over 1 / ``_CRACK`` times that of 5 of its 8 neighbours and whose
    nearest footprint is within it takes that footprint's range and its nearest neighbour's point.
    Returns the number of pixels mended."""
    Wp = W + 2
    n = 0
    for v in range(1, H - 1):
        j0 = (v + 1) * Wp + 1
        r0, r1, r2 = zN[j0 - Wp : j0 - Wp + W], zN[j0 : j0 + W], zN[j0 + Wp : j0 + Wp + W]
        b_row, bad_row = zB[j0 : j0 + W], bad[v * W : (v + 1) * W]
        for u in range(1, W - 1):
            lim = _CRACK * r1[u]
            near = (
                (r0[u - 1] < lim)
                + (r0[u] < lim)
                + (r0[u + 1] < lim)
                + (r1[u - 1] < lim)
                + (r1[u + 1] < lim)
                + (r2[u - 1] < lim)
                + (r2[u] < lim)
                + (r2[u + 1] < lim)
            )
            bad_row[u] = near >= 5 and b_row[u] < lim
    for v in range(1, H - 1):
        j0 = (v + 1) * Wp + 1
        bad_row = bad[v * W : (v + 1) * W]
        for u in range(1, W - 1):
            if bad_row[u]:
                j = j0 + u
                best, zb = -1, BIG
                for dj in (j - Wp - 1, j - Wp, j - Wp + 1, j - 1, j + 1, j + Wp - 1, j + Wp, j + Wp + 1):
                    if wn[dj] >= 0 and zN[dj] < zb:
                        best, zb = dj, zN[dj]
                zN[j] = zB[j]
                wn[j] = wn[best] if best >= 0 else -1
                n += 1
    return n


@njit(fastmath=True, cache=True)
def _splat(
    q0, pt, colors, W, H, tol, crack, sharp, zN, zB, wn, acc, bad, out_rgb, out_z, out_r, known, win
):  # pragma: no cover - numba
    """Soft z-buffer into the padded grid (no bounds checks in the point loops), then crack removal.

    All arrays flat (1-D: constant strides let LLVM vectorise the pixel loops): q0 (N,), pt (4 N,)
    from ``_project``, colors (3 N,) uint8; scratch of any content: zN, zB (Pp,) float32, wn (Pp,)
    int32, acc (5 Pp,) float32, bad (H W,) bool; outputs, every pixel written: out_rgb (3 H W,),
    out_z, out_r (H W,) float32, known (H W,) bool, win (H W,) int32.
    """
    Wp = W + 2
    Pp = Wp * (H + 2)
    N = q0.shape[0]
    # z-buffers: zN over each point's own pixel, zB over the 2x2 pixels its bilinear footprint touches
    zN[:] = BIG
    zB[:] = BIG
    wn[:] = -1
    for i in range(N):
        q = q0[i]
        if q < 0:
            continue
        r = pt[4 * i + 2]
        # own pixel: the footprint corner nearest the point (fractions of 0.5 and more are right / below)
        j = q + np.int32(pt[4 * i] >= _HALF) + Wp * np.int32(pt[4 * i + 1] >= _HALF)
        # min() and selects, not ifs: which point is nearer is a coin toss the branch predictor loses
        zj = zN[j]
        wn[j] = i if r < zj else wn[j]
        zN[j] = min(zj, r)
        zB[q] = min(zB[q], r)
        zB[q + 1] = min(zB[q + 1], r)
        zB[q + Wp] = min(zB[q + Wp], r)
        zB[q + Wp + 1] = min(zB[q + Wp + 1], r)
    # pixels no point calls its own take the nearest footprint
    for j in range(Pp):
        zN[j] = zN[j] if zN[j] < BIG else zB[j]
    if crack:
        # a magnified surface's points can leave pixels to a farther point (background seen between
        # them) that its footprints still cover: a pixel much farther than most (5 of 8) of its
        # neighbours and covered by a footprint as near as they are takes that surface (its label
        # from its nearest neighbour). Own pixels elsewhere keep a silhouette from fattening. Up to
        # three passes: where a row and a column between the points were background, their pixels
        # have too few nearer neighbours until those beside them are mended (gaps are under 2 px).
        for _ in range(3):
            if _mend_cracks(zN, zB, wn, bad, W, H) == 0:
                break
    # points up to tol farther than a pixel's range are averaged into it
    tol1 = np.float32(1.0 + tol)
    for j in range(Pp):
        zB[j] = zN[j] * tol1
    acc[:] = 0.0
    sh = np.float32(sharp)
    for i in range(N):
        q = q0[i]
        if q < 0:
            continue
        a, b, r, zi = pt[4 * i], pt[4 * i + 1], pt[4 * i + 2], pt[4 * i + 3]
        if sharp != 1.0:  # sharpen the tent: weights toward the nearest pixel
            pa, qa = a**sh, (_F1 - a) ** sh
            pb, qb = b**sh, (_F1 - b) ** sh
            a = pa / (pa + qa)
            b = pb / (pb + qb)
        c0, c1, c2 = np.float32(colors[3 * i]), np.float32(colors[3 * i + 1]), np.float32(colors[3 * i + 2])
        a0, b0 = _F1 - a, _F1 - b
        if r <= zB[q]:
            _add(acc, q, a0 * b0 + _W_EPS, c0, c1, c2, zi)
        if r <= zB[q + 1]:
            _add(acc, q + 1, a * b0 + _W_EPS, c0, c1, c2, zi)
        if r <= zB[q + Wp]:
            _add(acc, q + Wp, a0 * b + _W_EPS, c0, c1, c2, zi)
        if r <= zB[q + Wp + 1]:
            _add(acc, q + Wp + 1, a * b + _W_EPS, c0, c1, c2, zi)
    # the pixel loops index row slices: offsets from the row start keep numba's negative-index
    # wraparound out of the loop, and LLVM vectorises them (10x faster than flat p +- W indexing)
    for v in range(H):
        j0, p0 = (v + 1) * Wp + 1, v * W
        a_row, zn_row, wn_row = acc[5 * j0 : 5 * (j0 + W)], zN[j0 : j0 + W], wn[j0 : j0 + W]
        rgb_row, z_row, r_row = out_rgb[3 * p0 : 3 * (p0 + W)], out_z[p0 : p0 + W], out_r[p0 : p0 + W]
        kn_row, win_row = known[p0 : p0 + W], win[p0 : p0 + W]
        for u in range(W):
            wsum = a_row[5 * u + 3]
            has = wsum > _F0
            inv = _F1 / (wsum if has else _F1)
            inv = inv if has else _F0  # unknown pixels: colour and z 0
            rgb_row[3 * u] = a_row[5 * u] * inv
            rgb_row[3 * u + 1] = a_row[5 * u + 1] * inv
            rgb_row[3 * u + 2] = a_row[5 * u + 2] * inv
            z_row[u] = a_row[5 * u + 4] * inv
            r_row[u] = zn_row[u] if has else BIG
            kn_row[u] = has
            win_row[u] = wn_row[u] if has else -1
    if crack:
        # background seen through a crack: most (5 of 8) known neighbours are much nearer
        # (unknown pixels are BIG: never nearer). Flags first, then applied: the test reads the ranges
        for v in range(1, H - 1):
            r0, r1, r2 = out_r[(v - 1) * W : v * W], out_r[v * W : (v + 1) * W], out_r[(v + 1) * W : (v + 2) * W]
            kn_row, bad_row = known[v * W : (v + 1) * W], bad[v * W : (v + 1) * W]
            for u in range(1, W - 1):
                lim = _CRACK * r1[u]
                near = (
                    (r0[u - 1] < lim)
                    + (r0[u] < lim)
                    + (r0[u + 1] < lim)
                    + (r1[u - 1] < lim)
                    + (r1[u + 1] < lim)
                    + (r2[u - 1] < lim)
                    + (r2[u] < lim)
                    + (r2[u + 1] < lim)
                )
                bad_row[u] = kn_row[u] and near >= 5
        for v in range(1, H - 1):
            r_row, kn_row, bad_row = out_r[v * W : (v + 1) * W], known[v * W : (v + 1) * W], bad[v * W : (v + 1) * W]
            for u in range(1, W - 1):
                b_ = bad_row[u]
                kn_row[u] = kn_row[u] and not b_
                r_row[u] = BIG if b_ else r_row[u]


@njit(fastmath=True, cache=True, inline="always")
def _tri(
    xa, ya, xb, yb, xc, yc, pa, pb, pc, pt, colors, W, H, known, out_rgb, out_z, out_r, win, max_px, near, meshed
):  # pragma: no cover - numba
    """Rasterise the triangle of source grid points pa, pb, pc (target positions (x, y), pixel x centred
    at x) into the target, z-tested on range: into holes, and over splatted pixels farther than
    ``1 / near`` times its range. Range, camera z and colour are interpolated barycentrically; ``win``
    takes the corner of the largest weight (its label).
    """
    lx, hx = min(xa, xb, xc), max(xa, xb, xc)
    ly, hy = min(ya, yb, yc), max(ya, yb, yc)
    if hx - lx > max_px or hy - ly > max_px:
        return
    x0 = max(np.int32(math.ceil(lx)), 0)  # positions are within +-_OUT: no int overflow
    x1 = min(np.int32(math.floor(hx)), W - 1)
    y0 = max(np.int32(math.ceil(ly)), 0)
    y1 = min(np.int32(math.floor(hy)), H - 1)
    if x1 < x0 or y1 < y0:
        return
    area = (xb - xa) * (yc - ya) - (xc - xa) * (yb - ya)
    if abs(area) < np.float32(1e-6):
        return
    inv = _F1 / area
    eps = np.float32(-1e-4)
    for y in range(y0, y1 + 1):
        fy = np.float32(y)
        for x in range(x0, x1 + 1):
            p = y * W + x
            fx = np.float32(x)
            wb = ((fx - xa) * (yc - ya) - (xc - xa) * (fy - ya)) * inv
            wc = ((xb - xa) * (fy - ya) - (fx - xa) * (yb - ya)) * inv
            wa = _F1 - wb - wc
            if wa < eps or wb < eps or wc < eps:
                continue
            r = wa * pt[4 * pa + 2] + wb * pt[4 * pb + 2] + wc * pt[4 * pc + 2]
            # a splatted pixel is kept unless the surface is clearly nearer (background between points)
            if r >= (out_r[p] * near if known[p] and not meshed[p] else out_r[p]):
                continue
            meshed[p] = True
            out_r[p] = r
            out_z[p] = wa * pt[4 * pa + 3] + wb * pt[4 * pb + 3] + wc * pt[4 * pc + 3]
            for ch in range(3):
                out_rgb[3 * p + ch] = (
                    wa * np.float32(colors[3 * pa + ch])
                    + wb * np.float32(colors[3 * pb + ch])
                    + wc * np.float32(colors[3 * pc + ch])
                )
            win[p] = pa if (wa >= wb and wa >= wc) else (pb if wb >= wc else pc)


@njit(fastmath=True, cache=True, inline="always")
def _grid_row(q0, pt, far, j, Ws, Wp, xs, ys, ok):  # pragma: no cover - numba
    """Target positions (pixel x centred at x) of source grid row j's points, and whether each is usable."""
    for i in range(Ws):
        p = j * Ws + i
        q = q0[p]
        inside = q >= 0
        qq = q if inside else 0
        jj = qq // Wp
        # beside the view (q0 = -2) pt holds the position itself, clamped here (not in _project: its
        # loop stops vectorising) so that the rasteriser's float -> int conversions stay in range
        xs[i] = np.float32(qq - jj * Wp - 1) + pt[4 * p] if inside else min(max(pt[4 * p], -_OUT), _OUT)
        ys[i] = np.float32(jj - 1) + pt[4 * p + 1] if inside else min(max(pt[4 * p + 1], -_OUT), _OUT)
        ok[i] = q != -1 and not far[p]  # projected points are finite: the models bound theta / radius


@njit(fastmath=True, cache=True)
def _mesh_fill(
    q0, pt, far, colors, Ws, Hs, W, H, ratio, max_px, near, known, out_rgb, out_z, out_r, win, meshed
):  # pragma: no cover - numba
    """Fill the splat's gaps with the source grid's surface: every 2 x 2 block of neighbouring source
    pixels on one surface (all projected, none far, ranges within ``ratio`` of each other) is two triangles
    rasterised into the target (:func:`_tri`). Where the new view magnifies a surface (a near object,
    a move toward it), one point per source pixel leaves gaps between the points that background
    would otherwise show through, or hole filling smear. A block across a depth edge is left out, so
    disocclusions stay holes. Blocks spanning less than ``MESH_MIN_PX`` target pixels either way are
    skipped: the splat's two-pixel footprints already cover them (most blocks, most of the time).

    q0, pt: ``_project`` of the grid's Ws x Hs points (row-major); far (N,); colors (3 N,) uint8;
    known (H W,) as the splat left it; out_rgb (3 H W,), out_z, out_r (H W,) and win (H W,) are
    written where a triangle lands, which ``meshed`` (H W,) bool marks; those pixels become known.
    Returns the number of meshed pixels.
    """
    Wp = W + 2
    meshed[:] = False
    xa = np.empty(Ws, np.float32)
    ya = np.empty(Ws, np.float32)
    oka = np.empty(Ws, np.bool_)
    xb = np.empty(Ws, np.float32)
    yb = np.empty(Ws, np.float32)
    okb = np.empty(Ws, np.bool_)
    _grid_row(q0, pt, far, 0, Ws, Wp, xa, ya, oka)
    lo = np.float32(MESH_MIN_PX)
    for j in range(Hs - 1):
        _grid_row(q0, pt, far, j + 1, Ws, Wp, xb, yb, okb)
        for i in range(Ws - 1):
            if not (oka[i] and oka[i + 1] and okb[i] and okb[i + 1]):
                continue
            x00, x01, x10, x11 = xa[i], xa[i + 1], xb[i], xb[i + 1]
            y00, y01, y10, y11 = ya[i], ya[i + 1], yb[i], yb[i + 1]
            if (
                max(x00, x01, x10, x11) - min(x00, x01, x10, x11) < lo
                and max(y00, y01, y10, y11) - min(y00, y01, y10, y11) < lo
            ):
                continue
            p00 = j * Ws + i
            p01 = p00 + 1
            p10 = p00 + Ws
            p11 = p10 + 1
            r00, r01, r10, r11 = pt[4 * p00 + 2], pt[4 * p01 + 2], pt[4 * p10 + 2], pt[4 * p11 + 2]
            if max(r00, r01, r10, r11) > ratio * min(r00, r01, r10, r11):
                continue
            _tri(
                x00,
                y00,
                x01,
                y01,
                x11,
                y11,
                p00,
                p01,
                p11,
                pt,
                colors,
                W,
                H,
                known,
                out_rgb,
                out_z,
                out_r,
                win,
                max_px,
                near,
                meshed,
            )
            _tri(
                x00,
                y00,
                x11,
                y11,
                x10,
                y10,
                p00,
                p11,
                p10,
                pt,
                colors,
                W,
                H,
                known,
                out_rgb,
                out_z,
                out_r,
                win,
                max_px,
                near,
                meshed,
            )
        xa, xb = xb, xa
        ya, yb = yb, ya
        oka, okb = okb, oka
    n = 0
    for p in range(W * H):
        if meshed[p]:
            known[p] = True
            n += 1
    return n


@njit(fastmath=True, cache=True)
def _fill(rgb, z, r, known, radius, bg_ratio, far_r, r_bg):  # pragma: no cover - numba
    """Hole filling, ring by ring, from known 8-neighbours at least ``bg_ratio`` of a reference range.

    Up to ``radius`` rings. The reference is the farthest known range ``r_bg`` (H, W) within
    ``radius`` pixels along the hole's row: a hole a move opens beside a near object (the uncovered
    background, on the row of the motion) is filled from its background side only, not half with the
    occluder's colour from the side next to it. Its pixels next to the occluder wait for the
    background to arrive; in the last ring those still waiting take their farthest neighbours. Far
    points (sky, beyond the depth's reach) are the farthest of all.
    """
    H, W = known.shape
    holes = np.empty((H * W, 2), np.int32)
    n = 0
    for v in range(H):
        for u in range(W):
            if not known[v, u]:
                holes[n, 0] = v
                holes[n, 1] = u
                n += 1
    newly = np.zeros(n, np.bool_)
    ring = 0
    while ring < radius and n > 0:
        use_bg = ring < radius - 1
        any_new = False
        for h in range(n):
            newly[h] = False
            v, u = holes[h, 0], holes[h, 1]
            rmax = -1.0
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    vv, uu = v + dv, u + du
                    if vv >= 0 and vv < H and uu >= 0 and uu < W and known[vv, uu] and r[vv, uu] > rmax:
                        rmax = r[vv, uu]
            if rmax < 0.0:
                continue
            ref = max(rmax, r_bg[v, u]) if use_bg else rmax
            lim = bg_ratio * (far_r if ref >= far_r else ref)
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            sz = 0.0
            sr = 0.0
            w = 0.0
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    vv, uu = v + dv, u + du
                    if vv >= 0 and vv < H and uu >= 0 and uu < W and known[vv, uu] and r[vv, uu] >= lim:
                        s0 += rgb[vv, uu, 0]
                        s1 += rgb[vv, uu, 1]
                        s2 += rgb[vv, uu, 2]
                        sz += z[vv, uu]
                        sr += r[vv, uu]
                        w += 1.0
            if w == 0.0:
                continue  # only the occluder next to it so far: the background may still come
            rgb[v, u, 0] = s0 / w
            rgb[v, u, 1] = s1 / w
            rgb[v, u, 2] = s2 / w
            z[v, u] = sz / w
            r[v, u] = sr / w
            newly[h] = True
            any_new = True
        if not any_new:
            if use_bg:  # nothing moved: neither would the next rings but the last
                ring = radius - 1
                continue
            break
        m = 0  # the filled ones become known and leave the list
        for h in range(n):
            if newly[h]:
                known[holes[h, 0], holes[h, 1]] = True
            else:
                holes[m, 0] = holes[h, 0]
                holes[m, 1] = holes[h, 1]
                m += 1
        n = m
        ring += 1


@njit(fastmath=True, cache=True)
def _resample(q0, pt, src, src_z, src_mixed, Ws, rgb, known, far_r, r, tol, tol_abs):  # pragma: no cover - numba
    """Backward colour lookup: every known target pixel takes the depth-consistent bilinear colour of the
    source image where its surface point projects (``_project`` of the target pixels' points into the
    source camera: q0, pt). A pixel with no consistent tap keeps its splatted colour where a nearer
    surface covers its point in the source (uncovered by the move: the source shows the occluder there)
    and takes the plain bilinear colour otherwise (a pixel mixing two surfaces).

    src (Hs + 2, Ws + 2, 3) float32 and src_z (Hs + 2, Ws + 2) float32 (0 = unknown depth: far) are
    padded by one pixel (edge-replicated), as ``_project``'s padded indices expect; rgb (H W, 3),
    known, r (H W,) flat views of the target. A tap shows the same surface when the inverse depths
    differ by at most tol_abs (1/m) + tol (relative).
    """
    n = known.shape[0]
    Wp = Ws + 2
    for p in range(n):
        if not known[p]:
            continue
        q = q0[p]
        if q < 0:
            continue
        a, b, zi = pt[4 * p], pt[4 * p + 1], pt[4 * p + 3]
        # compared in inverse depth (far = 0): lenient far away, where one pixel spans metres of
        # ground, strict near, where foreground and background differ most
        di_ = _F0 if (r[p] >= far_r or zi <= _F0) else _F1 / zi
        lim = tol_abs + tol * di_
        j0 = q // Wp
        i0 = q - j0 * Wp
        s0 = np.float32(0.0)
        s1 = np.float32(0.0)
        s2 = np.float32(0.0)
        ws = np.float32(0.0)
        wm = np.float32(0.0)
        for dj in range(2):
            for di in range(2):
                w = (a if di else _F1 - a) * (b if dj else _F1 - b)
                zt = src_z[j0 + dj, i0 + di]
                dt = _F1 / zt if zt > _F0 else _F0
                same = abs(dt - di_) <= lim  # the tap shows the same surface
                if same and w > _F0:
                    if src_mixed[j0 + dj, i0 + di]:
                        wm += w
                    else:
                        s0 += w * src[j0 + dj, i0 + di, 0]
                        s1 += w * src[j0 + dj, i0 + di, 1]
                        s2 += w * src[j0 + dj, i0 + di, 2]
                        ws += w
        if ws <= np.float32(0.05) and wm > np.float32(0.05):
            # the surface shows only in background pixels at a silhouette, whose colour is part the
            # occluder's: left to the hole filling (from the background), or they outline the occluder
            known[p] = False
            r[p] = BIG
            continue
        if ws <= np.float32(0.05):
            # no tap of the same surface. If a nearer surface covers the point in the source (an
            # occluder: this pixel was uncovered by the move), the source shows the occluder's colour
            # there, not this surface's: keep the splatted colour of the point itself. Otherwise (a
            # pixel mixing two surfaces, as the source's own edge pixels do) the plain bilinear colour.
            nearer = np.float32(0.0)
            s0 = s1 = s2 = ws = np.float32(0.0)
            for dj in range(2):
                for di in range(2):
                    w = (a if di else _F1 - a) * (b if dj else _F1 - b)
                    zt = src_z[j0 + dj, i0 + di]
                    dt = _F1 / zt if zt > _F0 else _F0
                    nearer += w if dt > di_ + lim else _F0
                    s0 += w * src[j0 + dj, i0 + di, 0]
                    s1 += w * src[j0 + dj, i0 + di, 1]
                    s2 += w * src[j0 + dj, i0 + di, 2]
                    ws += w
            if nearer >= _HALF * ws:
                continue
        rgb[p, 0] = s0 / ws
        rgb[p, 1] = s1 / ws
        rgb[p, 2] = s2 / ws


def _row_background(r: np.ndarray, known: np.ndarray, radius: int) -> np.ndarray:
    """(H, W) float32: the farthest known range within ``radius`` pixels along each row (-1: none)."""
    rk = np.where(known, r, -1.0).astype(np.float32)
    return cv2.dilate(rk, np.ones((1, 2 * radius + 1), np.uint8))


def background_edges(depth: np.ndarray, ratio: float = MIXED_RATIO) -> np.ndarray:
    """(H, W) bool: the background side of depth edges, pixels with a neighbour (3 x 3) more than
    ``ratio`` times nearer; depth (H, W) camera z, 0 = unknown (farthest of all). Their colour mixes
    in the occluder's (a silhouette's anti-aliasing, the resize to the output size)."""
    d = np.where(np.asarray(depth, np.float32) > 0, depth, FAR_M).astype(np.float32)
    return np.ascontiguousarray(d > ratio * cv2.erode(d, np.ones((3, 3), np.uint8)))


def _camera_args(camera: Camera) -> tuple[int, np.ndarray, np.ndarray]:
    """(model, (fx, fy, cx, cy, limit) float32, distortion (5,) float32) for ``_project``."""
    if isinstance(camera, KannalaBrandtCamera):
        model, lim = KANNALA_BRANDT, float(camera.theta_max)
        d = np.array([camera.k1, camera.k2, camera.k3, camera.k4, 0.0], np.float32)
    elif isinstance(camera, PinholeCamera):
        model, lim = PINHOLE, float(min(camera.r_max, 1e6))
        d = np.array([camera.k1, camera.k2, camera.p1, camera.p2, camera.k3], np.float32)
    else:
        raise ConfigError(f"forward_warp: unsupported camera {type(camera).__name__}")
    return model, np.array([camera.fx, camera.fy, camera.cx, camera.cy, lim], np.float32), d


class _Scratch(threading.local):
    """Per-thread kernel buffers, kept between calls: allocating (and first touching) ~5 MB per frame
    cost as much as the kernels (the freshly mapped pages fault in one by one)."""

    def __init__(self):
        self.n = -1
        self.shape = None

    def points(self, N):
        if self.n < N:
            self.n = N
            self.q0 = np.empty(N, np.int32)
            self.pt = np.empty((N, 4), np.float32)
        return self.q0[:N], self.pt[:N]

    def pixels(self, W, H):
        if self.shape != (W, H):
            self.shape = (W, H)
            Pp = (W + 2) * (H + 2)
            self.zN = np.empty(Pp, np.float32)
            self.zB = np.empty(Pp, np.float32)
            self.wn = np.empty(Pp, np.int32)
            self.acc = np.empty(5 * Pp, np.float32)
            self.bad = np.empty(H * W, np.bool_)
            self.win = np.empty(W * H, np.int32)
        return self.zN, self.zB, self.wn, self.acc, self.bad, self.win


_scratch = _Scratch()


@dataclass
class View:
    """A re-rendered view.

    image (H, W, 3) uint8; depth (H, W) float32 camera z (0 = unknown or far);
    hole (H, W) bool: no point or mesh triangle landed there, or the source shows its surface only
    in a silhouette's mixed pixels (before filling); unfilled (H, W)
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
    return (
        np.ascontiguousarray(T_tgt_src.rotation, np.float32),
        np.ascontiguousarray(T_tgt_src.translation, np.float32),
    )


def splat(
    cloud: PointCloud,
    T_tgt_src: SE3 | None,
    camera: Camera,
    *,
    tol: float = 0.03,
    crack: bool = True,
    sharp: float = 1.0,
    grid: tuple[int, int] | None = None,
    mesh_ratio: float = MESH_RATIO,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Forward-warp ``cloud`` (in the source camera frame) into ``camera`` at ``T_tgt_src``.

    grid: (Hs, Ws) when the cloud is one point per source pixel in row-major order (what
    :func:`~mimic_core.expansion.cloud.frame_cloud` makes): the pixels the points leave empty
    are then filled with the grid's surface where it is continuous (:func:`_mesh_fill`, blocks
    whose ranges differ by at most ``mesh_ratio``), so a magnified surface has no cracks.

    Returns (rgb (H, W, 3) float32, z (H, W) float32, range (H, W) float32
    (:data:`BIG` where empty), known (H, W) bool, labels (H, W) uint8 or None:
    the label of each pixel's nearest point) before hole filling.
    """
    R, t = _relative(T_tgt_src)
    model, cam, d = _camera_args(camera)
    W, H = int(camera.width), int(camera.height)
    q0, pt = _scratch.points(len(cloud))
    _project(cloud.points.reshape(-1), cloud.far, R, t, model, cam, d, W, H, q0, pt.reshape(-1))
    zN, zB, wn, acc, bad, win = _scratch.pixels(W, H)
    # every pixel of the outputs is written by the kernel
    rgb = np.empty((H, W, 3), np.float32)
    z = np.empty((H, W), np.float32)
    r = np.empty((H, W), np.float32)
    known = np.empty((H, W), np.bool_)
    _splat(
        q0,
        pt.reshape(-1),
        cloud.colors.reshape(-1),
        W,
        H,
        float(tol),
        bool(crack),
        float(sharp),
        zN,
        zB,
        wn,
        acc,
        bad,
        rgb.reshape(-1),
        z.reshape(-1),
        r.reshape(-1),
        known.reshape(-1),
        win,
    )
    if grid is not None and int(grid[0]) * int(grid[1]) == len(cloud) and int(grid[0]) > 1 and int(grid[1]) > 1:
        _mesh_fill(
            q0,
            pt.reshape(-1),
            cloud.far,
            cloud.colors.reshape(-1),
            int(grid[1]),
            int(grid[0]),
            W,
            H,
            np.float32(mesh_ratio),
            MESH_MAX_PX,
            np.float32(1.0 / (1.0 + tol)),
            known.reshape(-1),
            rgb.reshape(-1),
            z.reshape(-1),
            r.reshape(-1),
            win,
            bad,
        )
    labels = None
    if cloud.labels is not None:
        labels = np.where(win >= 0, cloud.labels[np.maximum(win, 0)], 0).astype(np.uint8).reshape(H, W)
    return rgb, z, r, known, labels


@dataclass(frozen=True)
class PaddedSource:
    """A source frame as the colour lookup reads it, padded by one pixel (edge-replicated): rgb
    (Hs + 2, Ws + 2, 3) float32, depth (Hs + 2, Ws + 2) float32 camera z (0 = unknown), mixed
    (Hs + 2, Ws + 2) bool (:func:`background_edges`); shape (Hs, Ws). Made once per frame by
    :func:`pad_source` when several views are rendered from it."""

    rgb: np.ndarray
    depth: np.ndarray
    mixed: np.ndarray
    shape: tuple[int, int]


def pad_source(img: np.ndarray, dep: np.ndarray, mixed_ratio: float = MIXED_RATIO) -> PaddedSource:
    """img (Hs, Ws, 3) uint8 and dep (Hs, Ws) camera z -> :class:`PaddedSource`."""
    if img.shape[:2] != dep.shape:
        raise ConfigError(f"forward_warp: source image {img.shape[:2]} and depth {dep.shape} do not match in size")
    src = cv2.copyMakeBorder(img, 1, 1, 1, 1, cv2.BORDER_REPLICATE).astype(np.float32)
    src_z = cv2.copyMakeBorder(np.asarray(dep, np.float32), 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    mixed = cv2.copyMakeBorder(
        background_edges(dep, mixed_ratio).view(np.uint8), 1, 1, 1, 1, cv2.BORDER_REPLICATE
    ).view(np.bool_)
    return PaddedSource(src, src_z, mixed, (int(dep.shape[0]), int(dep.shape[1])))


def resample_source(
    rgb: np.ndarray,
    r: np.ndarray,
    known: np.ndarray,
    T_tgt_src: SE3 | None,
    camera: Camera,
    source: tuple[np.ndarray, np.ndarray] | PaddedSource,
    source_camera: Camera,
    tol: float = 0.1,
    tol_inv_m: float = 0.01,
    mixed_ratio: float = MIXED_RATIO,
) -> None:
    """Replace, in place, the splatted colour of every known target pixel by a lookup in the source image.

    rgb (H, W, 3) float32, r (H, W) range, known (H, W): a :func:`splat` of the target ``camera``;
    source: (image (Hs, Ws, 3) uint8, depth (Hs, Ws) camera z, 0 = unknown) seen by ``source_camera``,
    or the same as a :class:`PaddedSource` (made once for many views).
    Splatting averages points into a tent two pixels wide, a blur the true view does not have;
    forward depth with a backward bilinear colour lookup (the pixel's surface point, at its range,
    projected into the source) keeps the source's sharpness. A lookup only uses taps of the same
    surface (inverse depths within ``tol_inv_m`` 1/m plus ``tol`` relative), so edges do not mix
    foreground and background. On the audit's simulated logs a source at the output size did
    better than the full-resolution frame (its area averaging matches how the true view is made).
    """
    from mimic_core.expansion.depth import pixel_rays

    ps = source if isinstance(source, PaddedSource) else pad_source(*source, mixed_ratio=mixed_ratio)
    Hs, Ws = int(source_camera.height), int(source_camera.width)
    if ps.shape != (Hs, Ws):
        raise ConfigError(f"forward_warp: source image / depth {ps.shape} do not match the source camera ({Hs}, {Ws})")
    T_src_tgt = None if T_tgt_src is None else T_tgt_src.inverse()
    R, t = _relative(T_src_tgt)
    model, cam, d = _camera_args(source_camera)
    far_r = np.float32(0.5 * FAR_M)
    far = (r >= far_r).reshape(-1)
    pts = (pixel_rays(camera) * np.where(far.reshape(r.shape), 1.0, r)[..., None]).astype(np.float32).reshape(-1)
    n = far.shape[0]
    q0 = np.empty(n, np.int32)
    pt = np.empty(4 * n, np.float32)
    _project(pts, far, R, t, model, cam, d, Ws, Hs, q0, pt)
    _resample(
        q0,
        pt,
        ps.rgb,
        ps.depth,
        ps.mixed,
        Ws,
        rgb.reshape(-1, 3),
        known.reshape(-1),
        far_r,
        r.reshape(-1),
        np.float32(tol),
        np.float32(tol_inv_m),
    )


def already_seen(cloud: PointCloud, depth: np.ndarray, camera: Camera, tol: float = 0.05) -> np.ndarray:
    """Which points of ``cloud`` (in ``camera``'s frame) that camera already sees: (N,) bool.

    depth: (H, W) camera z of the camera's own frame (0 = unknown). A point is seen when it
    projects into the image onto a pixel whose depth is within ``tol`` (relative) of its own;
    points outside the view or hidden behind what the camera sees are not. Neighbour clouds keep
    only the unseen points: the rest would land where the frame's own points already do, and
    splatting them into every view was most of the re-rendering time.
    """
    H, W = int(camera.height), int(camera.width)
    check = np.asarray(depth, np.float32)
    if check.shape != (H, W):
        raise ConfigError(f"already_seen: depth {check.shape} does not match the camera ({H}, {W})")
    model, cam, d = _camera_args(camera)
    n = len(cloud)
    q0 = np.empty(n, np.int32)
    pt = np.empty((n, 4), np.float32)
    R, t = _relative(None)
    _project(cloud.points.reshape(-1), cloud.far, R, t, model, cam, d, W, H, q0, pt.reshape(-1))
    ok = q0 >= 0
    q = np.where(ok, q0, 0)
    j0, i0 = q // (W + 2) - 1, q % (W + 2) - 1  # the padded grid's top-left pixel of the footprint
    i = np.clip(i0 + (pt[:, 0] >= 0.5), 0, W - 1)
    j = np.clip(j0 + (pt[:, 1] >= 0.5), 0, H - 1)
    zt = check[j, i]
    return ok & (zt > 0) & (np.abs(pt[:, 3] - zt) <= tol * zt)


def forward_warp(
    cloud: PointCloud,
    T_tgt_src: SE3 | None,
    camera: Camera,
    *,
    secondary: PointCloud | None = None,
    fill_radius: int = 8,
    bg_ratio: float = 0.8,
    tol: float = 0.03,
    crack: bool = True,
    sharp: float = 1.0,
    source: tuple[np.ndarray, np.ndarray] | PaddedSource | None = None,
    source_camera: Camera | None = None,
    grid: tuple[int, int] | None = None,
) -> View:
    """Re-render ``cloud`` from the target camera; holes filled up to ``fill_radius`` pixels.

    cloud / secondary: source-camera-frame clouds; ``secondary`` (e.g. fused
    neighbour frames) only fills pixels the primary cloud leaves empty.
    T_tgt_src maps source camera coordinates to target camera coordinates.
    source, source_camera: the source frame's image and depth (camera z) as
    that camera sees them; when given, the primary cloud's pixels take their
    colour from it (:func:`resample_source`) instead of the splat's average.
    grid: (Hs, Ws) of a one-point-per-pixel primary cloud (:func:`splat`): its continuous surfaces
    also fill the pixels its points leave empty (counted as warped, not as holes).
    """
    rgb, z, r, known, labels = splat(cloud, T_tgt_src, camera, tol=tol, crack=crack, sharp=sharp, grid=grid)
    if source is not None:
        resample_source(rgb, r, known, T_tgt_src, camera, source, source_camera or camera)
    if secondary is not None and len(secondary):
        rgb2, z2, r2, known2, labels2 = splat(secondary, T_tgt_src, camera, tol=tol, crack=crack, sharp=sharp)
        take = ~known & known2
        rgb[take], z[take], r[take] = rgb2[take], z2[take], r2[take]
        if labels is not None and labels2 is not None:
            labels[take] = labels2[take]
        known |= take
    hole = ~known
    if fill_radius > 0 and hole.any():
        _fill(
            rgb,
            z,
            r,
            known,
            int(fill_radius),
            float(bg_ratio),
            float(0.5 * FAR_M),
            _row_background(r, known, int(fill_radius)),
        )
    unfilled = ~known
    rgb[unfilled] = 0.0
    z[unfilled] = 0.0
    z[z >= 0.5 * FAR_M] = 0.0
    image = np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
    if labels is not None:
        labels[unfilled] = 0
    return View(image, z, hole, unfilled, labels)


def warp_reference_torch(cloud: PointCloud, T_tgt_src: SE3 | None, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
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
    idx = uv[:, 1].clamp(0, H - 1).long() * W + uv[:, 0].clamp(0, W - 1).long()
    key = torch.where(ok, rng, torch.full_like(rng, float("inf")))
    zbuf = torch.full((W * H,), float("inf"), dtype=key.dtype).scatter_reduce(0, idx, key, "amin")
    win = ok & (key == zbuf[idx])
    img = torch.zeros((W * H, 3), dtype=torch.uint8)
    img[idx[win]] = torch.from_numpy(cloud.colors)[win]
    hole = torch.isinf(zbuf)
    return img.reshape(H, W, 3).numpy(), hole.reshape(H, W).numpy()


def warm_up() -> None:
    """Compile (or load from the cache) the kernels on a tiny input."""
    cam = coco_front_camera(16, 9)
    pts = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 2.0]], np.float32)
    c = PointCloud(pts, np.zeros((2, 3), np.uint8), np.zeros(2, bool))
    forward_warp(c, None, cam, secondary=c)
    forward_warp(c, None, PinholeCamera(16, 9, 10.0, 10.0, 8.0, 4.5))
    g = PointCloud(
        np.array([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.0], [-0.1, 0.1, 1.0], [0.1, 0.1, 1.0]], np.float32),
        np.zeros((4, 3), np.uint8),
        np.zeros(4, bool),
    )
    forward_warp(g, None, cam, grid=(2, 2))  # the mesh kernel
