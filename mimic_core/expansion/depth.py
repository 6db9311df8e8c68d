"""Metric depth per camera frame, from one of three providers, always with a validity mask.

Depth is the camera-frame z (OpenCV optical axis) in metres, the convention of
the logs' depth topic (metadata ``depth_kind = camera_z_m``); 0 where unknown.

- :class:`LogDepth`: the log's own depth topic (simulated logs, logs from a
  depth sensor or an offline depth pipeline such as ViPE).
- :class:`GroundPlaneDepth`: a flat-ground prior from the camera height and
  mounting; every ray that does not meet the ground within ``max_range_m``
  (everything above the horizon) is unknown. Needs nothing but calibration.
- :class:`MonocularDepth`: a monocular depth network (Depth Anything and other
  ``transformers`` depth-estimation models) loaded from a **local** checkpoint
  directory; nothing is downloaded. Relative (disparity) models are made
  metric by fitting scale and shift to the ground prior on ground pixels.

``make_provider("auto" | "log" | "ground" | "mono:PATH")`` picks one by name.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import cv2
import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.expansion.errors import DepthError
from mimic_core.semantics import GROUND_IDS

if TYPE_CHECKING:
    import torch

    from mimic_core.geometry.camera import Camera
    from mimic_core.geometry.mounting import CameraMount
    from mimic_core.io.log import Log


@dataclass
class DepthMap:
    """depth: (H, W) float32 camera-z metres (0 = unknown); valid: (H, W) bool; source: provider name."""

    depth: np.ndarray
    valid: np.ndarray
    source: str

    @classmethod
    def from_depth(cls, depth: np.ndarray, source: str, max_m: float = math.inf) -> DepthMap:
        d = np.asarray(depth, np.float32)
        valid = np.isfinite(d) & (d > 0) & (d <= max_m)
        return cls(np.where(valid, d, 0.0).astype(np.float32), valid, source)

    @property
    def coverage(self) -> float:
        return float(self.valid.mean()) if self.valid.size else 0.0


class DepthProvider(Protocol):
    """``provider(log, k, rgb=None) -> DepthMap`` for camera frame ``k`` of an open log."""

    name: str

    def __call__(self, log: Log, k: int, rgb: np.ndarray | None = None) -> DepthMap: ...


def pixel_rays(camera: Camera) -> np.ndarray:
    """Unit rays through the pixel centres: (H, W, 3) float64, camera frame (cached per camera)."""
    key = repr(camera)
    r = _RAYS.get(key)
    if r is None:
        W, H = int(camera.width), int(camera.height)
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        r = np.asarray(camera.unproject(np.stack([u, v], -1)), np.float64)
        r.setflags(write=False)
        if len(_RAYS) > 16:
            _RAYS.clear()
        _RAYS[key] = r
    return r


_RAYS: dict[str, np.ndarray] = {}


class LogDepth:
    """The log's depth topic (role ``depth``). ``max_m``: farther readings count as unknown."""

    name = "log"

    def __init__(self, max_m: float = 80.0):
        self.max_m = float(max_m)

    def __call__(self, log: Log, k: int, rgb: np.ndarray | None = None) -> DepthMap:
        d = log.frames.depth(k)
        if d is None:
            raise DepthError(f"{log.path}: no depth image for frame {k} (no depth topic, or none near its time)")
        if d.ndim == 3:
            d = d[..., 0]
        return DepthMap.from_depth(d, self.name, self.max_m)


class GroundPlaneDepth:
    """Flat ground at ego z = 0 seen from the mounted camera; above the horizon unknown.

    min_depression_deg: rays closer than this to the horizon are unknown (their
    range would explode); max_range_m: farther ground is unknown too.
    """

    name = "ground"

    def __init__(self, max_range_m: float = 40.0, min_depression_deg: float = 0.5):
        if not max_range_m > 0:
            raise ConfigError(f"GroundPlaneDepth: max_range_m must be > 0, got {max_range_m!r}")
        self.max_range_m = float(max_range_m)
        self.min_depression = math.radians(float(min_depression_deg))

    def estimate(self, camera: Camera, mount: CameraMount) -> DepthMap:
        rays = pixel_rays(camera)
        T = mount.T_ego_cam
        d_ego = rays @ np.asarray(T.rotation).T
        h = float(T.translation[2])
        if not h > 0:
            raise DepthError(f"GroundPlaneDepth: camera height must be > 0 m, got {h!r}")
        down = -d_ego[..., 2]
        ok = down > math.sin(self.min_depression)
        rng = np.where(ok, h / np.where(ok, down, 1.0), np.inf)
        ok &= rng <= self.max_range_m
        z = np.where(ok, rng * rays[..., 2], 0.0)
        ok &= z > 0
        return DepthMap(np.where(ok, z, 0.0).astype(np.float32), ok, self.name)

    def __call__(self, log: Log, k: int, rgb: np.ndarray | None = None) -> DepthMap:
        return self.estimate(log.camera, log.mount)


