"""The scene renderer's maths in plain numpy: the reference its numba kernels are checked and timed against.

:func:`reference_render_images` renders what ``SceneRenderer.render_images`` renders, with
the per-pixel work (ground, solids, shading, vignette, grain, gamma) written as
whole-array numpy operations instead of the kernels of
``mimic_core.sim._kernels``; the per-camera rays, the candidate solids and the
lighting tables are the renderer's own. On the ground and the sky both do the
same float32 operations in the same order, so depth and classes agree to the
last bit and colour to within one level (libm's exp); solids differ at the few
pixels where the float32 hit tests here round differently from the kernels'
float64 ones (silhouettes, coplanar faces). Both are deterministic.

Used by ``tests/sim/test_render.py`` (agreement) and ``benchmarks/bench_sim.py``
(the speed-up of the kernels).
"""

from __future__ import annotations

import math

import numpy as np

from mimic_core.semantics import CocoClass
from mimic_core.sim.scene import (
    G_CURB,
    GROUND_ALBEDO,
    GROUND_CLASS,
    GROUND_RAISED,
    M_CAR_GLASS,
    M_FACADE,
    M_LAMP,
    MATERIAL_CLASS,
    RAISED_H,
    RASTER_RES,
)
from mimic_core.sim.scene_render import (
    _CLOUD_FLAT,
    _G_COARSE,
    _G_FINE,
    _G_INV_SLAB,
    _G_SLAB,
    _GAMMA,
    _LAMP_EMIT,
    _LIGHT,
    _MAT_TEX,
    _NOISE_FLAT,
    _NOISE_N,
    _WINDOW_LEVEL,
    _WINDOW_TINTS,
    _box_candidates,
    _cylinder_candidates,
    _frame_solids,
    _pose_Rt,
    _sphere_candidates,
    _Static,
    _static,
)

_BOX_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], np.float32)
_GROUND_ALBEDO_T = np.ascontiguousarray(GROUND_ALBEDO.T)


def reference_render_images(renderer, scene, pose, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb (H, W, 3) uint8, depth (H, W) float32 m, semantic (H, W) uint8) as ``renderer`` renders them."""
    R, t = _pose_Rt(pose, scene)
    o, dx, dy, dz, az, out_idx, zcam, vign, valid = _frame_rays(renderer, R, t)
    st = _static(scene)
    dyn = scene.dynamic_primitives(int(t_ns))
    P = renderer.W * renderer.H
    shift = int((int(t_ns) // 1000) % P)
    tt, code, gid, fnorm = _trace(scene, st, o, dx, dy, dz, az, dyn)
    col, cls = _shade(scene, st, o, dx, dy, dz, tt, code, gid, fnorm, R, dyn)
    L = _LIGHT[scene.lighting]
    col *= vign * L[7]
    col += renderer.grain[shift : shift + P]
    np.clip(col, 0.0, 1.0, out=col)
    idx = (col * 4095.0).astype(np.int32)
    planes = np.empty((3, P), np.uint8)
    for c in range(3):
        planes[c, out_idx] = np.take(_GAMMA, idx[c])
    rgb = np.ascontiguousarray(planes.reshape(3, renderer.H, renderer.W).transpose(1, 2, 0))
    depth = np.empty(P, np.float32)
    dval = np.where(np.isfinite(tt), tt * zcam, 0.0).astype(np.float32)
    cls = np.where(valid, cls, 0).astype(np.uint8)
    dval[~valid] = 0.0
    depth[out_idx] = dval
    sem = np.empty(P, np.uint8)
    sem[out_idx] = cls
    return rgb, depth.reshape(renderer.H, renderer.W), sem.reshape(renderer.H, renderer.W)


def _frame_rays(renderer, R: np.ndarray, t: np.ndarray):
    """The renderer's rays of one frame; the yaw-only rotation in numpy instead of its kernel."""
    if abs(R[2, 2] - 1.0) < 1e-9:  # yaw only: azimuth order is preserved
        o = R @ renderer.t_ec + t
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        de = renderer.d_ego
        dx = (c * de[:, 0] - s * de[:, 1]).astype(np.float32)
        dy = (s * de[:, 0] + c * de[:, 1]).astype(np.float32)
        dz = de[:, 2].astype(np.float32)
        az = renderer.az_ego + yaw
        return o, dx, dy, dz, az, renderer.order, renderer.zcam, renderer.vignette, renderer.valid_sorted
    return renderer._frame_rays(R, t)  # the general rotation is numpy in the renderer too


