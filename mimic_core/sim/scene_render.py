"""Ray-cast renderer of a :class:`~mimic_core.sim.scene.Scene` through any camera.

:func:`render_scene_images` gives RGB, metric depth and Coco semantic classes
for one pose and time; :class:`SceneRenderer` is the same with the per-camera
work (one ray per pixel from ``camera.unproject``) done once, for rendering many
frames (:meth:`SceneRenderer.render_images`).

How it stays fast: every pixel ray is kept sorted by its azimuth in the ego
frame. All solids are vertical extrusions (axis-aligned boxes, vertical
cylinders) or spheres, so a solid can only be hit by rays whose azimuth lies
in the angular interval its footprint subtends from the camera; with the rays
sorted, those are one contiguous slice, and each solid costs work in
proportion to the image columns it covers. The ground is two planes (road
level and raised level) resolved through a 2-D raster of ground codes; a ray
that is over road-level ground where it crosses the raised plane walks the
raster cells it passes below that plane (only inside the block boxes, where
raised ground lies) and meets the vertical face of the first raised cell: a
block's outer curb, or a side or back wall of a curb ramp cut into it. Textures are procedural,
sampled at world coordinates.
The per-pixel work (ground, solids, shading and the camera's vignette, grain
and gamma, written straight into the output images) is done by the numba
kernels of :mod:`mimic_core.sim._kernels`; this module prepares their inputs
(rays, candidate solids and their ray slices, lighting constants). The
output is deterministic: the same scene, pose and time give the same bytes.

A plain-numpy transcription of the same maths, slower, is kept outside the
package as the tests' and the benchmark's reference
(``tests/sim/reference_render.py``).

Outputs (H, W): ``rgb`` uint8 (H, W, 3); ``depth`` float32 metres, the
camera-frame z (OpenCV optical axis) of the hit point, 0 where unknown (sky);
``semantic`` uint8 Coco class ids (:class:`~mimic_core.semantics.CocoClass`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.geometry import SE2, SE3, Camera, CameraMount
from mimic_core.semantics import CocoClass
from mimic_core.sim import _kernels
from mimic_core.sim.scene import (
    G_CURB,
    G_DRIVEWAY,
    G_FLOOR,
    G_GRASS,
    G_GUTTER,
    G_MARK_WHITE,
    G_MARK_YELLOW,
    G_PLAZA,
    G_RAMP,
    G_ROAD,
    G_SIDEWALK,
    G_TACTILE,
    G_XWALK_GAP,
    G_XWALK_STRIPE,
    GROUND_ALBEDO,
    GROUND_CLASS,
    GROUND_RAISED,
    M_CAR_GLASS,
    M_FACADE,
    M_LAMP,
    MATERIAL_CLASS,
    N_GROUND,
    RAISED_H,
    RASTER_RES,
    Scene,
)

TWO_PI = 2.0 * math.pi
_NOISE_N = 512

# per ground code: texture amplitude (coarse, fine), slab size for joints (0: none)
_G_COARSE = np.zeros(N_GROUND, np.float32)
_G_FINE = np.zeros(N_GROUND, np.float32)
_G_SLAB = np.zeros(N_GROUND, np.float32)
for _c, (_a, _f, _s) in {
    G_ROAD: (0.35, 0.45, 0.0),
    G_MARK_WHITE: (0.2, 0.2, 0.0),
    G_MARK_YELLOW: (0.3, 0.3, 0.0),
    G_GUTTER: (0.3, 0.3, 1.8),
    G_XWALK_STRIPE: (0.25, 0.3, 0.0),
    G_XWALK_GAP: (0.35, 0.45, 0.0),
    G_CURB: (0.2, 0.25, 2.0),
    G_SIDEWALK: (0.3, 0.3, 1.5),
    G_GRASS: (0.9, 0.8, 0.0),
    G_DRIVEWAY: (0.3, 0.3, 3.0),
    G_RAMP: (0.25, 0.3, 1.5),
    G_TACTILE: (0.2, 0.5, 0.3),
    G_PLAZA: (0.25, 0.3, 0.6),
    G_FLOOR: (0.2, 0.2, 0.0),
}.items():
    _G_COARSE[_c], _G_FINE[_c], _G_SLAB[_c] = _a, _f, _s
_G_INV_SLAB = np.where(_G_SLAB > 0, 1.0 / np.maximum(_G_SLAB, 1e-6), 0.0).astype(np.float32)
_GROUND_LOOK = _kernels.GroundLook(GROUND_ALBEDO, GROUND_CLASS, _G_COARSE, _G_FINE, _G_SLAB, _G_INV_SLAB)

_MAT_TEX = np.array([0.25, 0.35, 0.9, 0.1, 0.15, 0.3, 0.15, 0.1, 0.3, 0.08, 0.1, 0.1, 0.1, 0.25, 0.25, 0.1], np.float32)

_LIGHT = {
    #          sun azimuth, elevation (deg), sun rgb, ambient rgb, sky horizon, sky zenith, fog dist, exposure
    "day": (35.0, 48.0, (1.25, 1.18, 1.05), (0.42, 0.48, 0.58), (0.78, 0.84, 0.92), (0.32, 0.52, 0.86), 260.0, 1.0),
    "dusk": (200.0, 7.0, (1.10, 0.62, 0.32), (0.26, 0.24, 0.32), (0.98, 0.58, 0.32), (0.20, 0.24, 0.45), 170.0, 1.35),
    "night": (
        120.0,
        35.0,
        (0.03, 0.035, 0.05),
        (0.018, 0.02, 0.03),
        (0.06, 0.06, 0.09),
        (0.01, 0.012, 0.03),
        70.0,
        2.2,
    ),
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


_NOISE_FLAT = _noise_texture().ravel()
_CLOUD_FLAT = np.clip((_noise_texture(11) - 0.5) * 0.9 + 0.5, 0, 1).ravel()


def _gamma_lut() -> np.ndarray:
    x = np.linspace(0.0, 1.0, 4096)
    return np.round(255.0 * np.where(x < 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)).astype(np.uint8)


_GAMMA = _gamma_lut()
_WINDOW_TINTS = np.array([[1.0, 0.66, 0.30], [1.0, 0.74, 0.42], [1.0, 0.84, 0.60], [0.78, 0.86, 1.0]], np.float32)
"""Colours of lit windows at dusk and night (linear rgb): tungsten, warm, neutral, a cool screen or tube."""
_WINDOW_LEVEL = (0.5, 0.32)
"""Brightness of a lit window after exposure: base + spread x (a per-window value in [0, 1))."""
_LAMP_EMIT = np.array([6.0, 5.0, 3.6], np.float32)
"""Radiance of a street-lamp head seen from below (dusk and night)."""


class _Static:
    """Per-scene arrays in the layout the tracer wants (cached on the scene)."""

    def __init__(self, scene: Scene):
        self.raster_flat = scene.raster.ravel()
        self.nx, self.ny = scene.raster.shape[1], scene.raster.shape[0]
        x0, y0, x1, y1 = scene.bounds
        self.x0, self.y0 = x0, y0
        self.xmax, self.ymax = x0 + self.nx * RASTER_RES - 1e-3, y0 + self.ny * RASTER_RES - 1e-3
        L = scene.layout
        self.ox, self.oy = L["origin"]
        self.pitch_x, self.pitch_y = L["block_w"] + L["road_w"], L["block_h"] + L["road_w"]
        self.bw, self.bh, self.nb = L["block_w"], L["block_h"], L["n_blocks"]
        self.light_map, self.lm_res = _light_map(scene)
        self.light_map_flat = self.light_map.ravel()
        f32 = np.float32  # the shading kernel's view of it
        self.lamp_map = _kernels.LightMap(
            self.light_map_flat,
            self.light_map.shape[1],
            self.light_map.shape[0],
            f32(x0),
            f32(y0),
            f32(1.0 / self.lm_res),
        )
        # solid tables for the shading kernel (the pedestrians are appended per frame)
        self.box32 = np.ascontiguousarray(scene.boxes, np.float32).reshape(-1, 6)
        self.cyl32 = np.ascontiguousarray(scene.cyls, np.float32).reshape(-1, 5)
        self.sph32 = np.ascontiguousarray(scene.spheres, np.float32).reshape(-1, 4)


def _light_map(scene: Scene, res: float = 0.5):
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
            lm[j0 + sj : j0 + ej, i0 + si : i0 + ei] += val[sj:ej, si:ei]
    return lm, res


def _solid_tables(scene: Scene, st: _Static, solids, dyn) -> _kernels.Solids:
    """The solids of this frame (the scene's and the pedestrians' of ``dyn``) for the shading kernel."""
    cyls, sph = solids
    dc, dcm, dcr, ds, dsm, dsr = dyn
    mats = np.concatenate([scene.box_mat, scene.cyl_mat, dcm, scene.sph_mat, dsm]).astype(np.int32)
    rgbs = np.ascontiguousarray(np.concatenate([scene.box_rgb, scene.cyl_rgb, dcr, scene.sph_rgb, dsr]), np.float32)
    cyl32 = np.concatenate([st.cyl32, dc.astype(np.float32)]) if len(dc) else st.cyl32
    sph32 = np.concatenate([st.sph32, ds.astype(np.float32)]) if len(ds) else st.sph32
    return _kernels.Solids(
        nb=len(scene.boxes),
        nc=len(cyls),
        mats=mats,
        rgbs=rgbs.reshape(-1, 3),
        boxes=st.box32,
        cyls=cyl32,
        spheres=sph32,
        mat_class=MATERIAL_CLASS,
        mat_tex=_MAT_TEX,
        m_facade=M_FACADE,
        m_lamp=M_LAMP,
        m_car_glass=M_CAR_GLASS,
        base_z=np.float32(RAISED_H),
    )


def _f32x3(v) -> tuple:
    """Three numbers as a tuple of np.float32 (the kernel then does its arithmetic in float32)."""
    return tuple(np.asarray(v, np.float32))


_MODES = {"day": _kernels.MODE_DAY, "dusk": _kernels.MODE_DUSK, "night": _kernels.MODE_NIGHT}


def _light(lighting: str, R: np.ndarray) -> _kernels.Light:
    """The lighting of the shading kernel under ``lighting``, for the ego rotation R (3, 3) (headlight axis)."""
    L = _LIGHT[lighting]
    saz, sel = math.radians(L[0]), math.radians(L[1])
    sun = (math.cos(sel) * math.cos(saz), math.cos(sel) * math.sin(saz), math.sin(sel))
    lamp = np.array([1.0, 0.78, 0.5], np.float32) * (0.5 if lighting == "dusk" else 1.0)
    f32 = np.float32
    return _kernels.Light(
        mode=_MODES[lighting],
        sun_dir=_f32x3(sun),
        sun_rgb=_f32x3(L[2]),
        ambient_rgb=_f32x3(L[3]),
        sky_horizon=_f32x3(L[4]),
        sky_zenith=_f32x3(L[5]),
        fog_inv=f32(1.0 / L[6]),
        exposure=f32(L[7]),
        inv_exposure=f32(1.0 / L[7]),
        lamp_rgb=_f32x3(lamp),
        headlight=f32(1.6 if lighting == "night" else 0.5),
        forward=_f32x3([float(f) for f in R[:, 0]]),
        lamp_emit=_f32x3(_LAMP_EMIT),
        win_p=f32(0.45 if lighting == "night" else 0.25),
        win_base=f32(_WINDOW_LEVEL[0]),
        win_spread=f32(_WINDOW_LEVEL[1]),
    )


def _static(scene: Scene) -> _Static:
    st = scene._cache.get("render_static")
    if st is None:
        st = scene._cache["render_static"] = _Static(scene)
    return st


#: a robot pose T_world_ego to render from: an SE3, or an SE2 / (x, y, yaw) standing on the scene's ground
PoseLike = SE2 | SE3 | Sequence[float] | np.ndarray


def _pose_Rt(pose: PoseLike, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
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


class SceneRenderer:
    """Renders a scene through one camera on one mount; reuse it across frames.

    camera: a :mod:`mimic_core.geometry` camera (``unproject``, ``width``,
    ``height``); mount: :class:`~mimic_core.geometry.CameraMount`.
    """

    def __init__(self, camera: Camera, mount: CameraMount | None = None) -> None:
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
        self._local = threading.local()  # per-thread scratch buffers

    def _scratch(self) -> dict:
        """Per-ray work arrays, reused from frame to frame (allocating them costs more than filling them)."""
        b = getattr(self._local, "buf", None)
        if b is None:
            P = self.W * self.H
            b = self._local.buf = {
                "dx": np.empty(P, np.float32),
                "dy": np.empty(P, np.float32),
                "dz": np.empty(P, np.float32),
                "az": np.empty(P, np.float64),
                "tt": np.empty(P, np.float32),
                "code": np.empty(P, np.uint8),
                "gid": np.empty(P, np.int32),
                "fnx": np.empty(P, np.float32),
                "fny": np.empty(P, np.float32),
                "inv": np.empty((3, P), np.float64),
            }
        return b

    # -- rays of one frame ---------------------------------------------------------
    def _frame_rays(self, R: np.ndarray, t: np.ndarray):
        o = R @ self.t_ec + t
        if abs(R[2, 2] - 1.0) < 1e-9:  # yaw only: azimuth order is preserved
            yaw = math.atan2(R[1, 0], R[0, 0])
            c, s = math.cos(yaw), math.sin(yaw)
            b = self._scratch()
            dx, dy, dz, az = b["dx"], b["dy"], b["dz"], b["az"]
            _kernels.frame_rays_kernel(*self._de, c, s, dx, dy, dz)
            np.add(self.az_ego, yaw, out=az)
            return o, dx, dy, dz, az, self.order, self.zcam, self.vignette, self.valid_sorted
        d = self.d_ego @ R.T
        az = np.arctan2(d[:, 1], d[:, 0])
        perm = np.argsort(az, kind="stable")
        d = d[perm]
        return (
            o,
            d[:, 0].astype(np.float32),
            d[:, 1].astype(np.float32),
            d[:, 2].astype(np.float32),
            az[perm],
            self.order[perm],
            self.zcam[perm],
            self.vignette[perm],
            self.valid_sorted[perm],
        )

    def render_images(self, scene: Scene, pose: PoseLike, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 m, semantic (H, W) uint8) at ``pose``, ``t_ns``.

        pose: T_world_ego as SE3, or SE2 / (x, y, yaw) standing on the ground.
        """
        R, t = _pose_Rt(pose, scene)
        o, dx, dy, dz, az, out_idx, zcam, vign, valid = self._frame_rays(R, t)
        st = _static(scene)
        dyn = scene.dynamic_primitives(int(t_ns))
        P = self.W * self.H
        shift = int((int(t_ns) // 1000) % P)
        f32 = np.float32
        ox, oy, oz = (float(v) for v in o)
        b = self._scratch()
        tt, code, gid, fnx, fny, inv = b["tt"], b["code"], b["gid"], b["fnx"], b["fny"], b["inv"]
        _kernels.ground_kernel(
            f32(ox),
            f32(oy),
            f32(RAISED_H - oz),
            f32(-oz),
            dx,
            dy,
            dz,
            st.raster_flat,
            st.nx,
            st.ny,
            f32(st.x0),
            f32(st.y0),
            f32(st.xmax),
            f32(st.ymax),
            f32(1.0 / RASTER_RES),
            f32(RASTER_RES),
            GROUND_RAISED,
            f32(st.ox),
            f32(st.oy),
            f32(st.pitch_x),
            f32(st.pitch_y),
            f32(st.bw),
            f32(st.bh),
            st.nb,
            G_CURB,
            tt,
            code,
            gid,
            fnx,
            fny,
            inv[0],
            inv[1],
            inv[2],
        )
        solids = _solids(scene, o, dx, dy, dz, inv, az, dyn, tt, gid)
        rgb = np.empty((self.H, self.W, 3), np.uint8)
        depth = np.empty((self.H, self.W), np.float32)
        sem = np.empty((self.H, self.W), np.uint8)
        _kernels.shade_kernel(
            (f32(ox), f32(oy), f32(oz)),
            _kernels.ShadeRays(dx, dy, dz, tt, code, gid, fnx, fny),
            _GROUND_LOOK,
            _solid_tables(scene, st, solids, dyn),
            _NOISE_FLAT,
            _CLOUD_FLAT,
            _light(scene.lighting, R),
            _WINDOW_TINTS,
            st.lamp_map,
            _kernels.CameraTables(vign, self.grain, shift, _GAMMA, zcam, valid, out_idx, int(CocoClass.SKY)),
            rgb.reshape(-1),
            depth.reshape(-1),
            sem.reshape(-1),
        )
        return rgb, depth, sem


def render_scene_images(
    scene: Scene, pose: PoseLike, t_ns: int, camera: Camera, mount: CameraMount | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render ``scene`` from ``pose`` at ``t_ns`` through ``camera`` on ``mount``.

    Returns ``(rgb (H, W, 3) uint8, depth (H, W) float32 metres (camera z, 0 =
    sky), semantic (H, W) uint8 Coco ids)``. pose is T_world_ego: an SE3, or an
    SE2 / ``(x, y, yaw)`` placed on the scene's ground. For many frames build
    a :class:`SceneRenderer` once (this caches one per camera and mount on the scene).
    """
    key = ("renderer", repr(camera), repr(mount))
    r = scene._cache.get(key)
    if r is None:
        if len([k for k in scene._cache if isinstance(k, tuple)]) > 8:
            for k in [k for k in scene._cache if isinstance(k, tuple)]:
                del scene._cache[k]
        r = scene._cache[key] = SceneRenderer(camera, mount)
    return r.render_images(scene, pose, t_ns)


# -- candidate solids and their ray slices -------------------------------------------


def _intervals(az_lo: float, a0: np.ndarray, a1: np.ndarray, az: np.ndarray):
    """Contiguous index ranges of the sorted azimuths ``az`` inside [a0, a1] (mod 2 pi)."""
    k = np.floor((a0 - az_lo) / TWO_PI)
    s0, s1 = a0 - k * TWO_PI, a1 - k * TWO_PI
    i0 = np.searchsorted(az, s0, "left")
    i1 = np.searchsorted(az, s1, "right")
    j1 = np.where(s1 > az_lo + TWO_PI, np.searchsorted(az, s1 - TWO_PI, "right"), 0)
    return i0, i1, j1


def _frame_solids(scene: Scene, dyn) -> tuple[np.ndarray, np.ndarray]:
    """(cylinders (nc, 5), spheres (ns, 4)) of this frame: the scene's followed by the pedestrians' of ``dyn``."""
    dc, _dcm, _dcr, ds, _dsm, _dsr = dyn
    return np.concatenate([scene.cyls, dc]), np.concatenate([scene.spheres, ds])


def _box_candidates(boxes: np.ndarray, ox: float, oy: float, az: np.ndarray):
    """Boxes near enough to be hit: (ids (n,), ray slices i0, i1, j1 (n,) each), or None.

    Box ``ids[m]`` can only be hit by the sorted rays [i0[m], i1[m]) and [0, j1[m]).
    """
    if not len(boxes):
        return None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cx = np.stack([boxes[:, 0], boxes[:, 3], boxes[:, 3], boxes[:, 0]], 1) - ox
        cy = np.stack([boxes[:, 1], boxes[:, 1], boxes[:, 4], boxes[:, 4]], 1) - oy
        ddx = np.maximum(np.maximum(boxes[:, 0] - ox, ox - boxes[:, 3]), 0.0)
        ddy = np.maximum(np.maximum(boxes[:, 1] - oy, oy - boxes[:, 4]), 0.0)
        dist = np.hypot(ddx, ddy)
        size = np.maximum(boxes[:, 3] - boxes[:, 0], boxes[:, 4] - boxes[:, 1])
        keep = np.nonzero((dist < np.where(size > 3.0, 90.0, 45.0)) & (dist > 0))[0]
        if not keep.size:
            return None
        ac = np.arctan2(cy[keep].mean(1), cx[keep].mean(1))
        rel = np.angle(np.exp(1j * (np.arctan2(cy[keep], cx[keep]) - ac[:, None])))
        return (keep, *_intervals(float(az[0]), ac + rel.min(1) - 1e-4, ac + rel.max(1) + 1e-4, az))


def _cylinder_candidates(cyls: np.ndarray, ox: float, oy: float, az: np.ndarray):
    """Vertical cylinders near enough to be hit (camera outside them): (ids, i0, i1, j1), or None."""
    if not len(cyls):
        return None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fx, fy = cyls[:, 0] - ox, cyls[:, 1] - oy
        dist = np.hypot(fx, fy)
        keep = np.nonzero((dist < 45.0) & (dist > cyls[:, 2] + 1e-3))[0]
        if not keep.size:
            return None
        ac = np.arctan2(fy[keep], fx[keep])
        half = np.arcsin(np.minimum(cyls[keep, 2] / dist[keep], 1.0)) + 1e-4
        return (keep, *_intervals(float(az[0]), ac - half, ac + half, az))


def _sphere_candidates(sph: np.ndarray, ox: float, oy: float, oz: float, az: np.ndarray):
    """Spheres near enough to be hit (camera outside them): (ids, i0, i1, j1), or None."""
    if not len(sph):
        return None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fx, fy, fz = sph[:, 0] - ox, sph[:, 1] - oy, sph[:, 2] - oz
        dist = np.hypot(fx, fy)
        keep = np.nonzero((dist < 45.0) & (np.sqrt(dist**2 + fz**2) > sph[:, 3] + 1e-3))[0]
        if not keep.size:
            return None
        ac = np.arctan2(fy[keep], fx[keep])
        half = (
            np.where(
                dist[keep] > sph[keep, 3],
                np.arcsin(np.minimum(sph[keep, 3] / np.maximum(dist[keep], 1e-9), 1.0)),
                math.pi,
            )
            + 1e-4
        )
        return (keep, *_intervals(float(az[0]), ac - half, ac + half, az))


def _solids(scene: Scene, o, dx, dy, dz, inv, az, dyn, tt, gid):
    """Nearest hits of the solids (static plus the pedestrians of ``dyn``), in place in ``tt`` / ``gid``.

    inv: the float64 reciprocals of dx, dy, dz. Returns (cylinders, spheres)
    including the pedestrians' (the ids in ``gid`` index boxes, then these
    cylinders, then these spheres).
    """
    ox, oy, oz = (float(v) for v in o)
    inv_dx, inv_dy, inv_dz = inv
    boxes = scene.boxes
    cyls, sph = _frame_solids(scene, dyn)
    nb, nc = len(boxes), len(cyls)
    cand = _box_candidates(boxes, ox, oy, az)
    if cand is not None:
        _kernels.boxes_kernel(boxes, *cand, ox, oy, oz, inv_dx, inv_dy, inv_dz, tt, gid, 0)
    cand = _cylinder_candidates(cyls, ox, oy, az)
    if cand is not None:
        _kernels.cyls_kernel(cyls, *cand, ox, oy, oz, dx, dy, dz, tt, gid, nb)
    cand = _sphere_candidates(sph, ox, oy, oz, az)
    if cand is not None:
        _kernels.spheres_kernel(sph, *cand, ox, oy, oz, dx, dy, dz, tt, gid, nb + nc)
    return cyls, sph
