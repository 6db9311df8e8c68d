"""Camera models: Kannala-Brandt fisheye and pinhole with Brown-Conrady distortion.

Conventions (shared by both models):

- Camera frame is OpenCV: x right, y down, z forward, metres.
- Pixel coordinates are continuous with (0, 0) at the top-left *corner* of the
  top-left pixel, so the image spans ``[0, width) x [0, height)`` and the Coco
  principal point ``cx = width / 2`` is the image centre. This is also why
  :meth:`scaled` multiplies ``cx, cy`` by the size ratio with no half-pixel
  shift.
- ``project`` / ``unproject`` take numpy arrays (any real dtype; computed and
  returned as float64) or torch tensors (returned with the input's dtype and
  device, differentiable). The maths is written once against a small
  namespace shim (:mod:`._backend`).
- Both models match OpenCV: ``cv2.fisheye.projectPoints`` /
  ``cv2.projectPoints`` and the matching ``undistortPoints``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar, overload

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.geometry._backend import namespace

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt
    import torch

    #: what ``project`` / ``unproject`` take besides a torch tensor (computed and returned as float64)
    _NumpyIn = np.ndarray | Sequence[Any]

COCO_CAMERA_HEIGHT_M = 0.456
"""Height of the Coco front camera above the ground, metres."""

_NEWTON_ITERS = 10  # quadratic convergence: 10 steps reach float64 precision


def _monotonic_limit(coeffs: list[float], cap: float) -> float:
    """Smallest ``t > 0`` where ``d/dt [t (1 + c1 t^2 + c2 t^4 + ...)]`` hits 0.

    Beyond it the distortion polynomial folds back, so points there would land
    on pixels that also belong to smaller angles (radii). Returns ``cap`` if
    the derivative stays positive up to ``cap`` (``inf``: scanned to t = 1e3).
    A dense scan plus bisection, not ``np.roots``: roots are ill-conditioned
    when a high-order coefficient is tiny but non-zero.
    """

    def deriv(t):
        s = t * t
        acc = np.zeros_like(t)
        for i, c in reversed(list(enumerate(coeffs))):
            acc = acc * s + (2 * i + 3) * c
        return 1.0 + s * acc

    t = np.geomspace(1e-6, min(cap, 1e3), 20001)
    bad = np.flatnonzero(deriv(t) <= 0)
    if bad.size == 0:
        return cap
    lo, hi = (t[bad[0] - 1] if bad[0] > 0 else 0.0), t[bad[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if deriv(np.array(mid)) > 0 else (lo, mid)
    return float(lo)


class _Camera:
    """Behaviour shared by both models (they are frozen dataclasses)."""

    model: ClassVar[str]
    _DIST_FIELDS: ClassVar[tuple[str, ...]]
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    if TYPE_CHECKING:  # each model defines these: numpy in, float64 numpy out; a torch tensor in, a tensor out

        @overload
        def project(self, points: _NumpyIn) -> npt.NDArray[np.float64]: ...
        @overload
        def project(self, points: torch.Tensor) -> torch.Tensor: ...
        def project(self, points: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor: ...

        @overload
        def unproject(self, uv: _NumpyIn) -> npt.NDArray[np.float64]: ...
        @overload
        def unproject(self, uv: torch.Tensor) -> torch.Tensor: ...
        def unproject(self, uv: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor: ...

        def _in_front(self, points: Any) -> Any: ...

    def _validate(self) -> None:
        cls = type(self).__name__
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise ConfigError(f"{cls}: {name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for f in fields(self):
            if f.name in ("width", "height"):
                continue
            v = getattr(self, f.name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"{cls}: {f.name} must be a number, got {v!r}") from None
            if not math.isfinite(fv):
                raise ConfigError(f"{cls}: {f.name} must be finite, got {v!r}")
            if f.name in ("fx", "fy") and fv <= 0:
                raise ConfigError(f"{cls}: {f.name} must be positive, got {v!r}")
            object.__setattr__(self, f.name, fv)

    # -- intrinsics ---------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """Camera matrix, (3, 3) float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64)

    @property
    def distortion(self) -> np.ndarray:
        """Distortion coefficients in OpenCV order, float64."""
        return np.array([getattr(self, n) for n in self._DIST_FIELDS], dtype=np.float64)

    # -- image membership ---------------------------------------------------
    @overload
    def in_image(self, uv: _NumpyIn) -> npt.NDArray[np.bool_]: ...
    @overload
    def in_image(self, uv: torch.Tensor) -> torch.Tensor: ...
    def in_image(self, uv: _NumpyIn | torch.Tensor) -> npt.NDArray[np.bool_] | torch.Tensor:
        """Mask of pixels inside ``[0, width) x [0, height)``.

        uv: (..., 2) pixels, numpy or torch -> (...) bool of the same kind.
        """
        xp, uv = namespace("uv", uv, 2)
        u, v = uv[..., 0], uv[..., 1]
        return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)

    @overload
    def project_with_mask(self, points: _NumpyIn) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]: ...
    @overload
    def project_with_mask(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...
    def project_with_mask(
        self, points: _NumpyIn | torch.Tensor
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]] | tuple[torch.Tensor, torch.Tensor]:
        """Project and say which points are really seen.

        points: (..., 3) camera frame -> (uv (..., 2), valid (...) bool).
        ``valid``: in front of the camera (inside the angle where the model is
        one-to-one, see :meth:`_in_front`) and inside the image.
        """
        uv = self.project(points)
        return uv, self._in_front(points) & self.in_image(uv)

    # -- derived cameras ----------------------------------------------------
    def scaled(self, width: int, height: int):
        """The same camera for the image resized to ``width x height``.

        fx, cx scale by the width ratio, fy, cy by the height ratio; the
        distortion is unchanged (it acts on normalised coordinates).
        """
        sx, sy = width / self.width, height / self.height
        d = {n: getattr(self, n) for n in self._DIST_FIELDS}
        return type(self)(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, **d)

    def fov_deg(self) -> float:
        """Horizontal field of view in degrees, along the principal row."""
        rays = self.unproject(np.array([[0.0, self.cy], [float(self.width), self.cy]]))
        ang = np.arctan2(np.abs(rays[:, 0]), rays[:, 2])
        return float(np.degrees(ang.sum()))

    def to_dict(self) -> dict:
        """JSON-friendly calibration, including ``"model"``."""
        return {"model": self.model, **asdict(self)}


