"""Rigid transforms and rotations: angles, quaternions (wxyz), SE(2), SE(3).

Conventions: angles in radians, yaw counter-clockwise about +z; quaternions
are Hamilton, scalar first ``(w, x, y, z)``; Euler angles are (roll, pitch,
yaw) applied ZYX intrinsic, i.e. ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
A transform named ``T_a_b`` maps points in frame b to frame a, and
``T_a_b @ T_b_c == T_a_c``. Everything is numpy float64 and batched over
leading axes with numpy broadcasting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import ConfigError, ShapeError

if TYPE_CHECKING:
    import numpy.typing as npt

# -- angles -------------------------------------------------------------------


def _as_float(name: str, a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiub":
        raise ShapeError(f"{name}: expected real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _last(name: str, a: npt.ArrayLike, n: int) -> npt.NDArray[np.float64]:
    arr = _as_float(name, a)
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise ShapeError(f"{name}: expected shape (..., {n}), got {arr.shape}")
    return arr


def wrap_angle(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Wrap angles (any shape, rad) into [-pi, pi)."""
    w = np.mod(_as_float("angle", a) + np.pi, 2 * np.pi) - np.pi
    # np.mod of a tiny negative number rounds to exactly 2 pi -> +pi; fold it back
    return np.where(w >= np.pi, w - 2 * np.pi, w)


