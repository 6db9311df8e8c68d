"""Ray-cast renderer of a :class:`~mimic_core.sim.scene.Scene` through any camera.

:func:`render` gives RGB, metric depth and Coco semantic classes for one pose
and time; :class:`Renderer` is the same with the per-camera work (one ray per
pixel from ``camera.unproject``) done once, for rendering many frames.

How it stays fast in plain numpy: every pixel ray is kept sorted by its
azimuth in the ego frame. All solids are vertical extrusions (axis-aligned
boxes, vertical cylinders) or spheres, so a solid can only be hit by rays whose
azimuth lies in the angular interval its footprint subtends from the camera;
with the rays sorted, those are one contiguous slice, and each solid costs work
in proportion to the image columns it covers. The ground is two planes (road
level and raised level) resolved through a 2-D raster of ground codes, with
the vertical curb faces found exactly where a ray passes from above the road
into a raised block. Textures are procedural, sampled at world coordinates.

Two implementations of the same maths: per-pixel numba kernels
(:mod:`mimic_core.sim._kernels`, the default when numba is installed: ground,
solids, shading and the camera's vignette, grain and gamma, written straight
into the output images) and the numpy path (``USE_NUMBA = False``, or no
numba). On the ground and the sky they do the same float32 operations in the
same order, so depth and classes agree to the last bit and colour to within
one level (libm's exp); solids differ at the few pixels where the numpy
path's float32 hit tests round differently from the kernels' float64 ones
(silhouettes, coplanar faces). Both are deterministic: the same scene, pose
and time give the same bytes.

Outputs (H, W): ``rgb`` uint8 (H, W, 3); ``depth`` float32 metres, the
camera-frame z (OpenCV optical axis) of the hit point, 0 where unknown (sky);
``semantic`` uint8 Coco class ids (:class:`~mimic_core.semantics.CocoClass`).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.geometry import SE2, SE3, CameraMount
from mimic_core.sim import _kernels as K
from mimic_core.sim import scene as S
from mimic_core.semantics import CocoClass

TWO_PI = 2.0 * math.pi
USE_NUMBA = K.HAVE_NUMBA
"""Render with the numba kernels when numba is installed (set False to force the numpy path)."""
_NOISE_N = 512

# per ground code: texture amplitude (coarse, fine), slab size for joints (0: none)
_G_COARSE = np.zeros(S.N_GROUND, np.float32)
_G_FINE = np.zeros(S.N_GROUND, np.float32)
_G_SLAB = np.zeros(S.N_GROUND, np.float32)
for _c, (_a, _f, _s) in {
    S.G_ROAD: (0.35, 0.45, 0.0), S.G_MARK_WHITE: (0.2, 0.2, 0.0), S.G_MARK_YELLOW: (0.3, 0.3, 0.0),
    S.G_GUTTER: (0.3, 0.3, 1.8), S.G_XWALK_STRIPE: (0.25, 0.3, 0.0), S.G_XWALK_GAP: (0.35, 0.45, 0.0),
    S.G_CURB: (0.2, 0.25, 2.0), S.G_SIDEWALK: (0.3, 0.3, 1.5), S.G_GRASS: (0.9, 0.8, 0.0),
    S.G_DRIVEWAY: (0.3, 0.3, 3.0), S.G_RAMP: (0.25, 0.3, 1.5), S.G_TACTILE: (0.2, 0.5, 0.3),
    S.G_PLAZA: (0.25, 0.3, 0.6), S.G_FLOOR: (0.2, 0.2, 0.0),
}.items():
    _G_COARSE[_c], _G_FINE[_c], _G_SLAB[_c] = _a, _f, _s
_G_INV_SLAB = np.where(_G_SLAB > 0, 1.0 / np.maximum(_G_SLAB, 1e-6), 0.0).astype(np.float32)

_MAT_TEX = np.array([0.25, 0.35, 0.9, 0.1, 0.15, 0.3, 0.15, 0.1, 0.3, 0.08, 0.1, 0.1, 0.1, 0.25, 0.25, 0.1],
                    np.float32)
_BOX_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], np.float32)

_LIGHT = {
    #          sun azimuth, elevation (deg), sun rgb, ambient rgb, sky horizon, sky zenith, fog dist, exposure
    "day": (35.0, 48.0, (1.25, 1.18, 1.05), (0.42, 0.48, 0.58), (0.78, 0.84, 0.92), (0.32, 0.52, 0.86), 260.0, 1.0),
    "dusk": (200.0, 7.0, (1.10, 0.62, 0.32), (0.26, 0.24, 0.32), (0.98, 0.58, 0.32), (0.20, 0.24, 0.45), 170.0, 1.35),
    "night": (120.0, 35.0, (0.03, 0.035, 0.05), (0.018, 0.02, 0.03), (0.06, 0.06, 0.09), (0.01, 0.012, 0.03), 70.0, 2.2),
}


def _noise_texture(seed: int = 7) -> np.ndarray:
    """(512, 512) float32 in [0, 1], tileable 1/f noise (fixed seed: part of the look)."""
    rng = np.random.default_rng(seed)
    f = np.fft.fft2(rng.standard_normal((_NOISE_N, _NOISE_N)))
    k = np.fft.fftfreq(_NOISE_N)
    kk = np.sqrt(k[:, None] ** 2 + k[None, :] ** 2)
    kk[0, 0] = 1.0
    n = np.real(np.fft.ifft2(f / kk**1.1))
    n = (n - n.mean()) / (4.0 * n.std()) + 0.5
    return np.clip(n, 0.0, 1.0).astype(np.float32)


_NOISE = _noise_texture()
_NOISE_FLAT = _NOISE.ravel()
_CLOUD_FLAT = np.clip((_noise_texture(11) - 0.5) * 0.9 + 0.5, 0, 1).ravel()
_GROUND_ALBEDO_T = np.ascontiguousarray(S.GROUND_ALBEDO.T)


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


def _gamma_lut() -> np.ndarray:
    x = np.linspace(0.0, 1.0, 4096)
    return np.round(255.0 * np.where(x < 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)).astype(np.uint8)


_GAMMA = _gamma_lut()
_WINDOW_TINTS = np.array([[1.0, 0.66, 0.30], [1.0, 0.74, 0.42], [1.0, 0.84, 0.60], [0.78, 0.86, 1.0]], np.float32)
"""Colours of lit windows at dusk and night (linear rgb): tungsten, warm, neutral, a cool screen or tube."""
_WINDOW_LEVEL = (0.5, 0.32)
"""Brightness of a lit window after exposure: base + spread x (a per-window value in [0, 1))."""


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
_LAMP_EMIT = np.array([6.0, 5.0, 3.6], np.float32)
"""Radiance of a street-lamp head seen from below (dusk and night)."""


class _Static:
    """Per-scene arrays in the layout the tracer wants (cached on the scene)."""

    def __init__(self, scene: S.Scene):
        self.raster_flat = scene.raster.ravel()
        self.nx, self.ny = scene.raster.shape[1], scene.raster.shape[0]
        x0, y0, x1, y1 = scene.bounds
        self.x0, self.y0 = x0, y0
        self.xmax, self.ymax = x0 + self.nx * S.RASTER_RES - 1e-3, y0 + self.ny * S.RASTER_RES - 1e-3
        L = scene.layout
        self.ox, self.oy = L["origin"]
        self.pitch_x, self.pitch_y = L["block_w"] + L["road_w"], L["block_h"] + L["road_w"]
        self.bw, self.bh, self.nb = L["block_w"], L["block_h"], L["n_blocks"]
        self.light_map, self.lm_res = _light_map(scene)
        self.light_map_flat = self.light_map.ravel()
        # solid tables for the shading kernel (the pedestrians are appended per frame)
        self.box32 = np.ascontiguousarray(scene.boxes, np.float32).reshape(-1, 6)
        self.cyl32 = np.ascontiguousarray(scene.cyls, np.float32).reshape(-1, 5)
        self.sph32 = np.ascontiguousarray(scene.spheres, np.float32).reshape(-1, 4)


def _light_map(scene: S.Scene, res: float = 0.5):
    """(ny, nx) float32 street-lamp irradiance on the ground (used at dusk and night)."""
    x0, y0, x1, y1 = scene.bounds
    nx, ny = int((x1 - x0) / res) + 1, int((y1 - y0) / res) + 1
    lm = np.zeros((ny, nx), np.float32)
    if scene.lighting == "day":
        return lm, res
    R = 22.0
    k = int(R / res)
    g = (np.arange(-k, k + 1) * res).astype(np.float32)
    for lx, ly, lz in scene.lights:
        ci, cj = int((lx - x0) / res), int((ly - y0) / res)
        gx, gy = g[None, :] + ((x0 + ci * res) - lx), g[:, None] + ((y0 + cj * res) - ly)
        h = lz - 0.1
        val = h / (gx * gx + gy * gy + h * h) ** 1.5 * 14.0
        j0, i0 = cj - k, ci - k
        sj, si = max(0, -j0), max(0, -i0)
        ej, ei = min(2 * k + 1, ny - j0), min(2 * k + 1, nx - i0)
        if ej > sj and ei > si:
            lm[j0 + sj:j0 + ej, i0 + si:i0 + ei] += val[sj:ej, si:ei]
    return lm, res


def _solid_tables(scene: S.Scene, st: _Static, solids, dyn):
    """(nb, nc, mats (n,) int32, rgbs (n, 3) float32, boxes, cylinders, spheres float32) for the shading kernel."""
    cyls, sph = solids
    dc, dcm, dcr, ds, dsm, dsr = dyn
    mats = np.concatenate([scene.box_mat, scene.cyl_mat, dcm, scene.sph_mat, dsm]).astype(np.int32)
    rgbs = np.ascontiguousarray(np.concatenate([scene.box_rgb, scene.cyl_rgb, dcr, scene.sph_rgb, dsr]), np.float32)
    cyl32 = np.concatenate([st.cyl32, dc.astype(np.float32)]) if len(dc) else st.cyl32
    sph32 = np.concatenate([st.sph32, ds.astype(np.float32)]) if len(ds) else st.sph32
    return len(scene.boxes), len(cyls), mats, rgbs.reshape(-1, 3), st.box32, cyl32, sph32


def _light_vector(lighting: str, R: np.ndarray):
    """The lighting constants of the shading kernel: (light (27,) float32, mode, window tints, lit share)."""
    L = _LIGHT[lighting]
    saz, sel = math.radians(L[0]), math.radians(L[1])
    sun = (math.cos(sel) * math.cos(saz), math.cos(sel) * math.sin(saz), math.sin(sel))
    lamp = np.array([1.0, 0.78, 0.5], np.float32) * (0.5 if lighting == "dusk" else 1.0)
    fwd = R[:, 0]
    v = np.concatenate([np.array(sun, np.float64).astype(np.float32), np.array(L[2], np.float32),
                        np.array(L[3], np.float32), np.array(L[4], np.float32), np.array(L[5], np.float32),
                        np.array([1.0 / L[6], L[7]]).astype(np.float32), lamp,
                        np.array([1.6 if lighting == "night" else 0.5], np.float32),
                        np.array([float(f) for f in fwd]).astype(np.float32), _LAMP_EMIT]).astype(np.float32)
    mode = {"day": 0, "dusk": 1, "night": 2}[lighting]
    return v, mode, _WINDOW_TINTS, np.float32(0.45 if lighting == "night" else 0.25)


def _static(scene: S.Scene) -> _Static:
    st = scene._cache.get("render_static")
    if st is None:
        st = scene._cache["render_static"] = _Static(scene)
    return st


def _pose_Rt(pose, scene: S.Scene) -> tuple[np.ndarray, np.ndarray]:
    """T_world_ego as (R (3,3), t (3,)); an SE2 (or (x, y, yaw)) stands on the scene's ground."""
    if isinstance(pose, (tuple, list, np.ndarray)) and np.shape(pose) == (3,):
        pose = SE2(*[float(v) for v in pose])
    if isinstance(pose, SE2):
        if pose.shape != ():
            raise ConfigError(f"render: expected one pose, got a batch of shape {pose.shape}")
        x, y, yaw = float(pose.x), float(pose.y), float(pose.yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        z = float(scene.ground_height(x, y))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([x, y, z])
    if isinstance(pose, SE3):
        if pose.shape != ():
            raise ConfigError(f"render: expected one pose, got a batch of shape {pose.shape}")
        return np.asarray(pose.rotation, np.float64), np.asarray(pose.translation, np.float64)
    raise ConfigError(f"render: pose must be an SE2, SE3 or (x, y, yaw), got {type(pose).__name__}")


class Renderer:
    """Renders a scene through one camera on one mount; reuse it across frames.

    camera: a :mod:`mimic_core.geometry` camera (``unproject``, ``width``,
    ``height``); mount: :class:`~mimic_core.geometry.CameraMount`.
    """

    def __init__(self, camera, mount: CameraMount | None = None):
        self.camera = camera
        self.mount = mount if mount is not None else CameraMount()
        W, H = int(camera.width), int(camera.height)
        self.W, self.H = W, H
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        rays = np.asarray(camera.unproject(np.stack([u, v], -1).reshape(-1, 2)), np.float64)
        ok = np.all(np.isfinite(rays), axis=1) & (np.linalg.norm(np.nan_to_num(rays), axis=1) > 0.5)
        rays = np.where(ok[:, None], np.nan_to_num(rays), np.array([0.0, 0.0, 1.0]))
        self.valid = ok
        T = self.mount.T_ego_cam
        self.R_ec, self.t_ec = np.asarray(T.rotation), np.asarray(T.translation)
        d_ego = rays @ self.R_ec.T
        az = np.arctan2(d_ego[:, 1], d_ego[:, 0])
        order = np.argsort(az, kind="stable")
        self.order = order.astype(np.int64)
        self.d_ego = d_ego[order]
        self._de = tuple(np.ascontiguousarray(self.d_ego[:, c]) for c in range(3))
        self.az_ego = az[order]
        self.zcam = rays[order, 2].astype(np.float32)
        self.valid_sorted = ok[order]
        r2 = ((u.ravel() - W / 2) ** 2 + (v.ravel() - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
        self.vignette = (1.0 - 0.32 * r2[order] ** 1.3).astype(np.float32)
        rng = np.random.default_rng(1234)
        self.grain = (rng.standard_normal(2 * W * H) * 0.006).astype(np.float32)
        self._local = threading.local()  # per-thread scratch buffers of the numba path

    def _scratch(self) -> dict:
        """Per-ray work arrays, reused from frame to frame (allocating them costs more than filling them)."""
        b = getattr(self._local, "buf", None)
        if b is None:
            P = self.W * self.H
            b = self._local.buf = {
                "dx": np.empty(P, np.float32), "dy": np.empty(P, np.float32), "dz": np.empty(P, np.float32),
                "az": np.empty(P, np.float64), "tt": np.empty(P, np.float32), "code": np.empty(P, np.uint8),
                "gid": np.empty(P, np.int32), "fnx": np.empty(P, np.float32), "fny": np.empty(P, np.float32),
                "inv": np.empty((3, P), np.float64)}
        return b

    # -- rays of one frame ---------------------------------------------------------
    def _frame_rays(self, R: np.ndarray, t: np.ndarray):
        o = R @ self.t_ec + t
        if abs(R[2, 2] - 1.0) < 1e-9:  # yaw only: azimuth order is preserved
            yaw = math.atan2(R[1, 0], R[0, 0])
            c, s = math.cos(yaw), math.sin(yaw)
            if USE_NUMBA:
                b = self._scratch()
                dx, dy, dz, az = b["dx"], b["dy"], b["dz"], b["az"]
                K.frame_rays_kernel(*self._de, c, s, dx, dy, dz)
                np.add(self.az_ego, yaw, out=az)
            else:
                de = self.d_ego
                dx = (c * de[:, 0] - s * de[:, 1]).astype(np.float32)
                dy = (s * de[:, 0] + c * de[:, 1]).astype(np.float32)
                dz = de[:, 2].astype(np.float32)
                az = self.az_ego + yaw
            return o, dx, dy, dz, az, self.order, self.zcam, self.vignette, self.valid_sorted
        d = self.d_ego @ R.T
        az = np.arctan2(d[:, 1], d[:, 0])
        perm = np.argsort(az, kind="stable")
        d = d[perm]
        return (o, d[:, 0].astype(np.float32), d[:, 1].astype(np.float32), d[:, 2].astype(np.float32), az[perm],
                self.order[perm], self.zcam[perm], self.vignette[perm], self.valid_sorted[perm])

    def render(self, scene: S.Scene, pose, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 m, semantic (H, W) uint8) at ``pose``, ``t_ns``.

        pose: T_world_ego as SE3, or SE2 / (x, y, yaw) standing on the ground.
        """
        R, t = _pose_Rt(pose, scene)
        o, dx, dy, dz, az, out_idx, zcam, vign, valid = self._frame_rays(R, t)
        st = _static(scene)
        dyn = scene.dynamic_primitives(int(t_ns))
        P = self.W * self.H
        shift = int((int(t_ns) // 1000) % P)
        if USE_NUMBA:
            return self._render_numba(scene, st, R, o, dx, dy, dz, az, out_idx, zcam, vign, valid, dyn, shift)
        tt, code, gid, fnorm = _trace(scene, st, o, dx, dy, dz, az, dyn)
        col, cls = _shade(scene, st, o, dx, dy, dz, tt, code, gid, fnorm, R, dyn)
        L = _LIGHT[scene.lighting]
        col *= vign * L[7]
        col += self.grain[shift:shift + P]
        np.clip(col, 0.0, 1.0, out=col)
        idx = (col * 4095.0).astype(np.int32)
        planes = np.empty((3, P), np.uint8)
        for c in range(3):
            planes[c, out_idx] = np.take(_GAMMA, idx[c])
        rgb = np.ascontiguousarray(planes.reshape(3, self.H, self.W).transpose(1, 2, 0))
        depth = np.empty(P, np.float32)
        dval = np.where(np.isfinite(tt), tt * zcam, 0.0).astype(np.float32)
        cls = np.where(valid, cls, 0).astype(np.uint8)
        dval[~valid] = 0.0
        depth[out_idx] = dval
        sem = np.empty(P, np.uint8)
        sem[out_idx] = cls
        return rgb, depth.reshape(self.H, self.W), sem.reshape(self.H, self.W)

    def _render_numba(self, scene, st, R, o, dx, dy, dz, az, out_idx, zcam, vign, valid, dyn, shift):
        f32 = np.float32
        ox, oy, oz = (float(v) for v in o)
        b = self._scratch()
        tt, code, gid, fnx, fny, inv = b["tt"], b["code"], b["gid"], b["fnx"], b["fny"], b["inv"]
        K.ground_kernel(f32(ox), f32(oy), f32(S.RAISED_H - oz), f32(-oz), dx, dy, dz, st.raster_flat, st.nx,
                        f32(st.x0), f32(st.y0), f32(st.xmax), f32(st.ymax), f32(1.0 / S.RASTER_RES),
                        S.GROUND_RAISED, f32(st.ox), f32(st.oy), f32(st.pitch_x), f32(st.pitch_y), f32(st.bw),
                        f32(st.bh), S.G_CURB, tt, code, gid, fnx, fny, inv[0], inv[1], inv[2])
        solids = _solids(scene, o, dx, dy, dz, inv, az, dyn, tt, gid)
        nb, nc, mats, rgbs, box32, cyl32, sph32 = _solid_tables(scene, st, solids, dyn)
        light, mode, win_tints, win_p = _light_vector(scene.lighting, R)
        rgb = np.empty((self.H, self.W, 3), np.uint8)
        depth = np.empty((self.H, self.W), np.float32)
        sem = np.empty((self.H, self.W), np.uint8)
        K.shade_kernel(f32(ox), f32(oy), f32(oz), dx, dy, dz, tt, code, gid, fnx, fny,
                       S.GROUND_ALBEDO, S.GROUND_CLASS, _G_COARSE, _G_FINE, _G_SLAB, _G_INV_SLAB,
                       nb, nc, mats, rgbs, box32, cyl32, sph32, S.MATERIAL_CLASS, _MAT_TEX,
                       _NOISE_FLAT, _CLOUD_FLAT, light, mode, win_tints, win_p, f32(_WINDOW_LEVEL[0]),
                       f32(_WINDOW_LEVEL[1]), f32(1.0 / _LIGHT[scene.lighting][7]), st.light_map_flat,
                       st.light_map.shape[1], st.light_map.shape[0], f32(st.x0), f32(st.y0), f32(1.0 / st.lm_res),
                       vign, self.grain, shift, _GAMMA, zcam, valid, out_idx,
                       rgb.reshape(-1), depth.reshape(-1), sem.reshape(-1),
                       S.M_FACADE, S.M_LAMP, S.M_CAR_GLASS, int(CocoClass.SKY), S.RAISED_H)
        return rgb, depth, sem


def render(scene: S.Scene, pose, t_ns: int, camera, mount: CameraMount | None = None):
    """Render ``scene`` from ``pose`` at ``t_ns`` through ``camera`` on ``mount``.

    Returns ``(rgb (H, W, 3) uint8, depth (H, W) float32 metres (camera z, 0 =
    sky), semantic (H, W) uint8 Coco ids)``. pose is T_world_ego: an SE3, or an
    SE2 / ``(x, y, yaw)`` placed on the scene's ground. For many frames build
    a :class:`Renderer` once (this caches one per camera and mount on the scene).
    """
    key = ("renderer", repr(camera), repr(mount))
    r = scene._cache.get(key)
    if r is None:
        if len([k for k in scene._cache if isinstance(k, tuple)]) > 8:
            for k in [k for k in scene._cache if isinstance(k, tuple)]:
                del scene._cache[k]
        r = scene._cache[key] = Renderer(camera, mount)
    return r.render(scene, pose, t_ns)


# -- tracing ----------------------------------------------------------------------

def _lookup(st: _Static, x, y):
    i = ((np.clip(x, st.x0, st.xmax) - st.x0) * (1.0 / S.RASTER_RES)).astype(np.int32)
    j = ((np.clip(y, st.y0, st.ymax) - st.y0) * (1.0 / S.RASTER_RES)).astype(np.int32)
    return st.raster_flat[j * st.nx + i]


def _intervals(az_lo: float, a0: np.ndarray, a1: np.ndarray, az: np.ndarray):
    """Contiguous index ranges of the sorted azimuths ``az`` inside [a0, a1] (mod 2 pi)."""
    k = np.floor((a0 - az_lo) / TWO_PI)
    s0, s1 = a0 - k * TWO_PI, a1 - k * TWO_PI
    i0 = np.searchsorted(az, s0, "left")
    i1 = np.searchsorted(az, s1, "right")
    j1 = np.where(s1 > az_lo + TWO_PI, np.searchsorted(az, s1 - TWO_PI, "right"), 0)
    return i0, i1, j1


def _trace(scene, st: _Static, o, dx, dy, dz, az, dyn):
    P = dx.shape[0]
    ox, oy, oz = (float(v) for v in o)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv_dx, inv_dy, inv_dz = 1.0 / dx, 1.0 / dy, 1.0 / dz
        # ground: raised plane, then road plane, then curb faces in between
        Hr = S.RAISED_H
        t1 = np.float32(Hr - oz) * inv_dz
        t0 = np.float32(-oz) * inv_dz
        down = dz < -1e-5
        t1 = np.where(down & (t1 > 0), t1, np.float32(np.inf))
        t0 = np.where(down, t0, np.float32(np.inf))
        t1c, t0c = np.minimum(t1, 2000.0), np.minimum(t0, 2000.0)
        c1 = _lookup(st, ox + t1c * dx, oy + t1c * dy)
        c0 = _lookup(st, ox + t0c * dx, oy + t0c * dy)
        r1 = S.GROUND_RAISED[c1].astype(bool)
        r0 = S.GROUND_RAISED[c0].astype(bool)
        tt = np.where(r1, t1, t0)
        code = np.where(r1, c1, c0)
        gid = np.full(P, -1, np.int32)
        fnorm = None
        face = down & ~r1 & r0 & (t0 < 1000.0)
        if face.any():
            fi = np.nonzero(face)[0]
            px0, py0 = ox + t0[fi] * dx[fi], oy + t0[fi] * dy[fi]
            bi = np.floor((px0 - st.ox) / st.pitch_x)
            bj = np.floor((py0 - st.oy) / st.pitch_y)
            bx0, by0 = st.ox + bi * st.pitch_x, st.oy + bj * st.pitch_y
            bx1, by1 = bx0 + st.bw, by0 + st.bh
            ta, tb = (bx0 - ox) * inv_dx[fi], (bx1 - ox) * inv_dx[fi]
            tc, td = (by0 - oy) * inv_dy[fi], (by1 - oy) * inv_dy[fi]
            tx, ty = np.minimum(ta, tb), np.minimum(tc, td)
            tf = np.clip(np.maximum(tx, ty), t1[fi], t0[fi])
            tt[fi] = tf
            code[fi] = S.G_CURB
            gid[fi] = -2
            xn = tx >= ty  # entered through an x face
            fnorm = (fi, np.where(xn, -np.sign(dx[fi]), 0.0).astype(np.float32),
                     np.where(xn, 0.0, -np.sign(dy[fi])).astype(np.float32))
        tt = tt.astype(np.float32)

    _solids(scene, o, dx, dy, dz, (inv_dx, inv_dy, inv_dz), az, dyn, tt, gid)
    tt = np.where(tt > 1500.0, np.float32(np.inf), tt)
    return tt, code, gid, fnorm


def _solids(scene, o, dx, dy, dz, inv, az, dyn, tt, gid):
    """Nearest hits of the solids (static plus the pedestrians of ``dyn``), in place in ``tt`` / ``gid``.

    inv: the reciprocals of dx, dy, dz (float64 for the numba kernels, float32 for numpy).
    Returns (cylinders, spheres) including the pedestrians' (the ids in ``gid`` index boxes, then
    these cylinders, then these spheres).
    """
    ox, oy, oz = (float(v) for v in o)
    inv_dx, inv_dy, inv_dz = inv
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dc, dcm, dcr, ds, dsm, dsr = dyn
        boxes, cyls, sph = scene.boxes, np.concatenate([scene.cyls, dc]), np.concatenate([scene.spheres, ds])
        nb, nc = len(boxes), len(cyls)
        az_lo = float(az[0])
        dxy2 = inv_a = None
        # boxes
        if nb:
            cx = np.stack([boxes[:, 0], boxes[:, 3], boxes[:, 3], boxes[:, 0]], 1) - ox
            cy = np.stack([boxes[:, 1], boxes[:, 1], boxes[:, 4], boxes[:, 4]], 1) - oy
            ddx = np.maximum(np.maximum(boxes[:, 0] - ox, ox - boxes[:, 3]), 0.0)
            ddy = np.maximum(np.maximum(boxes[:, 1] - oy, oy - boxes[:, 4]), 0.0)
            dist = np.hypot(ddx, ddy)
            size = np.maximum(boxes[:, 3] - boxes[:, 0], boxes[:, 4] - boxes[:, 1])
            keep = np.nonzero((dist < np.where(size > 3.0, 90.0, 45.0)) & (dist > 0))[0]
            if keep.size:
                ac = np.arctan2(cy[keep].mean(1), cx[keep].mean(1))
                rel = np.angle(np.exp(1j * (np.arctan2(cy[keep], cx[keep]) - ac[:, None])))
                i0, i1, j1 = _intervals(az_lo, ac + rel.min(1) - 1e-4, ac + rel.max(1) + 1e-4, az)
                if USE_NUMBA:
                    K.boxes_kernel(boxes, keep, i0, i1, j1, ox, oy, oz, inv_dx, inv_dy, inv_dz, tt, gid, 0)
                for n, k in enumerate(keep if not USE_NUMBA else ()):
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
                        hit = (tn <= tf) & (tn > 1e-3) & (tn < zs)
                        np.copyto(zs, tn, where=hit)
                        np.copyto(gid[sl], np.int32(k), where=hit)
        # vertical cylinders
        if nc:
            fx, fy = cyls[:, 0] - ox, cyls[:, 1] - oy
            dist = np.hypot(fx, fy)
            keep = np.nonzero((dist < 45.0) & (dist > cyls[:, 2] + 1e-3))[0]
            if keep.size and not USE_NUMBA:
                dxy2 = dx * dx + dy * dy
                inv_a = 1.0 / dxy2
            if keep.size:
                ac = np.arctan2(fy[keep], fx[keep])
                half = np.arcsin(np.minimum(cyls[keep, 2] / dist[keep], 1.0)) + 1e-4
                i0, i1, j1 = _intervals(az_lo, ac - half, ac + half, az)
                if USE_NUMBA:
                    K.cyls_kernel(cyls, keep, i0, i1, j1, ox, oy, oz, dx, dy, dz, tt, gid, nb)
                for n, k in enumerate(keep if not USE_NUMBA else ()):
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
        # spheres
        if len(sph):
            fx, fy, fz = sph[:, 0] - ox, sph[:, 1] - oy, sph[:, 2] - oz
            dist = np.hypot(fx, fy)
            keep = np.nonzero((dist < 45.0) & (np.sqrt(dist**2 + fz**2) > sph[:, 3] + 1e-3))[0]
            if keep.size:
                ac = np.arctan2(fy[keep], fx[keep])
                half = np.where(dist[keep] > sph[keep, 3], np.arcsin(np.minimum(sph[keep, 3] / np.maximum(dist[keep], 1e-9), 1.0)), math.pi) + 1e-4
                i0, i1, j1 = _intervals(az_lo, ac - half, ac + half, az)
                if USE_NUMBA:
                    K.spheres_kernel(sph, keep, i0, i1, j1, ox, oy, oz, dx, dy, dz, tt, gid, nb + nc)
                for n, k in enumerate(keep if not USE_NUMBA else ()):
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
    return cyls, sph


# -- shading ----------------------------------------------------------------------

def _shade(scene, st: _Static, o, dx, dy, dz, tt, code, gid, fnorm, R, dyn):
    """Colour (3, P) float32 linear rgb and class (P,) uint8 of every traced ray."""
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
    cls = np.take(S.GROUND_CLASS, code)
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
        cls[si] = S.MATERIAL_CLASS[mt]
        a = np.take(rgbs, g, axis=1)
        spx, spy, spz = px[si], py[si], pz[si]
        n = len(si)
        nx, ny, nz = np.zeros(n, np.float32), np.zeros(n, np.float32), np.zeros(n, np.float32)
        isb = np.nonzero(g < nb)[0]
        if isb.size:
            bb = scene.boxes[g[isb]].astype(np.float32)
            qx, qy, qz = spx[isb], spy[isb], spz[isb]
            dd = np.abs(np.stack([qx - bb[:, 0], qx - bb[:, 3], qy - bb[:, 1], qy - bb[:, 4], qz - bb[:, 2], qz - bb[:, 5]]))
            k = np.argmin(dd, 0)
            nx[isb], ny[isb], nz[isb] = _BOX_NORMALS[k, 0], _BOX_NORMALS[k, 1], _BOX_NORMALS[k, 2]
        isc = np.nonzero((g >= nb) & (g < nb + nc))[0]
        if isc.size:
            cc = cyl_all[g[isc] - nb].astype(np.float32)
            nx[isc], ny[isc] = (spx[isc] - cc[:, 0]) / cc[:, 2], (spy[isc] - cc[:, 1]) / cc[:, 2]
        iss = np.nonzero(g >= nb + nc)[0]
        if iss.size:
            ss = sph_all[g[iss] - nb - nc].astype(np.float32)
            nx[iss], ny[iss], nz[iss] = ((spx[iss] - ss[:, 0]) / ss[:, 3], (spy[iss] - ss[:, 1]) / ss[:, 3],
                                         (spz[iss] - ss[:, 2]) / ss[:, 3])
        # texture: noise by material, windows on facades
        a *= 1.0 + _MAT_TEX[mt] * (_tex(spx + spy * 0.7, spz * 1.3 + spy * 0.3, 9.0) - 0.5) * 2.0
        fac = np.nonzero(mt == S.M_FACADE)[0]
        semit = None
        if fac.size:
            fnx, fnz = nx[fac], nz[fac]
            fu = np.where(np.abs(fnx) > 0.5, spy[fac], spx[fac])
            fz = spz[fac] - S.RAISED_H
            top = scene.boxes[g[fac], 5].astype(np.float32) - S.RAISED_H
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
                lit = win & (_hash01(np.floor(wu) + g[fac] * 31, np.floor(wz)) < (0.45 if scene.lighting == "night" else 0.25))
                semit = np.zeros((3, n), np.float32)
                li = np.nonzero(lit)[0]
                if li.size:
                    semit[:, fac[li]] = _window_emission(wu[li], wz[li], rz[li], g[fac[li]], L[7])
        if scene.lighting != "day":
            lamp = np.nonzero((mt == S.M_LAMP) & (nz < -0.5))[0]
            if lamp.size:
                semit = np.zeros((3, n), np.float32) if semit is None else semit
                semit[:, lamp] = _LAMP_EMIT[:, None]
        glassy = np.nonzero(mt == S.M_CAR_GLASS)[0]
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