# -- textures -----------------------------------------------------------------------


def _cloud(u, v):
    """Cloud cover at sky-plane coordinates (bilinear: clouds are magnified)."""
    u, v = u * 24.0, v * 24.0
    fu, fv = np.floor(u), np.floor(v)
    wu, wv = u - fu, v - fv
    i0 = fu.astype(np.int32) & (_NOISE_N - 1)
    j0 = fv.astype(np.int32) & (_NOISE_N - 1)
    i1, j1 = (i0 + 1) & (_NOISE_N - 1), (j0 + 1) & (_NOISE_N - 1)
    c = _CLOUD_FLAT
    a = c[j0 * _NOISE_N + i0] * (1 - wu) + c[j0 * _NOISE_N + i1] * wu
    b = c[j1 * _NOISE_N + i0] * (1 - wu) + c[j1 * _NOISE_N + i1] * wu
    return a * (1 - wv) + b * wv


def _tex(x, y, scale):
    """Sample the noise texture at world coordinates with ``scale`` cells per metre."""
    i = (x * scale).astype(np.int32) & (_NOISE_N - 1)
    j = (y * scale).astype(np.int32) & (_NOISE_N - 1)
    return _NOISE_FLAT[j * _NOISE_N + i]


def _hash01(a, b):
    """Cheap deterministic per-cell value in [0, 1) from integer arrays."""
    h = (a.astype(np.int64) * 73856093) ^ (b.astype(np.int64) * 19349663)
    return ((h >> 4) & 1023).astype(np.float32) * (1.0 / 1024.0)


def _window_emission(wu, wz, rz, g, exposure: float) -> np.ndarray:
    """(3, n) float32 radiance of lit window pixels: window cells (wu, wz) of solid ``g``, rz the height in the cell.

    Tone-mapped: the radiance is divided by the exposure so a lit window ends
    up around 0.5-0.8 of full scale (it reads as a warm lit room, not as a
    blown-out white patch), with a colour and a level per window and a little
    more light towards the top of the pane (the ceiling lamp).
    """
    h = _hash01(np.floor(wz) + g * 17, np.floor(wu))
    kf = h * np.float32(len(_WINDOW_TINTS))
    ki = kf.astype(np.int32)
    level = np.float32(_WINDOW_LEVEL[0]) + np.float32(_WINDOW_LEVEL[1]) * (kf - ki.astype(np.float32))
    grad = 0.8 + 0.3 * ((rz - 0.28) * (1.0 / 0.54))
    k = level * grad * np.float32(1.0 / exposure)
    return _WINDOW_TINTS[ki].T * k


# -- tracing ----------------------------------------------------------------------


def _lookup(st: _Static, x, y):
    i = ((np.clip(x, st.x0, st.xmax) - st.x0) * (1.0 / RASTER_RES)).astype(np.int32)
    j = ((np.clip(y, st.y0, st.ymax) - st.y0) * (1.0 / RASTER_RES)).astype(np.int32)
    return st.raster_flat[j * st.nx + i]


_F32 = np.float32
_INF = np.float32(np.inf)