@dataclass(frozen=True)
class KannalaBrandtCamera(_Camera):
    """Kannala-Brandt fisheye (OpenCV ``cv2.fisheye``), skew 0.

    theta = angle of the ray from the optical axis (rad);
    theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8);
    pixel = (fx theta_d x / rho + cx, fy theta_d y / rho + cy), rho = |(x, y)|.
    fx, fy, cx, cy in pixels.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0

    model: ClassVar[str] = "kannala_brandt"
    _DIST_FIELDS: ClassVar[tuple[str, ...]] = ("k1", "k2", "k3", "k4")

    def __post_init__(self) -> None:
        self._validate()

    @cached_property
    def theta_max(self) -> float:
        """Largest ray angle (rad, <= pi) where theta_d(theta) still increases."""
        return _monotonic_limit([self.k1, self.k2, self.k3, self.k4], math.pi)

    def _theta_d(self, theta):
        t2 = theta * theta
        return theta * (1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    def _theta(self, xp, p):
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        rho2 = x * x + y * y
        on_axis = rho2 <= 0
        # sqrt(1) on the axis keeps torch gradients finite; the value is unused there
        rho = xp.sqrt(xp.where(on_axis, 1.0, rho2))
        theta = xp.atan2(rho, z)  # atan2, not atan(rho/z): also right for z <= 0
        return x, y, z, rho, on_axis, theta

    @overload
    def project(self, points: _NumpyIn) -> npt.NDArray[np.float64]: ...
    @overload
    def project(self, points: torch.Tensor) -> torch.Tensor: ...
    def project(self, points: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor:
        """points: (..., 3) camera frame, metres -> pixels (..., 2)."""
        xp, p = namespace("points", points, 3)
        x, y, z, rho, on_axis, theta = self._theta(xp, p)
        # on the axis theta_d / rho -> 1 / z (z > 0); z == 0 there is the origin itself
        z_safe = xp.where(z == 0, 1.0, z)
        scale = xp.where(on_axis, 1.0 / z_safe, self._theta_d(theta) / rho)
        return xp.stack([self.fx * x * scale + self.cx, self.fy * y * scale + self.cy], axis=-1)

    def _in_front(self, points):
        xp, p = namespace("points", points, 3)
        _, _, z, _, on_axis, theta = self._theta(xp, p)
        return xp.where(on_axis, z > 0, theta < self.theta_max)

    @overload
    def unproject(self, uv: _NumpyIn) -> npt.NDArray[np.float64]: ...
    @overload
    def unproject(self, uv: torch.Tensor) -> torch.Tensor: ...
    def unproject(self, uv: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor:
        """pixels (..., 2) -> unit rays (..., 3) in the camera frame.

        Newton's method on theta_d(theta) = r_d, started at theta = r_d, a fixed
        10 steps, theta kept in [0, theta_max] (pixels beyond the model's
        reach get the ray at theta_max).
        """
        xp, uv = namespace("uv", uv, 2)
        a = (uv[..., 0] - self.cx) / self.fx
        b = (uv[..., 1] - self.cy) / self.fy
        r2 = a * a + b * b
        centre = r2 <= 0
        r_d = xp.sqrt(xp.where(centre, 1.0, r2))
        k1, k2, k3, k4 = self.k1, self.k2, self.k3, self.k4
        theta = xp.minimum(r_d, self.theta_max)
        for _ in range(_NEWTON_ITERS):
            t2 = theta * theta
            f = self._theta_d(theta) - r_d
            df = 1.0 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
            # df is 0 exactly at theta_max; the floor keeps the step finite (it is clamped next)
            theta = theta - f / xp.maximum(df, 1e-12)
            theta = xp.maximum(xp.minimum(theta, self.theta_max), 0.0)
        s = xp.where(centre, 1.0, xp.sin(theta) / r_d)
        c = xp.where(centre, 1.0, xp.cos(theta))
        return xp.stack([a * s, b * s, c], axis=-1)


@dataclass(frozen=True)
class PinholeCamera(_Camera):
    """Pinhole with Brown-Conrady ("plumb bob") distortion, as ``cv2.projectPoints``.

    a, b = x / z, y / z; r^2 = a^2 + b^2; R = 1 + k1 r^2 + k2 r^4 + k3 r^6;
    a' = a R + 2 p1 a b + p2 (r^2 + 2 a^2); b' = b R + p1 (r^2 + 2 b^2) + 2 p2 a b;
    pixel = (fx a' + cx, fy b' + cy). fx, fy, cx, cy in pixels.
    ``distortion`` is OpenCV's order (k1, k2, p1, p2, k3).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    model: ClassVar[str] = "pinhole"
    _DIST_FIELDS: ClassVar[tuple[str, ...]] = ("k1", "k2", "p1", "p2", "k3")

    def __post_init__(self) -> None:
        self._validate()

    @cached_property
    def r_max(self) -> float:
        """Largest normalised radius where the radial distortion still increases (inf if never)."""
        return _monotonic_limit([self.k1, self.k2, self.k3], math.inf)

    def _distort(self, a, b):
        r2 = a * a + b * b
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        ab = a * b
        ad = a * radial + 2.0 * self.p1 * ab + self.p2 * (r2 + 2.0 * a * a)
        bd = b * radial + self.p1 * (r2 + 2.0 * b * b) + 2.0 * self.p2 * ab
        return ad, bd, r2, radial

    @overload
    def project(self, points: _NumpyIn) -> npt.NDArray[np.float64]: ...
    @overload
    def project(self, points: torch.Tensor) -> torch.Tensor: ...
    def project(self, points: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor:
        """points: (..., 3) camera frame, metres -> pixels (..., 2).

        Points with z <= 0 get finite but meaningless pixels; use
        :meth:`project_with_mask` to drop them.
        """
        xp, p = namespace("points", points, 3)
        z = p[..., 2]
        z_safe = xp.where(z == 0, 1e-12, z)
        ad, bd, _, _ = self._distort(p[..., 0] / z_safe, p[..., 1] / z_safe)
        return xp.stack([self.fx * ad + self.cx, self.fy * bd + self.cy], axis=-1)

    def _in_front(self, points):
        xp, p = namespace("points", points, 3)
        z = p[..., 2]
        z_safe = xp.where(z == 0, 1.0, z)
        r2 = (p[..., 0] ** 2 + p[..., 1] ** 2) / (z_safe * z_safe)
        return (z > 0) & (r2 < self.r_max**2)

    @overload
    def unproject(self, uv: _NumpyIn) -> npt.NDArray[np.float64]: ...
    @overload
    def unproject(self, uv: torch.Tensor) -> torch.Tensor: ...
    def unproject(self, uv: _NumpyIn | torch.Tensor) -> npt.NDArray[np.float64] | torch.Tensor:
        """pixels (..., 2) -> unit rays (..., 3) in the camera frame.

        Undistortion by Newton's method on the 2-D distortion map with its
        analytic Jacobian, started at the distorted point, a fixed 10 steps
        (what ``cv2.undistortPoints`` does by fixed-point iteration). The
        undistorted radius is kept within :attr:`r_max`.
        """
        xp, uv = namespace("uv", uv, 2)
        ta = (uv[..., 0] - self.cx) / self.fx
        tb = (uv[..., 1] - self.cy) / self.fy
        if any(getattr(self, n) != 0.0 for n in self._DIST_FIELDS):
            k1, k2, k3, p1, p2 = self.k1, self.k2, self.k3, self.p1, self.p2
            a, b = ta, tb
            for _ in range(_NEWTON_ITERS):
                ad, bd, r2, radial = self._distort(a, b)
                e1, e2 = ad - ta, bd - tb
                dR = k1 + r2 * (2.0 * k2 + r2 * 3.0 * k3)  # dR / d(r^2)
                j11 = radial + 2.0 * a * a * dR + 2.0 * p1 * b + 6.0 * p2 * a
                j12 = 2.0 * a * b * dR + 2.0 * p1 * a + 2.0 * p2 * b
                j22 = radial + 2.0 * b * b * dR + 6.0 * p1 * b + 2.0 * p2 * a
                det = j11 * j22 - j12 * j12  # the Jacobian is symmetric
                det = xp.where(det == 0, 1e-300, det)
                a = a - (j22 * e1 - j12 * e2) / det
                b = b - (j11 * e2 - j12 * e1) / det
                if math.isfinite(self.r_max):
                    # pixels beyond the model's reach have no solution; stay on the
                    # one-to-one disc instead of wandering off
                    r = xp.sqrt(a * a + b * b + 1e-300)
                    shrink = xp.minimum(self.r_max / r, 1.0)
                    a, b = a * shrink, b * shrink
        else:
            a, b = ta, tb
        n = xp.sqrt(a * a + b * b + 1.0)
        return xp.stack([a / n, b / n, 1.0 / n], axis=-1)


Camera = KannalaBrandtCamera | PinholeCamera
_MODELS = {cls.model: cls for cls in (KannalaBrandtCamera, PinholeCamera)}


def camera_from_dict(d: dict) -> Camera:
    """Inverse of ``camera.to_dict()``; raises :class:`ConfigError` on bad input."""
    if not isinstance(d, dict):
        raise ConfigError(f"camera calibration must be a dict, got {type(d).__name__}")
    model = d.get("model")
    cls = _MODELS.get(model)
    if cls is None:
        raise ConfigError(f"camera model must be one of {sorted(_MODELS)}, got {model!r}")
    names = {f.name for f in fields(cls)}
    extra = sorted(set(d) - names - {"model"})
    if extra:
        raise ConfigError(f"{model} camera: unknown keys {extra}")
    missing = sorted(n for n in ("width", "height", "fx", "fy", "cx", "cy") if n not in d)
    if missing:
        raise ConfigError(f"{model} camera: missing keys {missing}")
    return cls(**{k: v for k, v in d.items() if k != "model"})


# -- Coco front camera (MIMIC sample clips' meta.json) --------------------------
_COCO_W, _COCO_H = 480, 270


def coco_front_camera(width: int = _COCO_W, height: int = _COCO_H) -> KannalaBrandtCamera:
    """The Coco front fisheye, calibrated at 480x270 and scaled to ``width x height``."""
    cam = KannalaBrandtCamera(_COCO_W, _COCO_H, 200.75, 200.75, 240.0, 135.0, k1=-0.027864114, k2=0.002959364)
    return cam if (width, height) == (_COCO_W, _COCO_H) else cam.scaled(width, height)


def coco_rectified_pinhole(width: int = _COCO_W, height: int = _COCO_H) -> PinholeCamera:
    """The rectified pinhole view of the Coco camera (110.4 deg horizontal FOV at 480x270)."""
    cam = PinholeCamera(_COCO_W, _COCO_H, 166.656, 166.656, _COCO_W / 2, _COCO_H / 2)
    return cam if (width, height) == (_COCO_W, _COCO_H) else cam.scaled(width, height)
