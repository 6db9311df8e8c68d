"""The recorded future of a log's frames and its projection into the camera (numpy).

What every view of a log draws over it: the path the robot actually drove
after each frame (world metres, then in the frame's ego frame), ground points
projected through the log's camera model and mount, and the small polyline
helpers the drawings share. Ego frame: x forward, y left, on the ground (see
:mod:`mimic_core.geometry.mounting`); pixels as
:meth:`~mimic_core.geometry.camera.KannalaBrandtCamera.project_with_mask` gives them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimic_core.geometry import SE2, Camera, CameraMount

if TYPE_CHECKING:
    from mimic_core.io.trajectory import EgoTrajectory

#: Longest horizon of the method: T = 40 frames at 5 Hz.
FUTURE_HORIZON_S = 8.0
#: The future line is sampled this often (finer than 5 Hz so it bends smoothly in the fisheye).
FUTURE_STEP_S = 0.1
#: Horizons marked on the future line (the paper's L2 horizons).
FUTURE_MARKS_S = (1.0, 2.0, 4.0, 8.0)
#: points per waypoint interval of a predicted line projected into the fisheye (so it bends with the lens)
DENSIFY = 4


def future_world(
    trajectory: EgoTrajectory, t_ns: np.ndarray, horizon_s: float = FUTURE_HORIZON_S, step_s: float = FUTURE_STEP_S
) -> tuple[np.ndarray, np.ndarray]:
    """The recorded path ahead of each time: ``xy`` (F, H, 2) world metres, ``valid`` (F, H) bool.

    ``trajectory``: an :class:`~mimic_core.io.trajectory.EgoTrajectory`.
    H = horizon_s / step_s + 1 samples from t (offset 0) to t + horizon_s.
    A sample is valid while it lies inside the trajectory and in the same
    segment (no time gap) as t; after the first invalid one all are invalid.
    """
    t_ns = np.asarray(t_ns, np.int64)
    offs = np.round(np.arange(0.0, horizon_s + 1e-9, step_s) * 1e9).astype(np.int64)
    tq = (t_ns[:, None] + offs[None, :]).reshape(-1)
    st = trajectory.states_at(tq)
    F, H = len(t_ns), len(offs)
    xy = np.stack([st["x"], st["y"]], axis=-1).reshape(F, H, 2)
    valid = st["valid"].reshape(F, H)
    if len(trajectory):
        seg = trajectory.segment[np.clip(np.searchsorted(trajectory.t_ns, tq, "right") - 1, 0, len(trajectory) - 1)]
        seg = seg.reshape(F, H)
        valid &= seg == seg[:, :1]
    valid = np.cumprod(valid, axis=1).astype(bool)
    return xy, valid


def world_to_ego_xy(xy: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (F, H, 2) into the ego frames of F poses (x, y, yaw each (F,)) -> (F, H, 2)."""
    ego = SE2(np.asarray(x, float)[:, None], np.asarray(y, float)[:, None], np.asarray(yaw, float)[:, None])
    return ego.inverse().apply(xy)


def ego_to_world(xy: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """Ego-frame points (..., 2) of one pose -> world (..., 2)."""
    c, s = np.cos(yaw), np.sin(yaw)
    px, py = xy[..., 0], xy[..., 1]
    return np.stack([c * px - s * py + x, s * px + c * py + y], axis=-1)


def project_ego_ground(camera: Camera, mount: CameraMount, ego_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground points in the ego frame (..., 2) (z = 0) -> pixels (..., 2) and seen-mask (...)."""
    pts = np.concatenate([ego_xy, np.zeros(ego_xy.shape[:-1] + (1,))], axis=-1)
    cam = mount.T_cam_ego.apply(pts.reshape(-1, 3))
    uv, ok = camera.project_with_mask(cam)
    return uv.reshape(ego_xy.shape), ok.reshape(ego_xy.shape[:-1])


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous True runs of a 1-D mask as (start, stop) index pairs."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def with_origin(xy: np.ndarray) -> np.ndarray:
    """Ego-frame waypoints (..., T, 2) with the robot's position (0, 0) prepended -> (..., T + 1, 2)."""
    zero = np.zeros(xy.shape[:-2] + (1, 2), xy.dtype)
    return np.concatenate([zero, xy], axis=-2)


def densify(xy: np.ndarray, n: int = DENSIFY) -> np.ndarray:
    """A polyline (T, 2) with ``n - 1`` points inserted, evenly, in every interval -> ((T - 1) n + 1, 2)."""
    if len(xy) < 2:
        return xy
    s = np.linspace(0, len(xy) - 1, (len(xy) - 1) * n + 1)
    k = np.arange(len(xy))
    return np.column_stack([np.interp(s, k, xy[:, 0]), np.interp(s, k, xy[:, 1])])