def _axis_span(lo, hi, o, inv, d):
    """(t_in, t_out) float32 between which o + t d lies in [lo, hi] along one axis (per ray)."""
    ta, tb = (lo - o) * inv, (hi - o) * inv
    inside = (lo <= o) & (o <= hi)
    zero = d == 0
    t_in = np.where(zero, np.where(inside, -_INF, _INF), np.minimum(ta, tb))
    t_out = np.where(zero, np.where(inside, _INF, -_INF), np.maximum(ta, tb))
    return t_in, t_out


def _next_line(o, inv, d, k, base, step):
    """The ray parameter float32 at which o + t d crosses the next grid line base + m * step beyond cell k."""
    m = np.where(d > 0, k + 1, k)
    return np.where(d == 0, _INF, (base + m.astype(np.float32) * step - o) * inv)


def _cell_walk(st: _Static, ox, oy, dx, dy, idx, idy, ts, te, ci0, ci1, cj0, cj1, entry_x):
    """The first raised raster cell of one block box along each ray between ts and te: (t, x face).

    t = inf where every cell on the way is at road level. Arrays (n,).
    """
    x0, y0, xmax, ymax = _F32(st.x0), _F32(st.y0), _F32(st.xmax), _F32(st.ymax)
    inv_res, res = _F32(1.0 / RASTER_RES), _F32(RASTER_RES)
    px, py = ox + ts * dx, oy + ts * dy
    i = np.clip(((np.clip(px, x0, xmax) - x0) * inv_res).astype(np.int32).astype(np.int64), ci0, ci1)
    j = np.clip(((np.clip(py, y0, ymax) - y0) * inv_res).astype(np.int32).astype(np.int64), cj0, cj1)
    si = np.where(dx > 0, 1, -1)
    sj = np.where(dy > 0, 1, -1)
    t, ax = ts.copy(), entry_x.copy()
    t_hit, x_hit = np.full(len(ts), _INF), np.zeros(len(ts), bool)
    act = np.arange(len(ts))
    while act.size:
        up = GROUND_RAISED[st.raster_flat[j[act] * st.nx + i[act]]] != 0
        h = act[up]
        t_hit[h], x_hit[h] = t[h], ax[h]
        a = act[~up]
        tnx = _next_line(ox, idx[a], dx[a], i[a], x0, res)
        tny = _next_line(oy, idy[a], dy[a], j[a], y0, res)
        stx = tnx <= tny
        t[a] = np.where(stx, tnx, tny)
        ax[a] = stx
        i[a] += np.where(stx, si[a], 0)
        j[a] += np.where(stx, 0, sj[a])
        out = np.where(stx, (i[a] < ci0[a]) | (i[a] > ci1[a]), (j[a] < cj0[a]) | (j[a] > cj1[a]))
        a = a[~out & ~(t[a] > te[a])]
        t[a] = np.maximum(t[a], ts[a])
        act = a
    return t_hit, x_hit


