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
  Its inputs come in the records defined with it (:class:`ShadeRays`,
  :class:`GroundLook`, :class:`Solids`, :class:`Light`, :class:`LightMap`,
  :class:`CameraTables`), which ``scene_render`` fills; its numbers are the
  named constants of the shading section.

Determinism: no ``fastmath`` (IEEE arithmetic in program order), and every
parallel loop writes only its own pixels, so results are bit-identical from
run to run and do not depend on the number of threads. The ground and shading
kernels repeat the reference's float32 arithmetic step by step (the same
operations in the same order on the same types), so the two agree to the last
bit except where a libm function (``exp``) rounds differently.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

_njit = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
# the shading kernel's steps: inlined into it (numba IR), so splitting the maths costs no call per pixel
_inline = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")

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
# The numbers of the look, each a float32 (a global is frozen into the compiled kernel, so these cost
# nothing at run time; the kernels are recompiled when this file changes). The numpy reference
# (tests/sim/reference_render.py, ``_shade``) writes the same values inline.

_f32 = np.float32
MODE_DAY, MODE_DUSK, MODE_NIGHT = 0, 1, 2
"""``Light.mode``: dusk and night light the street lamps, the windows and the headlight; night has no clouds."""

FAR_PLANE = _f32(1500.0)
"""Metres: a ray that hits nothing nearer is sky (so are inf and nan)."""
GAMMA_TOP = _f32(4095.0)
"""The last index of the gamma table (4096 entries over linear [0, 1])."""

# sky
SKY_SUN_GLOW = _f32(0.35)
"""Strength of the glow round the sun (times the sun's colour and cos^24 of the angle to it)."""
CLOUD_MIN_DZ = _f32(0.03)
"""Lowest ray elevation (dz) used to project onto the cloud layer: keeps the horizon finite."""
CLOUD_OFFSET_U, CLOUD_OFFSET_V = _f32(100.0), _f32(50.0)
"""Offset of the cloud layer's coordinates (which part of the tiling cloud texture is overhead)."""
CLOUD_CONTRAST = _f32(4.0)
"""Cloud cover = clip((cloud texture - 0.5) x this, 0, 1): patches of cloud with clear sky between."""
CLOUD_HORIZON_FADE = _f32(6.0)
"""Clouds fade in over the lowest 1/6 of elevation (dz < 1/6): no hard cloud edge at the horizon."""
CLOUD_MAX = _f32(0.85)
"""Most a cloud covers the sky's gradient."""
CLOUD_GAIN, CLOUD_LIFT = _f32(1.05), _f32(0.05)
"""A cloud's colour: horizon colour x gain + lift (a little brighter than the horizon)."""

# ground texture
GROUND_COARSE_SCALE = _f32(4.0)
"""Coarse ground noise: texture cells per metre."""
GROUND_FINE_SCALE = _f32(41.0)
"""Fine ground noise (grain of asphalt, concrete): texture cells per metre."""
GROUND_FINE_DX, GROUND_FINE_DY = _f32(17.3), _f32(5.1)
"""Metres the fine octave's samples are shifted by, so that the two octaves are not aligned."""
GROUND_FINE_FADE = _f32(1.0 / 35.0)
"""1 / metres over which the fine octave fades out with distance (it would only alias there)."""
JOINT_FADE = _f32(1.0 / 30.0)
"""1 / metres over which the slab joints fade out with distance."""
JOINT_W0, JOINT_W1 = _f32(0.01), _f32(0.004)
"""Width of a joint line in metres: W0 + W1 x distance (m), so that far joints still cover about a pixel."""
SLAB_TONE = _f32(0.12)
"""Brightness variation from slab to slab (+- half of this)."""
JOINT_DARK = _f32(0.5)
"""How much darker a joint line is than its slabs (a fraction)."""

# solid texture
SOLID_TEX_SCALE = _f32(9.0)
"""Noise on solids: texture cells per metre."""
SOLID_TEX_XY, SOLID_TEX_Z, SOLID_TEX_ZY = _f32(0.7), _f32(1.3), _f32(0.3)
"""Texture coordinates of a point on a solid: (x + XY y, Z z + ZY y), so that every face gets some variation."""
SOLID_TEX_GAIN = _f32(2.0)
"""(noise - 0.5) x this spans [-1, 1]; times the material's amplitude (``mat_tex``)."""