class MonocularDepth:
    """A ``transformers`` depth-estimation model (e.g. Depth Anything) from a local checkpoint.

    model: a module whose output has ``predicted_depth`` (B, h, w); kind:
    ``metric`` (metres) or ``relative`` (affine-invariant disparity, made
    metric by a least-squares fit ``disparity = a / z_ground + b`` over pixels
    where the ground prior is valid, restricted to ground classes when the log
    has semantics). input_size: the shorter image side fed to the network,
    rounded to the patch size (14).
    """

    name = "mono"

    def __init__(
        self,
        model: torch.nn.Module,
        kind: str = "relative",
        input_size: int = 518,
        max_m: float = 80.0,
        mean: Sequence[float] = (0.485, 0.456, 0.406),
        std: Sequence[float] = (0.229, 0.224, 0.225),
        patch: int = 14,
        ground: GroundPlaneDepth | None = None,
    ):
        if kind not in ("metric", "relative"):
            raise ConfigError(f"MonocularDepth: kind must be 'metric' or 'relative', got {kind!r}")
        self.model = model.eval()
        self.kind = kind
        self.input_size = int(input_size)
        self.max_m = float(max_m)
        self.mean = np.asarray(mean, np.float32)
        self.std = np.asarray(std, np.float32)
        self.patch = int(patch)
        self.ground = ground or GroundPlaneDepth()

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike[str], **kw: Any) -> MonocularDepth:
        """Load a checkpoint directory (``config.json`` + safetensors weights) with no network access."""
        p = Path(path)
        if not (p / "config.json").is_file():
            raise DepthError(f"{p}: not a model directory (no config.json); monocular depth needs a local checkpoint")
        try:
            from transformers import AutoModelForDepthEstimation
        except ImportError:
            raise DepthError("monocular depth needs the 'transformers' package (pip install transformers)") from None
        try:
            model = AutoModelForDepthEstimation.from_pretrained(str(p), local_files_only=True)
        except Exception as e:  # noqa: BLE001 - any loader failure is one line
            raise DepthError(
                f"{p}: cannot load the depth model ({type(e).__name__}: {str(e).splitlines()[0]})"
            ) from None
        cfg = model.config
        kind = kw.pop("kind", None) or (
            "metric" if getattr(cfg, "depth_estimation_type", "relative") == "metric" else "relative"
        )
        if kind == "metric" and "max_m" not in kw and getattr(cfg, "max_depth", None):
            kw["max_m"] = float(cfg.max_depth)
        patch = getattr(getattr(cfg, "backbone_config", None), "patch_size", 14) or 14
        return cls(model, kind=kind, patch=int(patch), **kw)

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """Raw network output resized to the image: (H, W) float32."""
        import torch

        H, W = rgb.shape[:2]
        s = self.input_size / min(H, W)
        h = max(self.patch, int(round(H * s / self.patch)) * self.patch)
        w = max(self.patch, int(round(W * s / self.patch)) * self.patch)
        x = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_CUBIC).astype(np.float32) / 255.0
        x = (x - self.mean) / self.std
        t = torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None]
        with torch.no_grad():
            out = self.model(pixel_values=t)
        pred = out.predicted_depth if hasattr(out, "predicted_depth") else out[0]
        pred = pred.reshape(-1, *pred.shape[-2:])[0].float().numpy()
        return cv2.resize(pred, (W, H), interpolation=cv2.INTER_LINEAR)

    def estimate(
        self, rgb: np.ndarray, camera: Camera, mount: CameraMount, semantic: np.ndarray | None = None
    ) -> DepthMap:
        pred = self.predict(rgb)
        if self.kind == "metric":
            return DepthMap.from_depth(pred, self.name, self.max_m)
        prior = self.ground.estimate(camera, mount)
        sel = prior.valid & np.isfinite(pred)
        if semantic is not None:
            g = np.isin(semantic, GROUND_IDS)
            if (sel & g).sum() >= 50:
                sel &= g
        if sel.sum() < 50:
            raise DepthError(
                f"MonocularDepth: too few ground pixels to scale a relative depth model ({int(sel.sum())} < 50)"
            )
        A = np.stack([1.0 / prior.depth[sel], np.ones(int(sel.sum()))], -1)
        (a, b), *_ = np.linalg.lstsq(A, pred[sel].astype(np.float64), rcond=None)
        if not a > 0:
            raise DepthError(f"MonocularDepth: relative depth does not fit the ground prior (scale {a:.3g} <= 0)")
        disp = (pred - b) / a
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(disp > 1e-6, 1.0 / disp, 0.0)
        return DepthMap.from_depth(z, self.name, self.max_m)

    def __call__(self, log: Log, k: int, rgb: np.ndarray | None = None) -> DepthMap:
        rgb = log.frames.image(k) if rgb is None else rgb
        sem = None
        try:
            sem = log.frames.semantic(k)
        except Exception:  # noqa: BLE001 - semantics are optional
            sem = None
        return self.estimate(rgb, log.camera, log.mount, sem)


class AutoDepth:
    """The log's depth topic where the log has one, else the flat-ground prior."""

    name = "auto"

    def __init__(self):
        self.log_depth, self.ground = LogDepth(), GroundPlaneDepth()

    def __call__(self, log: Log, k: int, rgb: np.ndarray | None = None) -> DepthMap:
        if log.role_channel("depth") is not None:
            try:
                return self.log_depth(log, k, rgb)
            except DepthError:
                pass
        return self.ground(log, k, rgb)


def make_provider(spec: str | DepthProvider) -> DepthProvider:
    """``auto`` | ``log`` | ``ground`` | ``mono:PATH`` (a local checkpoint directory) -> provider."""
    if not isinstance(spec, str):
        return spec
    if spec == "auto":
        return AutoDepth()
    if spec == "log":
        return LogDepth()
    if spec == "ground":
        return GroundPlaneDepth()
    if spec.startswith("mono:"):
        return MonocularDepth.from_pretrained(spec[5:])
    raise ConfigError(f"depth provider must be auto, log, ground or mono:PATH, got {spec!r}")