def _face_hit(st: _Static, ox, oy, dx, dy, t1, t0):
    """Where each ray, below the raised plane between t1 and t0, first enters raised ground: (t, x face).

    Steps from block cell to block cell and walks the raster cells inside the block boxes (the
    kernels' ``_face_hit``, ray by ray in lockstep). t = inf where a ray reaches t0 on road-level cells.
    """
    n = len(dx)
    box_ox, box_oy = _F32(st.ox), _F32(st.oy)
    pitch_x, pitch_y, bw, bh = _F32(st.pitch_x), _F32(st.pitch_y), _F32(st.bw), _F32(st.bh)
    x0, y0, inv_res, half = _F32(st.x0), _F32(st.y0), _F32(1.0 / RASTER_RES), _F32(0.5)
    idx, idy = _F32(1.0) / dx, _F32(1.0) / dy
    bi = np.floor((ox + t1 * dx - box_ox) / pitch_x).astype(np.int64)
    bj = np.floor((oy + t1 * dy - box_oy) / pitch_y).astype(np.int64)
    t = t1.copy()
    t_hit, x_hit = np.full(n, _INF), np.zeros(n, bool)
    act = np.arange(n)
    for _ in range(64):
        if not act.size:
            break
        a = act
        bx0, by0 = box_ox + bi[a].astype(np.float32) * pitch_x, box_oy + bj[a].astype(np.float32) * pitch_y
        bx1, by1 = bx0 + bw, by0 + bh
        txi, txo = _axis_span(bx0, bx1, ox, idx[a], dx[a])
        tyi, tyo = _axis_span(by0, by1, oy, idy[a], dy[a])
        ts = np.maximum(np.maximum(txi, tyi), t[a])
        te = np.minimum(np.minimum(txo, tyo), t0[a])
        w = (bi[a] >= 0) & (bi[a] < st.nb) & (bj[a] >= 0) & (bj[a] < st.nb) & (ts <= te)
        found = np.zeros(a.size, bool)
        if w.any():
            ci0 = np.maximum(np.floor((bx0[w] - x0) * inv_res + half).astype(np.int64), 0)
            ci1 = np.minimum(np.floor((bx1[w] - x0) * inv_res + half).astype(np.int64) - 1, st.nx - 1)
            cj0 = np.maximum(np.floor((by0[w] - y0) * inv_res + half).astype(np.int64), 0)
            cj1 = np.minimum(np.floor((by1[w] - y0) * inv_res + half).astype(np.int64) - 1, st.ny - 1)
            aw = a[w]
            th, xf = _cell_walk(
                st, ox, oy, dx[aw], dy[aw], idx[aw], idy[aw], ts[w], te[w], ci0, ci1, cj0, cj1, txi[w] >= tyi[w]
            )
            ok = th <= te[w]
            t_hit[aw[ok]], x_hit[aw[ok]] = th[ok], xf[ok]
            found[np.nonzero(w)[0][ok]] = True
        tcx = _next_line(ox, idx[a], dx[a], bi[a], box_ox, pitch_x)
        tcy = _next_line(oy, idy[a], dy[a], bj[a], box_oy, pitch_y)
        stx = tcx <= tcy
        t[a] = np.where(stx, tcx, tcy)
        bi[a] += np.where(stx, np.where(dx[a] > 0, 1, -1), 0)
        bj[a] += np.where(stx, 0, np.where(dy[a] > 0, 1, -1))
        act = a[~found & ~(t[a] > t0[a])]
    return t_hit, x_hit


def _trace(scene, st: _Static, o, dx, dy, dz, az, dyn):
    P = dx.shape[0]
    ox, oy, oz = (float(v) for v in o)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv_dx, inv_dy, inv_dz = 1.0 / dx, 1.0 / dy, 1.0 / dz
        # ground: raised plane, then road plane, then curb faces in between
        Hr = RAISED_H
        t1 = np.float32(Hr - oz) * inv_dz
        t0 = np.float32(-oz) * inv_dz
        down = dz < -1e-5
        t1 = np.where(down & (t1 > 0), t1, np.float32(np.inf))
        t0 = np.where(down, t0, np.float32(np.inf))
        t1c, t0c = np.minimum(t1, 2000.0), np.minimum(t0, 2000.0)
        c1 = _lookup(st, ox + t1c * dx, oy + t1c * dy)
        c0 = _lookup(st, ox + t0c * dx, oy + t0c * dy)
        r1 = GROUND_RAISED[c1].astype(bool)
        tt = np.where(r1, t1, t0)
        code = np.where(r1, c1, c0)
        gid = np.full(P, -1, np.int32)
        fnorm = None
        face = down & ~r1 & (t1 < t0) & (t0 < 1000.0)
        if face.any():
            fi = np.nonzero(face)[0]
            tf, xface = _face_hit(st, np.float32(ox), np.float32(oy), dx[fi], dy[fi], t1[fi], t0[fi])
            hit = tf <= t0[fi]
            fi, xface = fi[hit], xface[hit]
            tt[fi] = tf[hit]
            code[fi] = G_CURB
            gid[fi] = -2
            fnorm = (
                fi,
                np.where(xface, -np.sign(dx[fi]), 0.0).astype(np.float32),
                np.where(xface, 0.0, -np.sign(dy[fi])).astype(np.float32),
            )
        tt = tt.astype(np.float32)

    _solids(scene, o, dx, dy, dz, (inv_dx, inv_dy, inv_dz), az, dyn, tt, gid)
    tt = np.where(tt > 1500.0, np.float32(np.inf), tt)
    return tt, code, gid, fnorm