# facades: a grid of window cells, 3 m wide and one storey (3.2 m) high from the raised ground
WIN_INV_CELL_W = _f32(1.0 / 3.0)
"""1 / width of a window cell along the facade (m)."""
WIN_INV_STOREY = _f32(1.0 / 3.2)
"""1 / storey height (m)."""
WIN_U0, WIN_U1, WIN_Z0, WIN_Z1 = _f32(0.22), _f32(0.74), _f32(0.28), _f32(0.82)
"""The pane inside its cell, as fractions of the cell (across, up)."""
FRAME_U0, FRAME_U1, FRAME_Z0, FRAME_Z1 = _f32(0.19), _f32(0.77), _f32(0.25), _f32(0.85)
"""The window frame (the pane's surround) inside the cell, as fractions."""
WIN_TOP_CLEAR = _f32(0.6)
"""Metres below the roof without windows (the parapet)."""
CORNICE_H = _f32(0.35)
"""Metres of cornice (a darker band) at the top of a facade."""
FRAME_GAIN, FRAME_LIFT = _f32(1.35), _f32(0.05)
"""A frame's albedo: the wall's x gain + lift (lighter than the wall)."""
CORNICE_GAIN = _f32(0.75)
"""A cornice's albedo: the wall's x this."""
GLASS_RGB0, GLASS_RGB1, GLASS_RGB2 = _f32(0.05), _f32(0.06), _f32(0.08)
"""Albedo of an unlit pane (dark, slightly blue) ..."""
GLASS_SKY = _f32(0.08)
"""... plus this x the horizon colour (the sky reflected in it)."""
WIN_LIT_SALT, WIN_TINT_SALT = 31, 17
"""Multipliers of the solid id in the per-window hashes (which windows are lit, their colour and level)."""
WIN_GRAD0, WIN_GRAD1 = _f32(0.8), _f32(0.3)
"""A lit pane's brightness from bottom to top: GRAD0 + GRAD1 x (height in the pane, 0 to 1)."""
WIN_INV_PANE_H = _f32(1.0 / 0.54)
"""1 / the pane's height as a fraction of the cell (WIN_Z1 - WIN_Z0)."""
CAR_GLASS_SKY = _f32(0.25)
"""Car windows add this x the horizon colour x how much they face up (the sky reflected in them)."""

# lighting
HEMI_BASE, HEMI_UP = _f32(0.62), _f32(0.38)
"""Ambient light on a surface with normal z nz: BASE + UP x nz (the sky lights tops more than sides)."""
LAMP_BASE, LAMP_UP = _f32(0.55), _f32(0.45)
"""Street-lamp light on a surface with normal z nz: the light map x (BASE + UP x nz)."""
HEADLIGHT_R, HEADLIGHT_G, HEADLIGHT_B = _f32(0.95), _f32(0.95), _f32(1.0)
"""Colour of the robot's headlight (slightly blue-white)."""
HEADLIGHT_SOFT = _f32(0.3)
"""Square metres added to distance^2 in the headlight's fall-off (no blow-up right in front of it)."""


class ShadeRays(NamedTuple):
    """One frame's rays (sorted by azimuth) and what the tracing kernels found along them, each (P,)."""

    dx: np.ndarray
    """float32 world direction, x (unit rays)."""
    dy: np.ndarray
    dz: np.ndarray
    tt: np.ndarray
    """float32 metres along the ray to the hit (inf, nan or beyond ``FAR_PLANE``: sky)."""
    code: np.ndarray
    """uint8 ground code of a ground hit."""
    gid: np.ndarray
    """int32 what was hit: -1 the ground, -2 a curb face, >= 0 a solid (boxes, then cylinders, then spheres)."""
    fnx: np.ndarray
    """float32 x of a curb face's normal."""
    fny: np.ndarray
    """float32 y of a curb face's normal."""


class GroundLook(NamedTuple):
    """Per ground code, each (N_GROUND,): what a ground hit looks like."""

    albedo: np.ndarray
    """(N_GROUND, 3) float32 linear rgb."""
    cls: np.ndarray
    """uint8 Coco class."""
    coarse: np.ndarray
    """float32 amplitude of the coarse noise."""
    fine: np.ndarray
    """float32 amplitude of the fine noise."""
    slab: np.ndarray
    """float32 slab size (m) of paving joints."""
    inv_slab: np.ndarray
    """float32 1 / slab size (1/m); 0: no joints."""


