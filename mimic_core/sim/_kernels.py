"""Optional numba kernels for the solid-primitive loops of the renderer.

Each kernel walks, for every candidate solid, the contiguous slice(s) of
azimuth-sorted rays that can hit it, and keeps the nearest hit in ``tt`` /
``gid`` (in place). Without numba the renderer uses its numpy path (the same
maths, slower). Compiled once and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

try:  # pragma: no cover - exercised when numba is installed
    import numba

    _njit = numba.njit(cache=True, nogil=True, fastmath=False)
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def _njit(f):
        return f


@_njit
def boxes_kernel(boxes, ids, ra, rb, rw, ox, oy, oz, dx, dy, dz, tt, gid, id_offset):
    for n in range(ids.shape[0]):
        k = ids[n]
        x0, y0, z0, x1, y1, z1 = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3], boxes[k, 4], boxes[k, 5]
        for part in range(2):
            a = ra[n] if part == 0 else 0
            b = rb[n] if part == 0 else rw[n]
            for i in range(a, b):
                ix, iy, iz = 1.0 / dx[i], 1.0 / dy[i], 1.0 / dz[i]
                ta, tb = (x0 - ox) * ix, (x1 - ox) * ix
                tn, tf = min(ta, tb), max(ta, tb)
                ta, tb = (y0 - oy) * iy, (y1 - oy) * iy
                tn, tf = max(tn, min(ta, tb)), min(tf, max(ta, tb))
                ta, tb = (z0 - oz) * iz, (z1 - oz) * iz
                tn, tf = max(tn, min(ta, tb)), min(tf, max(ta, tb))
                if tn <= tf and tn > 1e-3 and tn < tt[i]:
                    tt[i] = tn
                    gid[i] = k + id_offset


@_njit
def cyls_kernel(cyls, ids, ra, rb, rw, ox, oy, oz, dx, dy, dz, tt, gid, id_offset):
    for n in range(ids.shape[0]):
        k = ids[n]
        qx, qy = ox - cyls[k, 0], oy - cyls[k, 1]
        r, z0, z1 = cyls[k, 2], cyls[k, 3], cyls[k, 4]
        cq = qx * qx + qy * qy - r * r
        for part in range(2):
            a = ra[n] if part == 0 else 0
            b = rb[n] if part == 0 else rw[n]
            for i in range(a, b):
                ddx, ddy = dx[i], dy[i]
                aa = ddx * ddx + ddy * ddy
                bq = qx * ddx + qy * ddy
                disc = bq * bq - aa * cq
                if disc <= 0.0 or aa < 1e-12:
                    continue
                sq = math.sqrt(disc)
                t1 = (-bq - sq) / aa
                z = oz + t1 * dz[i]
                if not (t1 > 1e-3 and z >= z0 and z <= z1):
                    t1 = (-bq + sq) / aa
                    z = oz + t1 * dz[i]
                    if not (t1 > 1e-3 and z >= z0 and z <= z1):
                        continue
                if t1 < tt[i]:
                    tt[i] = t1
                    gid[i] = k + id_offset


@_njit
def spheres_kernel(sph, ids, ra, rb, rw, ox, oy, oz, dx, dy, dz, tt, gid, id_offset):
    for n in range(ids.shape[0]):
        k = ids[n]
        qx, qy, qz, r = ox - sph[k, 0], oy - sph[k, 1], oz - sph[k, 2], sph[k, 3]
        cq = qx * qx + qy * qy + qz * qz - r * r
        for part in range(2):
            a = ra[n] if part == 0 else 0
            b = rb[n] if part == 0 else rw[n]
            for i in range(a, b):
                bq = qx * dx[i] + qy * dy[i] + qz * dz[i]
                disc = bq * bq - cq
                if disc <= 0.0:
                    continue
                t1 = -bq - math.sqrt(disc)
                if t1 > 1e-3 and t1 < tt[i]:
                    tt[i] = t1
                    gid[i] = k + id_offset