def _solids(scene, o, dx, dy, dz, inv, az, dyn, tt, gid) -> None:
    """Nearest hits of the solids, in place in ``tt`` / ``gid``: the renderer's candidates, numpy hit tests.

    inv: the float32 reciprocals of dx, dy, dz. The hit tests run in float32
    here and in float64 in the kernels.
    """
    ox, oy, oz = (float(v) for v in o)
    inv_dx, inv_dy, inv_dz = inv
    boxes = scene.boxes
    cyls, sph = _frame_solids(scene, dyn)
    nb, nc = len(boxes), len(cyls)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cand = _box_candidates(boxes, ox, oy, az)
        if cand is not None:
            keep, i0, i1, j1 = cand
            for n, k in enumerate(keep):
                x0, y0, z0, x1, y1, z1 = (float(v) for v in boxes[k])
                for a, b in ((i0[n], i1[n]), (0, j1[n])):
                    if b <= a:
                        continue
                    sl = slice(a, b)
                    ix, iy, iz = inv_dx[sl], inv_dy[sl], inv_dz[sl]
                    ta, tb = (x0 - ox) * ix, (x1 - ox) * ix
                    tn, tf = np.minimum(ta, tb), np.maximum(ta, tb)
                    ta, tb = (y0 - oy) * iy, (y1 - oy) * iy
                    np.maximum(tn, np.minimum(ta, tb), out=tn)
                    np.minimum(tf, np.maximum(ta, tb), out=tf)
                    ta, tb = (z0 - oz) * iz, (z1 - oz) * iz
                    np.maximum(tn, np.minimum(ta, tb), out=tn)
                    np.minimum(tf, np.maximum(ta, tb), out=tf)
                    zs = tt[sl]
                    hit = (tn <= tf) & (tn > 1e-3) & (tn.astype(np.float32) < zs)  # ties: the first box
                    np.copyto(zs, tn, where=hit)
                    np.copyto(gid[sl], np.int32(k), where=hit)
        cand = _cylinder_candidates(cyls, ox, oy, az)
        if cand is not None:
            keep, i0, i1, j1 = cand
            dxy2 = dx * dx + dy * dy
            inv_a = 1.0 / dxy2
            for n, k in enumerate(keep):
                qx, qy = ox - float(cyls[k, 0]), oy - float(cyls[k, 1])
                r, z0, z1 = (float(v) for v in cyls[k, 2:5])
                cq = qx * qx + qy * qy - r * r
                for a, b in ((i0[n], i1[n]), (0, j1[n])):
                    if b <= a:
                        continue
                    sl = slice(a, b)
                    bq = qx * dx[sl] + qy * dy[sl]
                    disc = bq * bq - dxy2[sl] * cq
                    sq = np.sqrt(np.maximum(disc, 0.0))
                    ia, dzs = inv_a[sl], dz[sl]
                    ta = (-bq - sq) * ia
                    za = oz + ta * dzs
                    ok1 = (disc > 0) & (ta > 1e-3) & (za >= z0) & (za <= z1)
                    tb = (-bq + sq) * ia
                    zb_ = oz + tb * dzs
                    ok2 = (disc > 0) & (tb > 1e-3) & (zb_ >= z0) & (zb_ <= z1)
                    th = np.where(ok1, ta, tb)
                    zs = tt[sl]
                    hit = (ok1 | ok2) & (th < zs)
                    np.copyto(zs, th, where=hit)
                    np.copyto(gid[sl], np.int32(nb + k), where=hit)
        cand = _sphere_candidates(sph, ox, oy, oz, az)
        if cand is not None:
            keep, i0, i1, j1 = cand
            for n, k in enumerate(keep):
                qx, qy, qz = ox - float(sph[k, 0]), oy - float(sph[k, 1]), oz - float(sph[k, 2])
                r = float(sph[k, 3])
                cq = qx * qx + qy * qy + qz * qz - r * r
                for a, b in ((i0[n], i1[n]), (0, j1[n])):
                    if b <= a:
                        continue
                    sl = slice(a, b)
                    bq = qx * dx[sl] + qy * dy[sl] + qz * dz[sl]
                    disc = bq * bq - cq
                    th = -bq - np.sqrt(np.maximum(disc, 0.0))
                    zs = tt[sl]
                    hit = (disc > 0) & (th > 1e-3) & (th < zs)
                    np.copyto(zs, th, where=hit)
                    np.copyto(gid[sl], np.int32(nb + nc + k), where=hit)