class Solids(NamedTuple):
    """The solids of one frame as the shading kernel reads them; indexed by ``ShadeRays.gid``."""

    nb: int
    """Boxes are ids [0, nb)."""
    nc: int
    """Cylinders are ids [nb, nb + nc), spheres the ids after them."""
    mats: np.ndarray
    """(n,) int32 material of every solid."""
    rgbs: np.ndarray
    """(n, 3) float32 base colour (linear rgb) of every solid."""
    boxes: np.ndarray
    """(nb, 6) float32 x0, y0, z0, x1, y1, z1 (m)."""
    cyls: np.ndarray
    """(nc, 5) float32 centre x, y, radius, z0, z1 (m)."""
    spheres: np.ndarray
    """(ns, 4) float32 centre x, y, z, radius (m)."""
    mat_class: np.ndarray
    """(M,) uint8 Coco class of every material."""
    mat_tex: np.ndarray
    """(M,) float32 texture amplitude of every material."""
    m_facade: int
    """Material ids with a look of their own (passed, not frozen: the disk cache would miss a change in scene.py)."""
    m_lamp: int
    m_car_glass: int
    base_z: np.float32
    """Height (m) of the raised ground, where facades and their storeys start."""


class Light(NamedTuple):
    """The lighting of one frame (``scene_render._light`` builds it): numbers only, each a float32, rgb linear.

    Numbers only, no arrays: the shading steps get it per pixel, and a tuple holding an array would
    cost numba reference counting there.
    """

    mode: int
    """``MODE_DAY``, ``MODE_DUSK`` or ``MODE_NIGHT``."""
    sun_dir: tuple
    """(3,) unit vector towards the sun, world frame."""
    sun_rgb: tuple
    """(3,) sunlight."""
    ambient_rgb: tuple
    """(3,) skylight (ambient)."""
    sky_horizon: tuple
    """(3,) sky colour at the horizon; also the fog's colour."""
    sky_zenith: tuple
    """(3,) sky colour straight up."""
    fog_inv: np.float32
    """1 / fog distance (1/m): fog = 1 - exp(-t x this)."""
    exposure: np.float32
    """Camera exposure (a gain on linear colour)."""
    inv_exposure: np.float32
    """1 / exposure: lit windows are set after exposure (tone-mapped)."""
    lamp_rgb: tuple
    """(3,) street-lamp colour (times the light map)."""
    headlight: np.float32
    """Strength of the robot's headlight."""
    forward: tuple
    """(3,) the robot's forward unit vector: the headlight's axis."""
    lamp_emit: tuple
    """(3,) radiance of a street-lamp head seen from below."""
    win_p: np.float32
    """Share of windows that are lit (dusk and night)."""
    win_base: np.float32
    """A lit window's level after exposure: base + spread x (a per-window value in [0, 1)); colours: ``win_tints``."""
    win_spread: np.float32


class LightMap(NamedTuple):
    """Street-lamp irradiance on the ground, a raster over the scene (``scene_render._light_map``)."""

    irr: np.ndarray
    """(h * w,) float32, row-major (y rows)."""
    w: int
    h: int
    x0: np.float32
    """World x, y (m) of the raster's corner."""
    y0: np.float32
    inv_res: np.float32
    """1 / cell size (1/m)."""


class CameraTables(NamedTuple):
    """Per sorted ray of one frame: the camera's part of the shading and where the pixel goes."""

    vignette: np.ndarray
    """(P,) float32 gain."""
    grain: np.ndarray
    """(2P,) float32 sensor noise; a frame reads [grain_shift, grain_shift + P)."""
    grain_shift: int
    gamma: np.ndarray
    """(4096,) uint8 sRGB of linear [0, 1]."""
    zcam: np.ndarray
    """(P,) float32 camera-frame z of the unit ray (depth = t x zcam)."""
    valid: np.ndarray
    """(P,) bool: the pixel has a ray (outside a fisheye's circle it does not)."""
    out_idx: np.ndarray
    """(P,) int64 pixel index (row-major) of each sorted ray."""
    sky_class: int
    """Coco class of sky pixels."""


# The steps of the shading kernel, inlined into it by numba (``_inline``), except the two that read an
# array on one path only (``_cloud_cover``, ``_lit_window``): numba does not prune the reference counting
# of such an array in an inlined function (atomic operations per pixel), so those are plain functions,
# which LLVM inlines.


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


