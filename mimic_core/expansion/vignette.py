"""Lens vignetting: a radial gain estimated from a log's own frames, undone before re-rendering and
applied again in the target view.

A pixel at normalised radius rho (its distance from the principal point over the image's half
diagonal, in sensor pixels) records V(rho) times the light of its scene point, in linear
intensity, with log V(rho) = a rho^2 + b rho^4 + c rho^6 (V(0) = 1). A re-rendered view moves
scene points across the image: uncorrected, a point the source saw near its corner keeps the
corner's darkening at the target's centre, and a turn of the head shows as a brightness step.

:func:`estimate_vignetting` fits the coefficients on pairs of frames of one log: each static
pixel of frame k (not at a depth edge, not a moving class, neither dark nor saturated) is
projected through its depth and the recorded relative pose into frame k + step; where that
frame's depth agrees (the same surface, not hidden), the log ratio of the two linear intensities
is log V(rho_dst) - log V(rho_src) + g (g: one exposure gain per pair). A linear least-squares fit,
twice with the worst residuals (speculars, misregistration) left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numba import njit

from mimic_core.errors import MimicError
from mimic_core.expansion.cloud import depth_edges
from mimic_core.expansion.depth import DepthProvider, pixel_rays
from mimic_core.geometry import SE2, SE3, Camera
from mimic_core.semantics import DYNAMIC_IDS

if TYPE_CHECKING:
    from mimic_core.io.log import Log

#: sRGB (8-bit) -> linear intensity
_TO_LIN = np.where(
    np.arange(256) / 255.0 < 0.04045, np.arange(256) / 255.0 / 12.92, ((np.arange(256) / 255.0 + 0.055) / 1.055) ** 2.4
).astype(np.float32)
#: linear intensity in [0, 1] on 4096 steps -> sRGB (8-bit, rounded)
_TO_SRGB = np.clip(
    np.round(
        255.0
        * np.where(
            np.linspace(0, 1, 4096) < 0.0031308,
            12.92 * np.linspace(0, 1, 4096),
            1.055 * np.linspace(0, 1, 4096) ** (1 / 2.4) - 0.055,
        )
    ),
    0,
    255,
).astype(np.uint8)


@dataclass(frozen=True)
class Vignetting:
    """log V(rho) = a rho^2 + b rho^4 + c rho^6 on a sensor of ``width`` x ``height`` pixels.

    pairs, samples: what the estimate rests on (0 for :meth:`none`).
    """

    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    width: int = 1
    height: int = 1
    pairs: int = 0
    samples: int = 0

    @classmethod
    def none(cls) -> Vignetting:
        return cls()

    @property
    def is_none(self) -> bool:
        return self.a == 0.0 and self.b == 0.0 and self.c == 0.0

    def gain(self, camera: Camera) -> np.ndarray:
        """V at every pixel centre of ``camera`` (the sensor's camera, possibly scaled): (H, W) float32
        (cached per camera, read-only)."""
        key = (self, repr(camera))
        g = _GAINS.get(key)
        if g is not None:
            return g
        W, H = int(camera.width), int(camera.height)
        u = (np.arange(W) + 0.5 - camera.cx) * (self.width / W)
        v = (np.arange(H) + 0.5 - camera.cy) * (self.height / H)
        rho2 = (u[None, :] ** 2 + v[:, None] ** 2) / ((self.width**2 + self.height**2) / 4.0)
        g = np.exp(_basis(rho2) @ np.array([self.a, self.b, self.c])).astype(np.float32)
        g.setflags(write=False)
        if len(_GAINS) > 16:
            _GAINS.clear()
        _GAINS[key] = g
        return g

    @property
    def floor(self) -> float:
        """The least V over the image (rho <= 1): :meth:`undo` scales to it, so nothing saturates."""
        return float(np.exp(_basis(np.linspace(0.0, 1.0, 101)) @ np.array([self.a, self.b, self.c])).min())

    def _ratio(self, camera: Camera, inverse: bool) -> np.ndarray:
        key = (self, repr(camera), inverse)
        g = _GAINS.get(key)
        if g is None:
            g = self.gain(camera) / np.float32(self.floor)
            g = _GAINS[key] = (1.0 / g if inverse else g).astype(np.float32)
        return g

    def undo(self, rgb: np.ndarray, camera: Camera) -> np.ndarray:
        """The image as an even lens would record it, at the brightness of the image's darkest corner
        (headroom for the brighter centre): (H, W, 3) uint8 -> (H, W, 3) uint8."""
        return rgb if self.is_none else _scale(rgb, self._ratio(camera, True))

    def apply(self, rgb: np.ndarray, camera: Camera) -> np.ndarray:
        """:meth:`undo` inverted, the lens's darkening put back: (H, W, 3) uint8 -> (H, W, 3) uint8."""
        return rgb if self.is_none else _scale(rgb, self._ratio(camera, False))


_GAINS: dict[tuple, np.ndarray] = {}


def _basis(rho2: np.ndarray) -> np.ndarray:
    """(..., 3): rho^2, rho^4, rho^6."""
    return np.stack([rho2, rho2**2, rho2**3], -1)


def _scale(rgb: np.ndarray, g: np.ndarray) -> np.ndarray:
    """rgb (H, W, 3) uint8 with every pixel's linear intensity times g (H, W)."""
    out = np.empty_like(rgb)
    _scale_kernel(
        np.ascontiguousarray(rgb).reshape(-1),
        np.ascontiguousarray(g, np.float32).reshape(-1),
        _TO_LIN,
        _TO_SRGB,
        out.reshape(-1),
    )
    return out


@njit(cache=True)
def _scale_kernel(rgb, g, to_lin, to_srgb, out):  # pragma: no cover - numba
    for p in range(g.shape[0]):
        gp = g[p] * np.float32(4095.0)
        for c in range(3):
            x = to_lin[rgb[3 * p + c]] * gp + np.float32(0.5)
            out[3 * p + c] = to_srgb[min(max(np.int32(x), 0), 4095)]


def _pair_samples(img_s, dep_s, sem_s, img_d, dep_d, T_d_s, camera, dynamic, stride: int):
    """(rho2_src, rho2_dst, log ratio) of the usable pixels of one pair, each (n,)."""
    H, W = dep_s.shape
    sl = (slice(stride // 2, None, stride), slice(stride // 2, None, stride))
    ok = (dep_s > 0) & ~depth_edges(dep_s)
    if sem_s is not None:
        ok &= ~dynamic[sem_s]
    lum_s = _TO_LIN[img_s].mean(-1)
    ok &= (lum_s > 0.02) & (lum_s < 0.9)
    vs, us = np.nonzero(ok[sl])
    vs, us = vs * stride + stride // 2, us * stride + stride // 2
    if vs.size < 50:
        return None
    rays = pixel_rays(camera)[vs, us]
    z = dep_s[vs, us].astype(np.float64)
    p = rays * (z / np.where(np.abs(rays[:, 2]) > 1e-6, rays[:, 2], 1e-6))[:, None]
    q = p @ np.asarray(T_d_s.rotation).T + np.asarray(T_d_s.translation)
    uv, seen = camera.project_with_mask(q)
    uv = np.asarray(uv)
    seen = np.asarray(seen) & (uv[:, 0] > 2) & (uv[:, 0] < W - 3) & (uv[:, 1] > 2) & (uv[:, 1] < H - 3)
    if seen.sum() < 50:
        return None
    uv, q, vs, us = uv[seen], q[seen], vs[seen], us[seen]
    mx, my = uv[:, 0:1].astype(np.float32) - 0.5, uv[:, 1:2].astype(np.float32) - 0.5
    zd = cv2.remap(dep_d.astype(np.float32), mx, my, cv2.INTER_NEAREST)[:, 0]
    edge_d = cv2.remap(depth_edges(dep_d).astype(np.uint8), mx, my, cv2.INTER_NEAREST)[:, 0] > 0
    lum_d = cv2.remap(_TO_LIN[img_d].mean(-1), mx, my, cv2.INTER_LINEAR)[:, 0]
    same = (zd > 0) & (np.abs(zd - q[:, 2]) < 0.02 * q[:, 2]) & ~edge_d & (lum_d > 0.02) & (lum_d < 0.9)
    if same.sum() < 50:
        return None
    cx, cy = camera.cx, camera.cy
    half2 = (W**2 + H**2) / 4.0
    rho2_s = ((us[same] + 0.5 - cx) ** 2 + (vs[same] + 0.5 - cy) ** 2) / half2
    rho2_d = ((uv[same, 0] - cx) ** 2 + (uv[same, 1] - cy) ** 2) / half2
    return rho2_s, rho2_d, np.log(lum_d[same]) - np.log(lum_s[vs[same], us[same]])


def estimate_vignetting(
    log: Log,
    provider: DepthProvider,
    poses: np.ndarray,
    z: np.ndarray,
    valid: np.ndarray,
    *,
    pairs: int = 12,
    step: int = 4,
    stride: int = 4,
    min_move_m: float = 0.15,
) -> Vignetting:
    """Fit the log's vignetting on up to ``pairs`` frame pairs ``step`` frames apart (see the module
    docstring); :meth:`Vignetting.none` when too little moves or the fit is implausible.

    provider: a depth provider (:mod:`.depth`); poses (n, 3) x, y, yaw, z (n,) and valid (n,): the
    ego pose at each of the log's n camera frames.
    """
    cam, mount = log.camera, log.mount
    n = len(log.frames)
    if n <= step:
        return Vignetting.none()
    poses = np.asarray(poses, np.float64)
    xy, yaw = poses[:, :2], poses[:, 2]
    z = np.asarray(z, np.float64)
    valid = np.asarray(valid, bool) & np.isfinite(poses).all(1) & np.isfinite(z)
    moved = np.linalg.norm(xy[step:] - xy[:-step], axis=1)
    cand = np.flatnonzero(valid[:-step] & valid[step:] & (moved >= min_move_m) & (moved < 2.0))
    if cand.size == 0:
        return Vignetting.none()
    ks = cand[np.linspace(0, cand.size - 1, min(pairs, cand.size)).round().astype(int)]
    dynamic = np.zeros(256, bool)
    dynamic[list(DYNAMIC_IDS)] = True
    has_sem = log.role_channel("semantic") is not None
    rows, n_pairs = [], 0
    for k in np.unique(ks):
        j = int(k) + step
        try:  # a frame without depth or a damaged one only costs its pair
            dep_s, dep_d = provider(log, int(k)).depth, provider(log, j).depth
            img_s, img_d = log.frames.image(int(k)), log.frames.image(j)
            sem_s = log.frames.semantic(int(k)) if has_sem else None
        except MimicError:
            continue
        if img_s.shape[:2] != dep_s.shape or img_d.shape[:2] != dep_d.shape:
            continue
        if sem_s is not None and sem_s.shape != dep_s.shape:
            sem_s = None
        T_w_s = SE3.from_se2(SE2(xy[k, 0], xy[k, 1], yaw[k]), z[k]) @ mount.T_ego_cam
        T_w_d = SE3.from_se2(SE2(xy[j, 0], xy[j, 1], yaw[j]), z[j]) @ mount.T_ego_cam
        s = _pair_samples(img_s, dep_s, sem_s, img_d, dep_d, T_w_d.inverse() @ T_w_s, cam, dynamic, stride)
        if s is not None:
            rows.append((n_pairs, *s))
            n_pairs += 1
    if n_pairs < 3:
        return Vignetting.none()
    idx = np.concatenate([np.full(r[1].size, r[0]) for r in rows])
    rs = np.concatenate([r[1] for r in rows])
    rd = np.concatenate([r[2] for r in rows])
    y = np.concatenate([r[3] for r in rows])
    A = np.concatenate([_basis(rd) - _basis(rs), np.eye(n_pairs)[idx]], 1)
    keep = np.ones(y.size, bool)
    for _ in range(3):
        coef, *_ = np.linalg.lstsq(A[keep], y[keep], rcond=None)
        res = np.abs(A @ coef - y)
        mad = np.median(res[keep]) + 1e-9
        keep = res < 3.0 * 1.4826 * mad
    a, b, c = (float(v) for v in coef[:3])
    v = Vignetting(a, b, c, int(cam.width), int(cam.height), n_pairs, int(keep.sum()))
    prof = np.exp(_basis(np.linspace(0, 1, 21)) @ coef[:3])
    if not (np.all(prof > 0.3) and np.all(prof < 1.3)):
        return Vignetting.none()
    return v