def unwrap_angles(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Remove 2 pi jumps along axis 0 (like ``np.unwrap``); (N, ...) rad."""
    return np.unwrap(_as_float("angles", a), axis=0)


# -- quaternions (w, x, y, z) ---------------------------------------------------


def quat_normalize(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(..., 4) -> unit quaternions (..., 4). Zero quaternions raise ConfigError."""
    q = _last("q", q, 4)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(~(n > 0)) or not np.all(np.isfinite(n)):
        raise ConfigError(f"quaternion must have a finite non-zero norm, got norms {n[~(n > 0) | ~np.isfinite(n)][:3]}")
    return q / n


def quat_conjugate(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(..., 4) -> (..., 4): the inverse rotation of a unit quaternion."""
    q = _last("q", q, 4)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(q1: npt.ArrayLike, q2: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Hamilton product ``q1 * q2`` (rotate by q2, then q1); (..., 4) each, broadcast."""
    q1, q2 = _last("q1", q1, 4), _last("q2", q2, 4)
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_from_yaw(yaw: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Yaw about +z (any shape, rad) -> (..., 4) wxyz."""
    h = 0.5 * _as_float("yaw", yaw)
    z = np.zeros_like(h)
    return np.stack([np.cos(h), z, z, np.sin(h)], axis=-1)


def yaw_from_quat(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(..., 4) wxyz -> yaw (...) rad in [-pi, pi]: heading of the rotated +x axis."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_to_matrix(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(..., 4) wxyz (normalised here) -> rotation matrices (..., 3, 3)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )  # fmt: skip
    return R.reshape(R.shape[:-1] + (3, 3))


def matrix_to_quat(R: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) wxyz with w >= 0.

    Shepperd's method: pick the largest of w, x, y, z to divide by, so it is
    stable for every rotation (including 180 degrees).
    """
    R = _as_float("R", R)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ShapeError(f"R: expected shape (..., 3, 3), got {R.shape}")
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # 4 q_i^2 for each component
    cand = np.stack(
        [
            1 + tr,
            1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
            1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2],
        ],
        axis=-1,
    )
    i = np.argmax(cand, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(cand, i[..., None], -1)[..., 0], 1e-300))
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s01, s02, s12 = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    q = np.stack(
        [
            np.stack([s / 4, d21 / s, d02 / s, d10 / s], -1),
            np.stack([d21 / s, s / 4, s01 / s, s02 / s], -1),
            np.stack([d02 / s, s01 / s, s / 4, s12 / s], -1),
            np.stack([d10 / s, s02 / s, s12 / s, s / 4], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(q, i[..., None, None], -2)[..., 0, :]
    q = np.where(q[..., :1] < 0, -q, q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Spherical interpolation along the shortest arc.

    q0, q1: (..., 4) wxyz; t: (...) in [0, 1] (broadcast) -> (..., 4) unit.
    Falls back to normalised lerp when the quaternions are nearly equal, where
    sin(angle) would divide by ~0.
    """
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    t = _as_float("t", t)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)  # q and -q are the same rotation: take the short way
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    near = dot > 0.9995
    omega = np.arccos(dot)
    sin_omega = np.where(near, 1.0, np.sin(omega))
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * omega) / sin_omega)
    w1 = np.where(near, t, np.sin(t * omega) / sin_omega)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_from_euler(roll: npt.ArrayLike, pitch: npt.ArrayLike, yaw: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(roll, pitch, yaw) rad (broadcast) -> (..., 4) wxyz, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * _as_float(n, v) for n, v in (("roll", roll), ("pitch", pitch), ("yaw", yaw)))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def euler_from_quat(
    q: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(..., 4) wxyz -> tuple (roll, pitch, yaw), each (...) rad, ZYX intrinsic.

    pitch in [-pi/2, pi/2]; at gimbal lock (pitch = +-pi/2) roll and yaw are
    not unique and this returns one valid pair.
    """
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


# -- SE(2) ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False, init=False)
class SE2:
    """Planar poses ``(x, y, yaw)``: metres, metres, radians; scalar or batched (N,).

    A pose ``T_world_ego`` maps ego-frame points into the world frame. Fields
    are float64 arrays broadcast to one shape; yaw is kept as given (not
    wrapped) except by :meth:`compose`, which wraps the result.
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray

    def __init__(self, x: npt.ArrayLike, y: npt.ArrayLike, yaw: npt.ArrayLike) -> None:
        """Numbers or arrays (anything numpy takes); stored as float64 arrays of one broadcast shape."""
        try:
            bx, by, byaw = np.broadcast_arrays(_as_float("x", x), _as_float("y", y), _as_float("yaw", yaw))
        except ValueError:
            raise ShapeError(
                f"SE2: x, y, yaw shapes do not broadcast: {np.shape(x)}, {np.shape(y)}, {np.shape(yaw)}"
            ) from None
        for name, v in (("x", bx), ("y", by), ("yaw", byaw)):
            object.__setattr__(self, name, np.array(v, dtype=np.float64))  # own copy

    @classmethod
    def identity(cls, n: int | None = None) -> SE2:
        """The identity pose, scalar or ``n`` copies."""
        z = np.zeros(() if n is None else (n,))
        return cls(z, z, z)

    @classmethod
    def from_array(cls, a: npt.ArrayLike) -> SE2:
        """(..., 3+) array whose first columns are x, y, yaw (e.g. the (N, 5) pose table)."""
        a = _as_float("a", a)
        if a.ndim < 1 or a.shape[-1] < 3:
            raise ShapeError(f"SE2.from_array: expected shape (..., >=3), got {a.shape}")
        return cls(a[..., 0], a[..., 1], a[..., 2])

    def as_array(self) -> np.ndarray:
        """(..., 3) columns x, y, yaw."""
        return np.stack([self.x, self.y, self.yaw], axis=-1)

    @classmethod
    def from_matrix(cls, M: npt.ArrayLike) -> SE2:
        """Homogeneous (..., 3, 3) -> SE2 (the rotation block is taken as given)."""
        M = _as_float("M", M)
        if M.ndim < 2 or M.shape[-2:] != (3, 3):
            raise ShapeError(f"SE2.from_matrix: expected shape (..., 3, 3), got {M.shape}")
        return cls(M[..., 0, 2], M[..., 1, 2], np.arctan2(M[..., 1, 0], M[..., 0, 0]))

    def as_matrix(self) -> np.ndarray:
        """(..., 3, 3) homogeneous matrices."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        M = np.zeros(self.yaw.shape + (3, 3))
        M[..., 0, 0], M[..., 0, 1], M[..., 0, 2] = c, -s, self.x
        M[..., 1, 0], M[..., 1, 1], M[..., 1, 2] = s, c, self.y
        M[..., 2, 2] = 1.0
        return M

    def compose(self, other: SE2) -> SE2:
        """``self @ other``: T_a_b @ T_b_c = T_a_c (elementwise over batches)."""
        if not isinstance(other, SE2):
            raise ShapeError(f"SE2.compose: expected an SE2, got {type(other).__name__}")
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return SE2(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.yaw + other.yaw),
        )

    def __matmul__(self, other: SE2) -> SE2:
        return self.compose(other)

    def inverse(self) -> SE2:
        """T_b_a from T_a_b."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return SE2(-(c * self.x + s * self.y), s * self.x - c * self.y, wrap_angle(-self.yaw))

    def apply(self, points: npt.ArrayLike) -> np.ndarray:
        """Map points (..., 2) through the pose(s) -> (..., 2).

        The pose's shape broadcasts against ``points.shape[:-1]``: a single
        pose maps many points; (N,) poses map (N, 2) points pairwise.
        """
        p = _last("points", points, 2)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        px, py = p[..., 0], p[..., 1]
        return np.stack([c * px - s * py + self.x, s * px + c * py + self.y], axis=-1)

    def relative_to(self, origin: SE2) -> SE2:
        """These poses expressed in ``origin``'s frame: ``origin.inverse() @ self``."""
        return origin.inverse() @ self

    @property
    def shape(self) -> tuple:
        return self.yaw.shape

    def __len__(self) -> int:
        if self.yaw.ndim == 0:
            raise TypeError("len() of an unbatched SE2")
        return self.yaw.shape[0]

    def __getitem__(self, idx) -> SE2:
        return SE2(self.x[idx], self.y[idx], self.yaw[idx])

    def __repr__(self) -> str:
        return f"SE2(x={self.x!r}, y={self.y!r}, yaw={self.yaw!r})"


# -- SE(3) ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SE3:
    """Rigid 3-D transforms: ``rotation`` (..., 3, 3), ``translation`` (..., 3) metres.

    ``T.apply(p) = rotation @ p + translation``. The rotation is checked to be
    orthonormal with determinant +1 (to 1e-5).
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        R = _as_float("rotation", self.rotation)
        t = _as_float("translation", self.translation)
        if R.ndim < 2 or R.shape[-2:] != (3, 3):
            raise ShapeError(f"SE3: rotation must be (..., 3, 3), got {R.shape}")
        if t.ndim < 1 or t.shape[-1] != 3:
            raise ShapeError(f"SE3: translation must be (..., 3), got {t.shape}")
        try:
            batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
        except ValueError:
            raise ShapeError(
                f"SE3: rotation {R.shape} and translation {t.shape} batch shapes do not broadcast"
            ) from None
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(initial=0.0)
        det = np.linalg.det(R) if R.size else np.ones(1)
        if not (err < 1e-5) or np.any(det < 0):
            raise ConfigError(
                f"SE3: rotation is not a proper rotation (|R^T R - I| = {err:.3g}, min det = {np.min(det):.3g})"
            )
        object.__setattr__(self, "rotation", np.array(np.broadcast_to(R, batch + (3, 3))))
        object.__setattr__(self, "translation", np.array(np.broadcast_to(t, batch + (3,))))

    @classmethod
    def identity(cls, n: int | None = None) -> SE3:
        b = () if n is None else (n,)
        return cls(np.broadcast_to(np.eye(3), b + (3, 3)), np.zeros(b + (3,)))

    @classmethod
    def from_quat_translation(cls, q_wxyz: npt.ArrayLike, t: npt.ArrayLike) -> SE3:
        """q: (..., 4) wxyz (normalised here), t: (..., 3) metres."""
        return cls(quat_to_matrix(q_wxyz), np.asarray(t))

    @classmethod
    def from_matrix(cls, M: npt.ArrayLike) -> SE3:
        """Homogeneous (..., 4, 4) -> SE3."""
        M = _as_float("M", M)
        if M.ndim < 2 or M.shape[-2:] != (4, 4):
            raise ShapeError(f"SE3.from_matrix: expected shape (..., 4, 4), got {M.shape}")
        return cls(M[..., :3, :3], M[..., :3, 3])

    @classmethod
    def from_se2(cls, se2: SE2, z: npt.ArrayLike = 0.0) -> SE3:
        """Lift planar poses to 3-D: yaw about +z, height ``z`` metres."""
        c, s = np.cos(se2.yaw), np.sin(se2.yaw)
        R = np.zeros(se2.shape + (3, 3))
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
        R[..., 2, 2] = 1.0
        zz = np.broadcast_to(_as_float("z", z), se2.shape)
        return cls(R, np.stack([se2.x, se2.y, zz], axis=-1))

    def as_quat(self) -> np.ndarray:
        """(..., 4) wxyz, w >= 0."""
        return matrix_to_quat(self.rotation)

    def as_matrix(self) -> np.ndarray:
        """(..., 4, 4) homogeneous matrices."""
        M = np.zeros(self.translation.shape[:-1] + (4, 4))
        M[..., :3, :3] = self.rotation
        M[..., :3, 3] = self.translation
        M[..., 3, 3] = 1.0
        return M

    def compose(self, other: SE3) -> SE3:
        """``self @ other``: T_a_b @ T_b_c = T_a_c."""
        if not isinstance(other, SE3):
            raise ShapeError(f"SE3.compose: expected an SE3, got {type(other).__name__}")
        R = self.rotation @ other.rotation
        t = np.einsum("...ij,...j->...i", self.rotation, other.translation) + self.translation
        return SE3(R, t)

    def __matmul__(self, other: SE3) -> SE3:
        return self.compose(other)

    def inverse(self) -> SE3:
        Rt = np.swapaxes(self.rotation, -1, -2)
        return SE3(Rt, -np.einsum("...ij,...j->...i", Rt, self.translation))

    def apply(self, points: npt.ArrayLike) -> np.ndarray:
        """Map points (..., 3) -> (..., 3); the batch broadcasts with ``points.shape[:-1]``."""
        p = _last("points", points, 3)
        return np.einsum("...ij,...j->...i", self.rotation, p) + self.translation

    @property
    def shape(self) -> tuple:
        return self.translation.shape[:-1]

    def __len__(self) -> int:
        if not self.shape:
            raise TypeError("len() of an unbatched SE3")
        return self.shape[0]

    def __getitem__(self, idx) -> SE3:
        return SE3(self.rotation[idx], self.translation[idx])

    def __repr__(self) -> str:
        return f"SE3(rotation={self.rotation!r}, translation={self.translation!r})"