@_inline
def _clip01(v):
    return min(max(v, _F0), _F1)


# -- sky --


@_inline
def _sky_channel(hor, zen, sun, el, glow, cover, clouds):
    """One colour channel of the sky: horizon-to-zenith gradient, the sun's glow, then the clouds over them."""
    v = hor + (zen - hor) * el
    v += (sun * SKY_SUN_GLOW) * glow
    if clouds:
        v += ((hor * CLOUD_GAIN + CLOUD_LIFT) - v) * cover
    return v


@_njit
def _cloud_cover(cloud, ddx, ddy, ddz):
    """How much cloud (0 to 0.85) covers the sky along the ray d: the cloud texture on a plane above the camera."""
    izz = _F1 / max(ddz, CLOUD_MIN_DZ)
    cl = _cloud(cloud, ddx * izz + CLOUD_OFFSET_U, ddy * izz + CLOUD_OFFSET_V)
    return _clip01((cl - _F05) * CLOUD_CONTRAST) * _clip01(ddz * CLOUD_HORIZON_FADE) * CLOUD_MAX


@_inline
def _sky(light, clouds, cover, ddx, ddy, ddz):
    """Linear rgb of a ray that hits nothing (direction d), under cloud ``cover`` where ``clouds``."""
    el = np.float32(math.sqrt(_clip01(ddz)))
    s0, s1, s2 = light.sun_dir
    sd = max(ddx * s0 + ddy * s1 + ddz * s2, _F0)
    q2 = sd * sd
    q8 = (q2 * q2) * (q2 * q2)
    glow = (q8 * q8) * q8  # cos^24 of the angle to the sun
    hor, zen, sun = light.sky_horizon, light.sky_zenith, light.sun_rgb
    return (
        _sky_channel(hor[0], zen[0], sun[0], el, glow, cover, clouds),
        _sky_channel(hor[1], zen[1], sun[1], el, glow, cover, clouds),
        _sky_channel(hor[2], zen[2], sun[2], el, glow, cover, clouds),
    )


# -- ground --


@_inline
def _paving(slab, inv_slab, px, py, t):
    """Albedo factor of paving with slabs ``slab`` m wide at (px, py), t m away: a tone per slab, dark joints."""
    ux, uy = px * inv_slab, py * inv_slab
    jx, jy = abs(ux - np.float32(np.rint(ux))), abs(uy - np.float32(np.rint(uy)))
    jd = min(jx, jy) * slab  # metres to the nearest joint
    jw = JOINT_W0 + JOINT_W1 * t
    joint = _clip01(_F1 - jd / jw) * _clip01(_F1 - t * JOINT_FADE)
    tone = SLAB_TONE * (_hash01(math.floor(ux), math.floor(uy)) - _F05)
    return (_F1 + tone) * (_F1 - JOINT_DARK * joint)


@_inline
def _ground_texture(noise, coarse, fine, slab, inv_slab, px, py, t):
    """Albedo factor of the ground at (px, py), t m away: two octaves of noise (amplitudes coarse, fine), then
    paving where the code has slabs (inv_slab > 0: 1 / slab size)."""
    n1 = _tex(noise, px, py, GROUND_COARSE_SCALE) - _F05
    n2 = _tex(noise, px + GROUND_FINE_DX, py + GROUND_FINE_DY, GROUND_FINE_SCALE) - _F05
    fade = _clip01(_F1 - t * GROUND_FINE_FADE)
    m = _F1 + coarse * n1 + fine * n2 * fade
    if inv_slab > _F0:
        m *= _paving(slab, inv_slab, px, py, t)
    return m


# -- solids --


@_inline
def _box_normal(boxes, g, px, py, pz):
    """Outward normal of box ``g`` at a point (px, py, pz) on it: the face nearest the point."""
    best = abs(px - boxes[g, 0])
    kb = 0
    for kk in range(1, 6):  # faces x0, x1, y0, y1, z0, z1
        col_ = boxes[g, (kk >> 1) + 3 * (kk & 1)]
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
    return nx, ny, nz


@_inline
def _solid_normal(boxes, cyls, spheres, nb, nc, g, px, py, pz):
    """Outward unit normal of solid ``g`` (box, vertical cylinder or sphere: ids as in ``Solids``) at a point on it."""
    if g < nb:
        return _box_normal(boxes, g, px, py, pz)
    if g < nb + nc:
        k = g - nb
        return (px - cyls[k, 0]) / cyls[k, 2], (py - cyls[k, 1]) / cyls[k, 2], _F0
    k = g - nb - nc
    return (
        (px - spheres[k, 0]) / spheres[k, 3],
        (py - spheres[k, 1]) / spheres[k, 3],
        (pz - spheres[k, 2]) / spheres[k, 3],
    )


