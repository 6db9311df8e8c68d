"""The numba kernels of the renderer: rays, ground, solids, shading.

Compiled once and cached on disk (``cache=True``). A plain-numpy transcription
of the same maths (``tests/sim/reference_render.py``) is the tests' and the
benchmark's reference; the tests check that both agree.

- :func:`frame_rays_kernel`: the ego ray directions rotated by the frame's yaw.
- :func:`ground_kernel`: per ray, the hit on the two ground planes (raised and
  road level) through the ground raster, and the curb faces between them (a
  walk over the raster cells the ray crosses below the raised plane).
- :func:`boxes_kernel`, :func:`cyls_kernel`, :func:`spheres_kernel`: for every
  candidate solid, the contiguous slice(s) of azimuth-sorted rays that can hit
  it; keeps the nearest hit in ``tt`` / ``gid`` (in place).
- :func:`shade_kernel`: per ray, texture, lighting, fog, sky, vignette, grain
  and gamma, written straight into the output images (RGB, depth, semantics).

Determinism: no ``fastmath`` (IEEE arithmetic in program order), and every
parallel loop writes only its own pixels, so results are bit-identical from
run to run and do not depend on the number of threads. The ground and shading
kernels repeat the reference's float32 arithmetic step by step (the same
operations in the same order on the same types), so the two agree to the last
bit except where a libm function (``exp``) rounds differently.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_njit = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")

_F0, _F1, _F05 = np.float32(0.0), np.float32(1.0), np.float32(0.5)
_INF32 = np.float32(np.inf)
_NOISE_N = 512
_MASK = _NOISE_N - 1


# -- rays of one frame ---------------------------------------------------------------


@_njit
def frame_rays_kernel(de0, de1, de2, c, s, dx, dy, dz):
    """dx, dy, dz (P,) float32 = the ego rays (float64 columns) turned by yaw (c = cos, s = sin)."""
    for i in range(de0.shape[0]):
        dx[i] = np.float32(c * de0[i] - s * de1[i])
        dy[i] = np.float32(s * de0[i] + c * de1[i])
        dz[i] = np.float32(de2[i])


# -- ground ----------------------------------------------------------------------------


@_njit
def _lookup(raster, nx, x0, y0, xmax, ymax, inv_res, x, y):
    xc = min(max(x, x0), xmax)
    yc = min(max(y, y0), ymax)
    i = np.int32((xc - x0) * inv_res)
    j = np.int32((yc - y0) * inv_res)
    return raster[j * nx + i]


@_njit
def _axis_span(lo, hi, o, inv, d):
    """The ray parameters (t_in, t_out) float32 between which o + t d lies in [lo, hi] (one axis)."""
    if d == _F0:
        if lo <= o and o <= hi:
            return -_INF32, _INF32
        return _INF32, -_INF32
    ta, tb = (lo - o) * inv, (hi - o) * inv
    return min(ta, tb), max(ta, tb)


@_njit
def _next_line(o, inv, d, k, base, step):
    """The ray parameter float32 at which o + t d crosses the next grid line base + m * step beyond cell k."""
    if d == _F0:
        return _INF32
    m = k + 1 if d > _F0 else k
    return (base + np.float32(m) * step - o) * inv


@_njit
def _cell_walk(
    oxf,
    oyf,
    ddx,
    ddy,
    idx,
    idy,
    ts,
    te,
    ci0,
    ci1,
    cj0,
    cj1,
    entry_x,
    raster,
    nx,
    x0,
    y0,
    xmax,
    ymax,
    inv_res,
    res,
    raised,
):
    """The first raised raster cell of one block box along a ray, between the ray parameters ts and te.

    ts: where the ray enters the box (entry_x: through an x face) or the start of the search;
    ci0..ci1 x cj0..cj1: the box's raster cells. Returns (t, entered through an x face); t = inf
    where every cell on the way is at road level (a ramp, the road beyond a corner).
    """
    px, py = oxf + ts * ddx, oyf + ts * ddy
    i = min(max(np.int64(np.int32((min(max(px, x0), xmax) - x0) * inv_res)), ci0), ci1)
    j = min(max(np.int64(np.int32((min(max(py, y0), ymax) - y0) * inv_res)), cj0), cj1)
    si = 1 if ddx > _F0 else -1
    sj = 1 if ddy > _F0 else -1
    t, ax = ts, entry_x
    while True:
        if raised[raster[j * nx + i]] != 0:
            return t, ax
        tnx = _next_line(oxf, idx, ddx, i, x0, res)
        tny = _next_line(oyf, idy, ddy, j, y0, res)
        if tnx <= tny:
            t, ax = tnx, True
            i += si
            out = i < ci0 or i > ci1
        else:
            t, ax = tny, False
            j += sj
            out = j < cj0 or j > cj1
        if out or t > te:
            return _INF32, False
        t = max(t, ts)


@_njit
def _face_hit(
    oxf,
    oyf,
    ddx,
    ddy,
    t1,
    t0,
    box_ox,
    box_oy,
    pitch_x,
    pitch_y,
    bw,
    bh,
    nb,
    raster,
    nx,
    ny,
    x0,
    y0,
    xmax,
    ymax,
    inv_res,
    res,
    raised,
):
    """Where a ray below the raised plane (between t1 and t0) first enters raised ground: (t, x face).

    Raised ground only lies inside the block boxes (box_o + k * pitch, size bw x bh, nb x nb of
    them), so the ray steps from block cell to block cell and walks the raster cells only inside
    the boxes; a box can have road-level cells (curb ramps) that the ray crosses before it meets a
    raised cell, whose face is then the hit. t = inf where the ray reaches t0 on road-level cells.
    """
    idx, idy = _F1 / ddx, _F1 / ddy
    bi = math.floor((oxf + t1 * ddx - box_ox) / pitch_x)
    bj = math.floor((oyf + t1 * ddy - box_oy) / pitch_y)
    t = t1
    for _ in range(64):
        bx0, by0 = box_ox + np.float32(bi) * pitch_x, box_oy + np.float32(bj) * pitch_y
        if bi >= 0 and bi < nb and bj >= 0 and bj < nb:
            bx1, by1 = bx0 + bw, by0 + bh
            txi, txo = _axis_span(bx0, bx1, oxf, idx, ddx)
            tyi, tyo = _axis_span(by0, by1, oyf, idy, ddy)
            ts = max(max(txi, tyi), t)
            te = min(min(txo, tyo), t0)
            if ts <= te:
                ci0 = max(np.int64(math.floor((bx0 - x0) * inv_res + _F05)), 0)
                ci1 = min(np.int64(math.floor((bx1 - x0) * inv_res + _F05)) - 1, nx - 1)
                cj0 = max(np.int64(math.floor((by0 - y0) * inv_res + _F05)), 0)
                cj1 = min(np.int64(math.floor((by1 - y0) * inv_res + _F05)) - 1, ny - 1)
                th, ax = _cell_walk(
                    oxf,
                    oyf,
                    ddx,
                    ddy,
                    idx,
                    idy,
                    ts,
                    te,
                    ci0,
                    ci1,
                    cj0,
                    cj1,
                    txi >= tyi,
                    raster,
                    nx,
                    x0,
                    y0,
                    xmax,
                    ymax,
                    inv_res,
                    res,
                    raised,
                )
                if th <= te:
                    return th, ax
        tcx = _next_line(oxf, idx, ddx, bi, box_ox, pitch_x)
        tcy = _next_line(oyf, idy, ddy, bj, box_oy, pitch_y)
        if tcx <= tcy:
            t = tcx
            bi += 1 if ddx > _F0 else -1
        else:
            t = tcy
            bj += 1 if ddy > _F0 else -1
        if t > t0:
            break
    return _INF32, False


@_njit
def ground_kernel(
    oxf,
    oyf,
    h1,
    h0,
    dx,
    dy,
    dz,
    raster,
    nx,
    ny,
    x0,
    y0,
    xmax,
    ymax,
    inv_res,
    res,
    raised,
    box_ox,
    box_oy,
    pitch_x,
    pitch_y,
    bw,
    bh,
    nb,
    curb_code,
    tt,
    code,
    gid,
    fnx,
    fny,
    inv_dx,
    inv_dy,
    inv_dz,
):
    """Ground hits of every ray: tt (float32 t), code (ground code), gid (-1 ground, -2 curb face),
    fnx/fny (curb-face normal), inv_d* (float64 reciprocals for the solid kernels).

    A ray that is not on raised ground where it crosses the raised plane (t1) hits the first
    raised cell it enters below that plane (a curb face: :func:`_face_hit`), else the road (t0).
    All float scalars are float32 (oxf, oyf: camera x, y; h1 = RAISED_H - oz, h0 = -oz; res, inv_res:
    the raster cell size and its inverse; box_*, pitch_*, bw, bh: the block grid), mirroring the
    numpy reference's float32 arithmetic.
    """
    down_lim = np.float32(-1e-5)
    tmax = np.float32(2000.0)
    face_lim = np.float32(1000.0)
    for i in range(dx.shape[0]):
        ddx, ddy, ddz = dx[i], dy[i], dz[i]
        inv_dx[i] = 1.0 / np.float64(ddx)
        inv_dy[i] = 1.0 / np.float64(ddy)
        inv_dz[i] = 1.0 / np.float64(ddz)
        idz = _F1 / ddz
        t1 = h1 * idz
        t0 = h0 * idz
        down = ddz < down_lim
        if not (down and t1 > _F0):
            t1 = _INF32
        if not down:
            t0 = _INF32
        t1c, t0c = min(t1, tmax), min(t0, tmax)
        c1 = _lookup(raster, nx, x0, y0, xmax, ymax, inv_res, oxf + t1c * ddx, oyf + t1c * ddy)
        c0 = _lookup(raster, nx, x0, y0, xmax, ymax, inv_res, oxf + t0c * ddx, oyf + t0c * ddy)
        r1 = raised[c1] != 0
        gid[i] = -1
        fnx[i] = _F0
        fny[i] = _F0
        if r1:
            tt[i], code[i] = t1, c1
        else:
            tt[i], code[i] = t0, c0
            if down and t1 < t0 and t0 < face_lim:
                tf, xface = _face_hit(
                    oxf,
                    oyf,
                    ddx,
                    ddy,
                    t1,
                    t0,
                    box_ox,
                    box_oy,
                    pitch_x,
                    pitch_y,
                    bw,
                    bh,
                    nb,
                    raster,
                    nx,
                    ny,
                    x0,
                    y0,
                    xmax,
                    ymax,
                    inv_res,
                    res,
                    raised,
                )
                if tf <= t0:
                    tt[i] = tf
                    code[i] = curb_code
                    gid[i] = -2
                    if xface:
                        fnx[i] = -np.float32(np.sign(ddx))
                    else:
                        fny[i] = -np.float32(np.sign(ddy))


# -- solids (nearest hit, in place) ------------------------------------------------
# The inner loops run over one contiguous span of rays and are written without
# branches (selects only), so that LLVM vectorises them; each ray still gets
# exactly the scalar IEEE result.


@_njit
def _box_span(ax, bx, ay, by, az_, bz, inv_dx, inv_dy, inv_dz, tt, gid, kid):
    for i in range(tt.shape[0]):
        ix, iy, iz = inv_dx[i], inv_dy[i], inv_dz[i]
        ta, tb = ax * ix, bx * ix
        tn = ta if ta < tb else tb
        tf = tb if ta < tb else ta
        ta, tb = ay * iy, by * iy
        lo = ta if ta < tb else tb
        hi = tb if ta < tb else ta
        tn = lo if lo > tn else tn
        tf = hi if hi < tf else tf
        ta, tb = az_ * iz, bz * iz
        lo = ta if ta < tb else tb
        hi = tb if ta < tb else ta
        tn = lo if lo > tn else tn
        tf = hi if hi < tf else tf
        cur = tt[i]
        # compared as stored (float32): two boxes sharing a face give the same entry distance, and
        # comparing the float64 one against the other's rounded copy let the rounding direction pick
        # the winner pixel by pixel (salt-and-pepper z-fighting); now the first box keeps the tie
        tn32 = np.float32(tn)
        hit = (tn <= tf) & (tn > 1e-3) & (tn32 < cur)
        tt[i] = tn32 if hit else cur
        gid[i] = kid if hit else gid[i]


@_njit
def boxes_kernel(boxes, ids, ra, rb, rw, ox, oy, oz, inv_dx, inv_dy, inv_dz, tt, gid, id_offset):
    """Axis-aligned boxes (slab test); ray spans [ra, rb) and [0, rw) per candidate box."""
    for n in range(ids.shape[0]):
        k = ids[n]
        ax, bx = boxes[k, 0] - ox, boxes[k, 3] - ox
        ay, by = boxes[k, 1] - oy, boxes[k, 4] - oy
        az_, bz = boxes[k, 2] - oz, boxes[k, 5] - oz
        kid = np.int32(k + id_offset)
        a, b = ra[n], rb[n]
        if b > a:
            _box_span(ax, bx, ay, by, az_, bz, inv_dx[a:b], inv_dy[a:b], inv_dz[a:b], tt[a:b], gid[a:b], kid)
        b = rw[n]
        if b > 0:
            _box_span(ax, bx, ay, by, az_, bz, inv_dx[:b], inv_dy[:b], inv_dz[:b], tt[:b], gid[:b], kid)


@_njit
def _cyl_span(qx, qy, cq, z0, z1, oz, dx, dy, dz, tt, gid, kid):
    for i in range(tt.shape[0]):
        ddx, ddy, ddz = dx[i], dy[i], dz[i]
        aa = ddx * ddx + ddy * ddy
        bq = qx * ddx + qy * ddy
        disc = bq * bq - aa * cq
        ok = (disc > 0.0) & (aa >= 1e-12)
        sq = math.sqrt(disc if disc > 0.0 else 0.0)
        t1 = (-bq - sq) / aa
        z = oz + t1 * ddz
        ok1 = (t1 > 1e-3) & (z >= z0) & (z <= z1)
        t2 = (-bq + sq) / aa
        z = oz + t2 * ddz
        ok2 = (t2 > 1e-3) & (z >= z0) & (z <= z1)
        th = t1 if ok1 else t2
        cur = tt[i]
        hit = ok & (ok1 | ok2) & (th < cur)
        tt[i] = np.float32(th) if hit else cur
        gid[i] = kid if hit else gid[i]


@_njit
def cyls_kernel(cyls, ids, ra, rb, rw, ox, oy, oz, dx, dy, dz, tt, gid, id_offset):
    """Vertical cylinders (nearest of the two wall hits within [z0, z1]; no caps)."""
    for n in range(ids.shape[0]):
        k = ids[n]
        qx, qy = ox - cyls[k, 0], oy - cyls[k, 1]
        r, z0, z1 = cyls[k, 2], cyls[k, 3], cyls[k, 4]
        cq = qx * qx + qy * qy - r * r
        kid = np.int32(k + id_offset)
        a, b = ra[n], rb[n]
        if b > a:
            _cyl_span(qx, qy, cq, z0, z1, oz, dx[a:b], dy[a:b], dz[a:b], tt[a:b], gid[a:b], kid)
        b = rw[n]
        if b > 0:
            _cyl_span(qx, qy, cq, z0, z1, oz, dx[:b], dy[:b], dz[:b], tt[:b], gid[:b], kid)


@_njit
def _sph_span(qx, qy, qz, cq, dx, dy, dz, tt, gid, kid):
    for i in range(tt.shape[0]):
        bq = qx * dx[i] + qy * dy[i] + qz * dz[i]
        disc = bq * bq - cq
        t1 = -bq - math.sqrt(disc if disc > 0.0 else 0.0)
        cur = tt[i]
        hit = (disc > 0.0) & (t1 > 1e-3) & (t1 < cur)
        tt[i] = np.float32(t1) if hit else cur
        gid[i] = kid if hit else gid[i]


@_njit
def spheres_kernel(sph, ids, ra, rb, rw, ox, oy, oz, dx, dy, dz, tt, gid, id_offset):
    """Spheres (near hit only: the camera is never inside one)."""
    for n in range(ids.shape[0]):
        k = ids[n]
        qx, qy, qz, r = ox - sph[k, 0], oy - sph[k, 1], oz - sph[k, 2], sph[k, 3]
        cq = qx * qx + qy * qy + qz * qz - r * r
        kid = np.int32(k + id_offset)
        a, b = ra[n], rb[n]
        if b > a:
            _sph_span(qx, qy, qz, cq, dx[a:b], dy[a:b], dz[a:b], tt[a:b], gid[a:b], kid)
        b = rw[n]
        if b > 0:
            _sph_span(qx, qy, qz, cq, dx[:b], dy[:b], dz[:b], tt[:b], gid[:b], kid)


# -- shading -----------------------------------------------------------------------


@_njit
def _tex(noise, x, y, scale):
    i = np.int32(x * scale) & _MASK
    j = np.int32(y * scale) & _MASK
    return noise[j * _NOISE_N + i]


@_njit
def _hash01(a, b):
    h = (np.int64(a) * 73856093) ^ (np.int64(b) * 19349663)
    return np.float32((h >> 4) & 1023) * np.float32(1.0 / 1024.0)


@_njit
def _cloud(cloud, u, v):
    u, v = u * np.float32(24.0), v * np.float32(24.0)
    fu, fv = np.float32(math.floor(u)), np.float32(math.floor(v))
    wu, wv = u - fu, v - fv
    i0 = np.int32(fu) & _MASK
    j0 = np.int32(fv) & _MASK
    i1, j1 = (i0 + 1) & _MASK, (j0 + 1) & _MASK
    a = cloud[j0 * _NOISE_N + i0] * (_F1 - wu) + cloud[j0 * _NOISE_N + i1] * wu
    b = cloud[j1 * _NOISE_N + i0] * (_F1 - wu) + cloud[j1 * _NOISE_N + i1] * wu
    return a * (_F1 - wv) + b * wv


@_njit
def shade_kernel(
    oxf,
    oyf,
    ozf,
    dx,
    dy,
    dz,
    tt,
    code,
    gid,
    fnx,
    fny,
    g_albedo,
    g_class,
    g_coarse,
    g_fine,
    g_slab,
    g_inv_slab,
    nb,
    nc,
    mats,
    rgbs,
    boxes32,
    cyls32,
    sph32,
    mat_class,
    mat_tex,
    noise,
    cloud,
    light,
    mode,
    win_tints,
    win_p,
    win_base,
    win_spread,
    inv_expo,
    light_map,
    lm_w,
    lm_h,
    lm_x0,
    lm_y0,
    lm_inv,
    vign,
    grain,
    shift,
    gamma,
    zcam,
    valid,
    out_idx,
    rgb_out,
    depth_out,
    sem_out,
    m_facade,
    m_lamp,
    m_car_glass,
    sky_class,
    raised_h,
):
    """Colour, depth and class of every ray, written into the (flat) output images.

    light (27,) float32, see ``scene_render._light_vector``: sun direction (3), sun rgb (3), ambient (3),
    sky horizon (3), zenith (3), 1 / fog distance, exposure, street-lamp rgb (3), headlight
    strength, robot forward (3), lamp-head emission (3). mode: 0 day, 1 dusk, 2 night.
    win_tints (K, 3) float32: lit-window colours; win_p: share of lit windows; win_base, win_spread:
    lit-window level after exposure (the reference's ``_window_emission``); inv_expo: 1 / exposure.
    rgb_out (P*3,) uint8, depth_out (P,) float32, sem_out (P,) uint8 in image order
    (``out_idx`` maps sorted ray -> pixel).
    """
    f2, f4, f6 = np.float32(2.0), np.float32(4.0), np.float32(6.0)
    c_fade, c_joint = np.float32(1.0 / 35.0), np.float32(1.0 / 30.0)
    c_jw0, c_jw1 = np.float32(0.01), np.float32(0.004)
    c_tone, c_joint_k = np.float32(0.12), np.float32(0.5)
    c_t4, c_t41, c_t9 = np.float32(4.0), np.float32(41.0), np.float32(9.0)
    o_x, o_y = np.float32(17.3), np.float32(5.1)
    c07, c13, c03 = np.float32(0.7), np.float32(1.3), np.float32(0.3)
    third, w32 = np.float32(1.0 / 3.0), np.float32(1.0 / 3.2)
    rh = np.float32(raised_h)
    f0_22, f0_74, f0_28, f0_82 = np.float32(0.22), np.float32(0.74), np.float32(0.28), np.float32(0.82)
    f0_19, f0_77, f0_25, f0_85 = np.float32(0.19), np.float32(0.77), np.float32(0.25), np.float32(0.85)
    f0_6, f0_35, f1_35, f0_05, f0_75 = (
        np.float32(0.6),
        np.float32(0.35),
        np.float32(1.35),
        np.float32(0.05),
        np.float32(0.75),
    )
    glass0, glass1, glass2 = np.float32(0.05), np.float32(0.06), np.float32(0.08)
    f0_08, f0_8, f1_054 = np.float32(0.08), np.float32(0.8), np.float32(1.0 / 0.54)
    f0_62, f0_38, f0_55, f0_45 = np.float32(0.62), np.float32(0.38), np.float32(0.55), np.float32(0.45)
    f1500, f4095, f0_03, f100, f50 = (
        np.float32(1500.0),
        np.float32(4095.0),
        np.float32(0.03),
        np.float32(100.0),
        np.float32(50.0),
    )
    f1_05, f0_85 = np.float32(1.05), np.float32(0.85)
    s0, s1, s2 = light[0], light[1], light[2]
    fog_inv, expo = light[15], light[16]
    hl_k, fw0, fw1, fw2 = light[20], light[21], light[22], light[23]
    lamp_e0, lamp_e1, lamp_e2 = light[24], light[25], light[26]
    for i in range(dx.shape[0]):
        ddx, ddy, ddz = dx[i], dy[i], dz[i]
        ti = tt[i]
        sky = not (ti <= f1500)  # inf, nan or beyond the far plane
        t = _F0 if sky else ti
        px, py, pz = oxf + t * ddx, oyf + t * ddy, ozf + t * ddz
        g = gid[i]
        e0 = e1 = e2 = _F0
        if sky:
            cls = sky_class
            el = np.float32(math.sqrt(min(max(ddz, _F0), _F1)))
            sd = max(ddx * s0 + ddy * s1 + ddz * s2, _F0)
            q2 = sd * sd
            q8 = (q2 * q2) * (q2 * q2)
            q24 = (q8 * q8) * q8
            cl_k = _F0
            if mode != 2:
                izz = _F1 / max(ddz, f0_03)
                cl = _cloud(cloud, ddx * izz + f100, ddy * izz + f50)
                cl_k = min(max((cl - _F05) * f4, _F0), _F1) * min(max(ddz * f6, _F0), _F1) * f0_85
            col0 = col1 = col2 = _F0
            for c in range(3):
                hor, zen, sunc = light[9 + c], light[12 + c], light[3 + c]
                v = hor + (zen - hor) * el
                v += (sunc * f0_35) * q24
                if mode != 2:
                    v += ((hor * f1_05 + f0_05) - v) * cl_k
                if c == 0:
                    col0 = v
                elif c == 1:
                    col1 = v
                else:
                    col2 = v
        else:
            if g < 0:
                cd = code[i]
                cls = g_class[cd]
                a0, a1, a2 = g_albedo[cd, 0], g_albedo[cd, 1], g_albedo[cd, 2]
                n1 = _tex(noise, px, py, c_t4) - _F05
                n2 = _tex(noise, px + o_x, py + o_y, c_t41) - _F05
                fade = min(max(_F1 - t * c_fade, _F0), _F1)
                m = _F1 + g_coarse[cd] * n1 + g_fine[cd] * n2 * fade
                inv_slab = g_inv_slab[cd]
                if inv_slab > _F0:
                    ux, uy = px * inv_slab, py * inv_slab
                    jx, jy = abs(ux - np.float32(np.rint(ux))), abs(uy - np.float32(np.rint(uy)))
                    jd = min(jx, jy) * g_slab[cd]
                    jw = c_jw0 + c_jw1 * t
                    joint = min(max(_F1 - jd / jw, _F0), _F1) * min(max(_F1 - t * c_joint, _F0), _F1)
                    tone = c_tone * (_hash01(math.floor(ux), math.floor(uy)) - _F05)
                    m *= (_F1 + tone) * (_F1 - c_joint_k * joint)
                a0, a1, a2 = a0 * m, a1 * m, a2 * m
                if g == -2:
                    nx, ny, nz = fnx[i], fny[i], _F0
                else:
                    nx, ny, nz = _F0, _F0, _F1
            else:
                mt = mats[g]
                cls = mat_class[mt]
                a0, a1, a2 = rgbs[g, 0], rgbs[g, 1], rgbs[g, 2]
                if g < nb:
                    best = abs(px - boxes32[g, 0])
                    kb = 0
                    for kk in range(1, 6):
                        col_ = boxes32[g, (kk >> 1) + 3 * (kk & 1)]
                        pv = px if kk < 2 else (py if kk < 4 else pz)
                        dd = abs(pv - col_)
                        if dd < best:
                            best, kb = dd, kk
                    nx = ny = nz = _F0
                    sg = _F1 if (kb & 1) else -_F1
                    if kb < 2:
                        nx = sg
                    elif kb < 4:
                        ny = sg
                    else:
                        nz = sg
                elif g < nb + nc:
                    k = g - nb
                    nx = (px - cyls32[k, 0]) / cyls32[k, 2]
                    ny = (py - cyls32[k, 1]) / cyls32[k, 2]
                    nz = _F0
                else:
                    k = g - nb - nc
                    nx = (px - sph32[k, 0]) / sph32[k, 3]
                    ny = (py - sph32[k, 1]) / sph32[k, 3]
                    nz = (pz - sph32[k, 2]) / sph32[k, 3]
                tx_ = _tex(noise, px + py * c07, pz * c13 + py * c03, c_t9)
                mm = _F1 + mat_tex[mt] * (tx_ - _F05) * f2
                a0, a1, a2 = a0 * mm, a1 * mm, a2 * mm
                if mt == m_facade:
                    fu = py if abs(nx) > _F05 else px
                    fz = pz - rh
                    top = boxes32[g, 5] - rh
                    wu, wz = fu * third, fz * w32
                    fwu, fwz = np.float32(math.floor(wu)), np.float32(math.floor(wz))
                    ru, rz = wu - fwu, wz - fwz
                    wall = (fz < top - f0_6) and (nz < _F05)
                    win = (ru > f0_22) and (ru < f0_74) and (rz > f0_28) and (rz < f0_82) and wall
                    frame = (ru > f0_19) and (ru < f0_77) and (rz > f0_25) and (rz < f0_85) and (not win) and wall
                    cornice = (fz > top - f0_35) and (nz < _F05)
                    if frame:
                        a0, a1, a2 = a0 * f1_35 + f0_05, a1 * f1_35 + f0_05, a2 * f1_35 + f0_05
                    if cornice:
                        a0, a1, a2 = a0 * f0_75, a1 * f0_75, a2 * f0_75
                    if win:
                        a0 = glass0 + f0_08 * light[9]
                        a1 = glass1 + f0_08 * light[10]
                        a2 = glass2 + f0_08 * light[11]
                        if mode != 0 and _hash01(np.float64(fwu) + g * 31, fwz) < win_p:
                            # tone-mapped lit window: a colour and a level per window, brighter at the top
                            kf = _hash01(np.float64(fwz) + g * 17, fwu) * np.float32(win_tints.shape[0])
                            ki = np.int32(kf)
                            level = win_base + win_spread * (kf - np.float32(ki))
                            grad = f0_8 + c03 * ((rz - f0_28) * f1_054)
                            kk = level * grad * inv_expo
                            e0, e1, e2 = win_tints[ki, 0] * kk, win_tints[ki, 1] * kk, win_tints[ki, 2] * kk
                if mode != 0 and mt == m_lamp and nz < -_F05:
                    e0, e1, e2 = lamp_e0, lamp_e1, lamp_e2
                if mt == m_car_glass:
                    gk = min(max(_F1 - nz, _F0), _F1)
                    a0 += np.float32(0.25) * light[9] * gk
                    a1 += np.float32(0.25) * light[10] * gk
                    a2 += np.float32(0.25) * light[11] * gk
            # lighting
            ndl = max(nx * s0 + ny * s1 + nz * s2, _F0)
            hemi = f0_62 + f0_38 * nz
            l0 = light[6] * hemi + light[3] * ndl
            l1 = light[7] * hemi + light[4] * ndl
            l2 = light[8] * hemi + light[5] * ndl
            if mode != 0:
                li = min(max(np.int32((px - lm_x0) * lm_inv), 0), lm_w - 1)
                lj = min(max(np.int32((py - lm_y0) * lm_inv), 0), lm_h - 1)
                lm = light_map[lj * lm_w + li] * (f0_55 + f0_45 * nz)
                cosf = max(ddx * fw0 + ddy * fw1 + ddz * fw2, _F0)
                c2 = cosf * cosf
                lam = max(-(nx * ddx + ny * ddy + nz * ddz), _F0)
                hl = hl_k * ((c2 * c2) * c2) * lam / (t * t + c03)
                l0 += light[17] * lm + np.float32(0.95) * hl
                l1 += light[18] * lm + np.float32(0.95) * hl
                l2 += light[19] * lm + _F1 * hl
            col0, col1, col2 = a0 * l0 + e0, a1 * l1 + e1, a2 * l2 + e2
            fog = _F1 - np.float32(math.exp(-t * fog_inv))
            col0 += (light[9] - col0) * fog
            col1 += (light[10] - col1) * fog
            col2 += (light[11] - col2) * fog
        # camera: vignette and exposure, grain, clip, gamma
        vm = vign[i] * expo
        gr = grain[shift + i]
        o = out_idx[i]
        v = min(max(col0 * vm + gr, _F0), _F1)
        rgb_out[3 * o] = gamma[np.int32(v * f4095)]
        v = min(max(col1 * vm + gr, _F0), _F1)
        rgb_out[3 * o + 1] = gamma[np.int32(v * f4095)]
        v = min(max(col2 * vm + gr, _F0), _F1)
        rgb_out[3 * o + 2] = gamma[np.int32(v * f4095)]
        if valid[i]:
            depth_out[o] = _F0 if sky else ti * zcam[i]
            sem_out[o] = cls
        else:
            depth_out[o] = _F0
            sem_out[o] = 0