# -- shading ----------------------------------------------------------------------


def _shade(scene, st: _Static, o, dx, dy, dz, tt, code, gid, fnorm, R, dyn):
    """Colour (3, P) float32 linear rgb and class (P,) uint8 of every traced ray.

    The spec of ``_kernels.shade_kernel``, which gives each number here a name (the constants of its
    shading section) and each step a function; a change of the look goes in both.
    """
    P = dx.shape[0]
    L = _LIGHT[scene.lighting]
    saz, sel = math.radians(L[0]), math.radians(L[1])
    sun = (math.cos(sel) * math.cos(saz), math.cos(sel) * math.sin(saz), math.sin(sel))
    sun_c, amb = np.array(L[2], np.float32)[:, None], np.array(L[3], np.float32)[:, None]
    hor, zen = np.array(L[4], np.float32)[:, None], np.array(L[5], np.float32)[:, None]
    ox, oy, oz = (float(v) for v in o)
    sky = ~np.isfinite(tt)
    t = np.where(sky, np.float32(0.0), tt)
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz

    # ground albedo and texture (computed everywhere, overwritten for solids)
    albedo = np.take(_GROUND_ALBEDO_T, code, axis=1)
    cls = np.take(GROUND_CLASS, code)
    n1 = _tex(px, py, 4.0) - 0.5
    n2 = _tex(px + 17.3, py + 5.1, 41.0) - 0.5
    fade = np.clip(1.0 - t * (1.0 / 35.0), 0.0, 1.0)
    m = 1.0 + np.take(_G_COARSE, code) * n1 + np.take(_G_FINE, code) * n2 * fade
    inv_slab = np.take(_G_INV_SLAB, code)
    has_slab = inv_slab > 0
    ux, uy = px * inv_slab, py * inv_slab
    jx, jy = np.abs(ux - np.rint(ux)), np.abs(uy - np.rint(uy))
    jd = np.minimum(jx, jy) * np.take(_G_SLAB, code)  # metres to the nearest joint
    jw = 0.01 + 0.004 * t
    joint = np.clip(1.0 - jd / jw, 0.0, 1.0) * np.clip(1.0 - t * (1.0 / 30.0), 0.0, 1.0)
    tone = 0.12 * (_hash01(np.floor(ux), np.floor(uy)) - 0.5)
    m *= np.where(has_slab, (1.0 + tone) * (1.0 - 0.5 * joint), 1.0)
    albedo *= m
    nx_ = np.zeros(P, np.float32)
    ny_ = np.zeros(P, np.float32)
    nz_ = np.ones(P, np.float32)
    if fnorm is not None:
        fi, fnx, fny = fnorm
        nx_[fi], ny_[fi], nz_[fi] = fnx, fny, 0.0
    emit = None
    # solids
    si = np.nonzero(gid >= 0)[0]
    if si.size:
        dc, dcm, dcr, ds, dsm, dsr = dyn
        nb = len(scene.boxes)
        cyl_all = np.concatenate([scene.cyls, dc])
        sph_all = np.concatenate([scene.spheres, ds])
        nc = len(cyl_all)
        mats = np.concatenate([scene.box_mat, scene.cyl_mat, dcm, scene.sph_mat, dsm]).astype(np.int32)
        rgbs = np.concatenate([scene.box_rgb, scene.cyl_rgb, dcr, scene.sph_rgb, dsr]).astype(np.float32).T
        g = gid[si]
        mt = mats[g]
        cls[si] = MATERIAL_CLASS[mt]
        a = np.take(rgbs, g, axis=1)
        spx, spy, spz = px[si], py[si], pz[si]
        n = len(si)
        nx, ny, nz = np.zeros(n, np.float32), np.zeros(n, np.float32), np.zeros(n, np.float32)
        isb = np.nonzero(g < nb)[0]
        if isb.size:
            bb = scene.boxes[g[isb]].astype(np.float32)
            qx, qy, qz = spx[isb], spy[isb], spz[isb]
            dd = np.abs(
                np.stack([qx - bb[:, 0], qx - bb[:, 3], qy - bb[:, 1], qy - bb[:, 4], qz - bb[:, 2], qz - bb[:, 5]])
            )
            k = np.argmin(dd, 0)
            nx[isb], ny[isb], nz[isb] = _BOX_NORMALS[k, 0], _BOX_NORMALS[k, 1], _BOX_NORMALS[k, 2]
        isc = np.nonzero((g >= nb) & (g < nb + nc))[0]
        if isc.size:
            cc = cyl_all[g[isc] - nb].astype(np.float32)
            nx[isc], ny[isc] = (spx[isc] - cc[:, 0]) / cc[:, 2], (spy[isc] - cc[:, 1]) / cc[:, 2]
        iss = np.nonzero(g >= nb + nc)[0]
        if iss.size:
            ss = sph_all[g[iss] - nb - nc].astype(np.float32)
            nx[iss], ny[iss], nz[iss] = (
                (spx[iss] - ss[:, 0]) / ss[:, 3],
                (spy[iss] - ss[:, 1]) / ss[:, 3],
                (spz[iss] - ss[:, 2]) / ss[:, 3],
            )
        # texture: noise by material, windows on facades
        a *= 1.0 + _MAT_TEX[mt] * (_tex(spx + spy * 0.7, spz * 1.3 + spy * 0.3, 9.0) - 0.5) * 2.0
        fac = np.nonzero(mt == M_FACADE)[0]
        semit = None
        if fac.size:
            fnx, fnz = nx[fac], nz[fac]
            fu = np.where(np.abs(fnx) > 0.5, spy[fac], spx[fac])
            fz = spz[fac] - RAISED_H
            top = scene.boxes[g[fac], 5].astype(np.float32) - RAISED_H
            wu, wz = fu * (1.0 / 3.0), fz * (1.0 / 3.2)
            ru, rz = wu - np.floor(wu), wz - np.floor(wz)
            wall = (fz < top - 0.6) & (fnz < 0.5)
            win = (ru > 0.22) & (ru < 0.74) & (rz > 0.28) & (rz < 0.82) & wall
            frame = (ru > 0.19) & (ru < 0.77) & (rz > 0.25) & (rz < 0.85) & ~win & wall
            cornice = (fz > top - 0.35) & (fnz < 0.5)
            af = a[:, fac]
            af = np.where(frame, af * 1.35 + 0.05, af)
            af = np.where(cornice, af * 0.75, af)
            glass = np.array([0.05, 0.06, 0.08], np.float32)[:, None] + 0.08 * hor
            af = np.where(win, glass, af)
            a[:, fac] = af
            if scene.lighting != "day":
                lit = win & (
                    _hash01(np.floor(wu) + g[fac] * 31, np.floor(wz)) < (0.45 if scene.lighting == "night" else 0.25)
                )
                semit = np.zeros((3, n), np.float32)
                li = np.nonzero(lit)[0]
                if li.size:
                    semit[:, fac[li]] = _window_emission(wu[li], wz[li], rz[li], g[fac[li]], L[7])
        if scene.lighting != "day":
            lamp = np.nonzero((mt == M_LAMP) & (nz < -0.5))[0]
            if lamp.size:
                semit = np.zeros((3, n), np.float32) if semit is None else semit
                semit[:, lamp] = _LAMP_EMIT[:, None]
        glassy = np.nonzero(mt == M_CAR_GLASS)[0]
        if glassy.size:
            a[:, glassy] += 0.25 * hor * np.clip(1.0 - nz[glassy], 0, 1)
        albedo[:, si] = a
        nx_[si], ny_[si], nz_[si] = nx, ny, nz
        if semit is not None:
            emit = np.zeros((3, P), np.float32)
            emit[:, si] = semit

    # lighting
    ndl = np.maximum(nx_ * sun[0] + ny_ * sun[1] + nz_ * sun[2], 0.0)
    hemi = 0.62 + 0.38 * nz_
    light = amb * hemi + sun_c * ndl
    if scene.lighting != "day":
        i = np.clip(((px - st.x0) * (1.0 / st.lm_res)).astype(np.int32), 0, st.light_map.shape[1] - 1)
        j = np.clip(((py - st.y0) * (1.0 / st.lm_res)).astype(np.int32), 0, st.light_map.shape[0] - 1)
        lm = np.take(st.light_map.ravel(), j * st.light_map.shape[1] + i) * (0.55 + 0.45 * nz_)
        lamp_c = np.array([1.0, 0.78, 0.5], np.float32)[:, None] * (0.5 if scene.lighting == "dusk" else 1.0)
        # the robot's own headlight
        fwd = R[:, 0]
        cosf = np.maximum(dx * float(fwd[0]) + dy * float(fwd[1]) + dz * float(fwd[2]), 0.0)
        c2 = cosf * cosf
        lam = np.maximum(-(nx_ * dx + ny_ * dy + nz_ * dz), 0.0)
        hl = (1.6 if scene.lighting == "night" else 0.5) * (c2 * c2 * c2) * lam / (t * t + 0.3)
        light += lamp_c * lm + np.array([0.95, 0.95, 1.0], np.float32)[:, None] * hl
    col = albedo * light
    if emit is not None:
        col += emit
    fog = 1.0 - np.exp(-t * (1.0 / L[6]))
    col += (hor - col) * fog
    # sky: gradient, sun glow, clouds
    ki = np.nonzero(sky)[0]
    if ki.size:
        kdx, kdy, kdz = dx[ki], dy[ki], dz[ki]
        el = np.sqrt(np.clip(kdz, 0.0, 1.0))
        skyc = hor + (zen - hor) * el
        sd = np.maximum(kdx * sun[0] + kdy * sun[1] + kdz * sun[2], 0.0)
        s2 = sd * sd
        s8 = (s2 * s2) * (s2 * s2)
        skyc += (sun_c * 0.35) * (s8 * s8 * s8)
        if scene.lighting != "night":
            izz = 1.0 / np.maximum(kdz, 0.03)
            cl = _cloud(kdx * izz + 100.0, kdy * izz + 50.0)
            cloud = np.clip((cl - 0.5) * 4.0, 0.0, 1.0) * np.clip(kdz * 6.0, 0.0, 1.0) * 0.85
            skyc += ((hor * 1.05 + 0.05) - skyc) * cloud
        col[:, ki] = skyc
        cls[ki] = np.uint8(CocoClass.SKY)
    return col, cls