@_inline
def _solid_texture(noise, amp, px, py, pz):
    """Albedo factor of a solid at (px, py, pz): noise of amplitude ``amp`` (the material's)."""
    tx_ = _tex(noise, px + py * SOLID_TEX_XY, pz * SOLID_TEX_Z + py * SOLID_TEX_ZY, SOLID_TEX_SCALE)
    return _F1 + amp * (tx_ - _F05) * SOLID_TEX_GAIN


@_njit
def _lit_window(light, win_tints, g, fwu, fwz, rz):
    """Radiance (rgb, after exposure) of a lit pane: window cell (fwu, fwz) of facade ``g``, rz its height in the cell.

    The reference's ``_window_emission``: a colour of win_tints (K, 3) and a level per window, brighter
    towards the top.
    """
    kf = _hash01(np.float64(fwz) + g * WIN_TINT_SALT, fwu) * np.float32(win_tints.shape[0])
    ki = np.int32(kf)
    level = light.win_base + light.win_spread * (kf - np.float32(ki))
    grad = WIN_GRAD0 + WIN_GRAD1 * ((rz - WIN_Z0) * WIN_INV_PANE_H)
    kk = level * grad * light.inv_exposure
    return win_tints[ki, 0] * kk, win_tints[ki, 1] * kk, win_tints[ki, 2] * kk


@_inline
def _facade(light, g, roof_z, base_z, a0, a1, a2, nx, nz, px, py, pz):
    """Windows, frames and cornice at (px, py, pz) on facade box ``g`` (normal n, roof at roof_z, base at base_z).

    Returns the albedo (rgb) there, from the wall's a, and whether it is a lit pane, with its window
    cell (fwu, fwz) and height in the cell rz (for :func:`_lit_window`). The facade is a grid of
    window cells one storey high from the base; a pane in each cell, a lighter frame round it, no
    windows in the top ``WIN_TOP_CLEAR`` and a darker cornice.
    """
    lit = False
    fu = py if abs(nx) > _F05 else px  # the coordinate along the facade
    fz = pz - base_z
    top = roof_z - base_z
    wu, wz = fu * WIN_INV_CELL_W, fz * WIN_INV_STOREY
    fwu, fwz = np.float32(math.floor(wu)), np.float32(math.floor(wz))
    ru, rz = wu - fwu, wz - fwz
    wall = (fz < top - WIN_TOP_CLEAR) and (nz < _F05)  # a side, not the roof
    win = (ru > WIN_U0) and (ru < WIN_U1) and (rz > WIN_Z0) and (rz < WIN_Z1) and wall
    frame = (ru > FRAME_U0) and (ru < FRAME_U1) and (rz > FRAME_Z0) and (rz < FRAME_Z1) and (not win) and wall
    cornice = (fz > top - CORNICE_H) and (nz < _F05)
    if frame:
        a0, a1, a2 = a0 * FRAME_GAIN + FRAME_LIFT, a1 * FRAME_GAIN + FRAME_LIFT, a2 * FRAME_GAIN + FRAME_LIFT
    if cornice:
        a0, a1, a2 = a0 * CORNICE_GAIN, a1 * CORNICE_GAIN, a2 * CORNICE_GAIN
    if win:
        hor = light.sky_horizon
        a0 = GLASS_RGB0 + GLASS_SKY * hor[0]
        a1 = GLASS_RGB1 + GLASS_SKY * hor[1]
        a2 = GLASS_RGB2 + GLASS_SKY * hor[2]
        lit = light.mode != MODE_DAY and _hash01(np.float64(fwu) + g * WIN_LIT_SALT, fwz) < light.win_p
    return a0, a1, a2, lit, fwu, fwz, rz


@_inline
def _car_glass(light, a0, a1, a2, nz):
    """Albedo (rgb) of a car window with normal z nz: the sky reflected in it, the more the more it faces up."""
    gk = _clip01(_F1 - nz)
    hor = light.sky_horizon
    a0 += CAR_GLASS_SKY * hor[0] * gk
    a1 += CAR_GLASS_SKY * hor[1] * gk
    a2 += CAR_GLASS_SKY * hor[2] * gk
    return a0, a1, a2


# -- light on a surface --


@_inline
def _sun_and_sky(light, nx, ny, nz):
    """Daylight (rgb) on a surface with normal n: the sun (Lambert) and the sky's ambient (more from above)."""
    s0, s1, s2 = light.sun_dir
    ndl = max(nx * s0 + ny * s1 + nz * s2, _F0)
    hemi = HEMI_BASE + HEMI_UP * nz
    amb, sun = light.ambient_rgb, light.sun_rgb
    return amb[0] * hemi + sun[0] * ndl, amb[1] * hemi + sun[1] * ndl, amb[2] * hemi + sun[2] * ndl


@_inline
def _street_lamps(irr, w, h, x0, y0, inv_res, px, py, nz):
    """Street-lamp light at (px, py) on a surface with normal z nz, from the light map (``LightMap``'s fields)."""
    li = min(max(np.int32((px - x0) * inv_res), 0), w - 1)
    lj = min(max(np.int32((py - y0) * inv_res), 0), h - 1)
    return irr[lj * w + li] * (LAMP_BASE + LAMP_UP * nz)


@_inline
def _headlight(light, nx, ny, nz, ddx, ddy, ddz, t):
    """The robot's headlight on a surface (normal n) t m along the ray d: a cos^6 beam, Lambert, 1 / t^2."""
    fw0, fw1, fw2 = light.forward
    cosf = max(ddx * fw0 + ddy * fw1 + ddz * fw2, _F0)
    c2 = cosf * cosf
    lam = max(-(nx * ddx + ny * ddy + nz * ddz), _F0)
    return light.headlight * ((c2 * c2) * c2) * lam / (t * t + HEADLIGHT_SOFT)


@_inline
def _fogged(light, c0, c1, c2, t):
    """Colour (rgb) t m away seen through the fog (towards the horizon colour)."""
    fog = _F1 - np.float32(math.exp(-t * light.fog_inv))
    hor = light.sky_horizon
    c0 += (hor[0] - c0) * fog
    c1 += (hor[1] - c1) * fog
    c2 += (hor[2] - c2) * fog
    return c0, c1, c2


# -- camera --


@_inline
def _gamma_index(c, gain, grain):
    """Index into the gamma table of linear colour c after the gain (vignette x exposure) and grain, clipped."""
    return np.int32(_clip01(c * gain + grain) * GAMMA_TOP)


@_njit
def shade_kernel(
    origin, rays, ground, solids, noise, cloud, light, win_tints, light_map, camera, rgb_out, depth_out, sem_out
):
    """Colour, depth and class of every ray, written into the (flat) output images.

    The spec is the numpy reference renderer, ``tests/sim/reference_render.py`` (``_shade`` and
    ``reference_render_images``): the same maths as whole-array operations, in the same float32
    order; change the two together (``tests/sim/test_render.py`` checks that they agree).

    Per ray: the sky (:func:`_sky`), or the surface hit, ground (:func:`_ground_texture`) or solid
    (normal, texture, facade windows, lamp heads, car glass), lit by the sun and the sky
    (:func:`_sun_and_sky`) and after dark by the street lamps and the headlight, plus its own
    emission, through the fog (:func:`_fogged`); then the camera: vignette, exposure, grain, gamma.

    origin: camera position (3 x float32, m). rays: :class:`ShadeRays`; ground: :class:`GroundLook`;
    solids: :class:`Solids`; noise, cloud: (512 * 512,) float32 textures in [0, 1]; light:
    :class:`Light`; win_tints: (K, 3) float32 colours of lit windows; light_map: :class:`LightMap`;
    camera: :class:`CameraTables`. Writes rgb_out (P*3,) uint8, depth_out (P,) float32 metres (camera
    z, 0: sky or no ray), sem_out (P,) uint8, in image order (``camera.out_idx``: sorted ray -> pixel).
    """
    # the groups' arrays taken out once, here: read through their tuples in the loop, they cost numba
    # reference counting per pixel (twice the time)
    ox, oy, oz = origin
    dx, dy, dz, tt, gid = rays.dx, rays.dy, rays.dz, rays.tt, rays.gid
    code, fnx, fny = rays.code, rays.fnx, rays.fny
    g_albedo, g_class, g_slab, g_inv_slab = ground.albedo, ground.cls, ground.slab, ground.inv_slab
    g_coarse, g_fine = ground.coarse, ground.fine
    nb, nc, mats, rgbs = solids.nb, solids.nc, solids.mats, solids.rgbs
    mat_class, mat_tex, base_z = solids.mat_class, solids.mat_tex, solids.base_z
    boxes, cyls, spheres = solids.boxes, solids.cyls, solids.spheres
    lm_irr, lm_w, lm_h = light_map.irr, light_map.w, light_map.h
    lm_x0, lm_y0, lm_inv = light_map.x0, light_map.y0, light_map.inv_res
    vign, grain, gamma = camera.vignette, camera.grain, camera.gamma
    zcam, valid, out_idx = camera.zcam, camera.valid, camera.out_idx
    after_dark = light.mode != MODE_DAY  # street lamps, lit windows, headlight
    clouds = light.mode != MODE_NIGHT
    for i in range(dx.shape[0]):
        ddx, ddy, ddz = dx[i], dy[i], dz[i]
        ti = tt[i]
        sky = not (ti <= FAR_PLANE)  # inf, nan or beyond the far plane
        if sky:
            cls = camera.sky_class
            cover = _cloud_cover(cloud, ddx, ddy, ddz) if clouds else _F0
            c0, c1, c2 = _sky(light, clouds, cover, ddx, ddy, ddz)
        else:
            t = ti
            px, py, pz = ox + t * ddx, oy + t * ddy, oz + t * ddz
            g = gid[i]
            e0 = e1 = e2 = _F0  # emission
            if g < 0:  # the ground: a plane (normal up) or a curb face
                cd = code[i]
                cls = g_class[cd]
                m = _ground_texture(noise, g_coarse[cd], g_fine[cd], g_slab[cd], g_inv_slab[cd], px, py, t)
                a0, a1, a2 = g_albedo[cd, 0] * m, g_albedo[cd, 1] * m, g_albedo[cd, 2] * m
                if g == -2:
                    nx, ny, nz = fnx[i], fny[i], _F0
                else:
                    nx, ny, nz = _F0, _F0, _F1
            else:
                mt = mats[g]
                cls = mat_class[mt]
                nx, ny, nz = _solid_normal(boxes, cyls, spheres, nb, nc, g, px, py, pz)
                mm = _solid_texture(noise, mat_tex[mt], px, py, pz)
                a0, a1, a2 = rgbs[g, 0] * mm, rgbs[g, 1] * mm, rgbs[g, 2] * mm
                if mt == solids.m_facade:
                    a0, a1, a2, lit, fwu, fwz, rz = _facade(
                        light, g, boxes[g, 5], base_z, a0, a1, a2, nx, nz, px, py, pz
                    )
                    if lit:
                        e0, e1, e2 = _lit_window(light, win_tints, g, fwu, fwz, rz)
                if after_dark and mt == solids.m_lamp and nz < -_F05:  # a lamp head, seen from below
                    e0, e1, e2 = light.lamp_emit
                if mt == solids.m_car_glass:
                    a0, a1, a2 = _car_glass(light, a0, a1, a2, nz)
            l0, l1, l2 = _sun_and_sky(light, nx, ny, nz)
            if after_dark:
                lm = _street_lamps(lm_irr, lm_w, lm_h, lm_x0, lm_y0, lm_inv, px, py, nz)
                hl = _headlight(light, nx, ny, nz, ddx, ddy, ddz, t)
                lamp = light.lamp_rgb
                l0 += lamp[0] * lm + HEADLIGHT_R * hl
                l1 += lamp[1] * lm + HEADLIGHT_G * hl
                l2 += lamp[2] * lm + HEADLIGHT_B * hl
            c0, c1, c2 = _fogged(light, a0 * l0 + e0, a1 * l1 + e1, a2 * l2 + e2, t)
        # the camera
        gain = vign[i] * light.exposure
        gr = grain[camera.grain_shift + i]
        o = out_idx[i]
        rgb_out[3 * o] = gamma[_gamma_index(c0, gain, gr)]
        rgb_out[3 * o + 1] = gamma[_gamma_index(c1, gain, gr)]
        rgb_out[3 * o + 2] = gamma[_gamma_index(c2, gain, gr)]
        if valid[i]:
            depth_out[o] = _F0 if sky else ti * zcam[i]
            sem_out[o] = cls
        else:
            depth_out[o] = _F0
            sem_out[o] = 0
