"""What the web UI shows of one open log, frame by frame, as plain arrays (no viser here).

:class:`LogScene` wraps a :class:`~mimic_viz.excerpt.LogExcerpt` of the whole
log and answers per frame ``i`` (0..F-1, the camera frames; a log without a
camera steps through its pose samples at :data:`POSE_STEP_S`):

- the ego pose in a *local* world frame whose origin is the log's first pose
  (the log's own world coordinates can be far from zero);
- the coloured point cloud in the *camera* frame (OpenCV, metres, float32),
  from the log's depth topic or a depth provider (:mod:`mimic_core.expansion.depth`),
  at most ``max_points`` pixels on a fixed pixel subset chosen once, made as the Rerun
  ``cloud`` layer makes it (:func:`~mimic_core.expansion.cloud.depth_points`);
- the camera image with the ground-truth future and the goal drawn over it;
- the ground-truth future, the goal, the predicted final modes (held
  :data:`~mimic_core.eval.hold.HOLD_S` after their sample, the viewers' one rule) and the labels, in the
  local frame;
- in a saved closed-loop drive (``/closed_loop/step``, :attr:`LogScene.closed_loop`): each policy
  step's final modes (the one followed as the best), its goal, the route and the outcome.

Decoded images and clouds are kept for the last :data:`CACHE_FRAMES` frames,
so scrubbing back and forth re-sends without recomputing.
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mimic_core.errors import MimicError
from mimic_core.eval.hold import HOLD_S, shown_one
from mimic_core.eval.mode_rank import best_mode
from mimic_core.io.frames import frame_rate_hz
from mimic_core.io.futures import densify, ego_to_world, project_ego_ground, true_runs, with_origin
from mimic_viz import style
from mimic_viz.closed_loop import is_closed_loop_log, read_drive
from mimic_viz.excerpt import FUTURE_MARKS_S, FUTURE_STEP_S, LogExcerpt, future_world, world_to_ego_xy

#: the time step of a log without a camera (its poses are shown at 5 Hz)
POSE_STEP_S = 0.2
#: frames whose decoded image and cloud are kept
CACHE_FRAMES = 48
#: points of the cloud at most (the benchmark's 65k)
MAX_POINTS = 65536
#: points farther than this from the camera are left out of the cloud, m
CLOUD_MAX_M = 30.0
#: the camera image in the panel is scaled to this width (small simulated logs are upscaled)
PANEL_IMAGE_WIDTH = 480


@dataclass(frozen=True)
class Pose:
    """An ego pose in the local world frame: x, y metres from the log's first pose, yaw rad."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Modes:
    """One sample's final modes from the robot, local world frame: paths (M, T + 1, 2), scores (M,), best index."""

    paths: np.ndarray
    scores: np.ndarray
    best: int
    sample_id: str


def _lru_get(cache: OrderedDict, key, make, size: int = CACHE_FRAMES):
    hit = cache.get(key)
    if hit is not None:
        cache.move_to_end(key)
        return hit
    value = make()
    cache[key] = value
    while len(cache) > size:
        cache.popitem(last=False)
    return value


class LogScene:
    """One open log prepared for the web UI (see the module docstring).

    ``log``: an open :class:`~mimic_core.io.Log` (the caller closes it);
    ``catalog``: a catalog path or DataFrame (or None); ``policy``: a
    :class:`~mimic_viz.predictions.PolicyData` (or None); ``depth``: a depth
    provider spec or object for logs without a depth topic (``auto``: the
    log's depth where it has one, else flat ground).
    """

    def __init__(self, log, catalog=None, policy=None, depth="auto", max_points: int = MAX_POINTS):
        from mimic_core.expansion.depth import make_provider

        self.log = log
        self.excerpt = LogExcerpt(log, catalog=catalog, policy=policy)
        self.provider = make_provider(depth)
        self.max_points = int(max_points)
        self._images: OrderedDict[int, np.ndarray] = OrderedDict()
        self._clouds: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._panel_images: OrderedDict[int, np.ndarray] = OrderedDict()
        self._display: OrderedDict[int, np.ndarray] = OrderedDict()
        self._others: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self._labels: OrderedDict[int, dict] = OrderedDict()
        tr = self.excerpt.trajectory
        ok = np.isfinite(tr.x) & np.isfinite(tr.y) if len(tr) else np.zeros(0, bool)
        #: the local frame's origin in the log's world frame (the first valid pose), metres
        self.origin = (float(tr.x[ok][0]), float(tr.y[ok][0])) if ok.any() else (0.0, 0.0)

    # -- time ------------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.log.name

    @property
    def has_camera(self) -> bool:
        return self.excerpt.has_camera and len(self.excerpt.frame_numbers) > 0

    @cached_property
    def t_ns(self) -> np.ndarray:
        """(F,) int64: the time of each frame."""
        if self.has_camera:
            return self.excerpt.frame_t_ns
        tr = self.excerpt.trajectory
        if not len(tr):
            return np.zeros(1, np.int64) + int(self.log.start_ns)
        return np.arange(int(tr.t_ns[0]), int(tr.t_ns[-1]) + 1, int(POSE_STEP_S * 1e9), dtype=np.int64)

    def __len__(self) -> int:
        return len(self.t_ns)

    @cached_property
    def frame_rate_hz(self) -> float:
        """Frames per second of the log's time (for playback at 1x)."""
        return frame_rate_hz(self.t_ns, 1.0 / POSE_STEP_S)

    def frame_number(self, i: int) -> int:
        """The log's camera frame number of frame ``i`` (-1 without a camera)."""
        return int(self.excerpt.frame_numbers[i]) if self.has_camera else -1

    def index_of_frame_number(self, number: int) -> int:
        """The frame index ``i`` of camera frame ``number`` (the nearest one)."""
        if not self.has_camera:
            return 0
        return int(np.clip(np.searchsorted(self.excerpt.frame_numbers, number), 0, len(self) - 1))

    def index_at(self, t_ns: int) -> int:
        """The frame shown at ``t_ns`` (the latest at or before it, the first before the first)."""
        return int(np.clip(np.searchsorted(self.t_ns, int(t_ns), "right") - 1, 0, len(self) - 1))

    def seconds(self, i: int) -> float:
        """Seconds of frame ``i`` from the log's first message."""
        return float(self.excerpt.seconds_from_start(self.t_ns[i]))

    # -- geometry --------------------------------------------------------------------------------
    @cached_property
    def _states(self) -> dict[str, np.ndarray]:
        return self.excerpt.frame_states if self.has_camera else self.excerpt.trajectory.states_at(self.t_ns)

    def local(self, xy: np.ndarray) -> np.ndarray:
        """World points (..., 2) of the log -> the local frame (..., 2) float64."""
        return np.asarray(xy, np.float64) - np.asarray(self.origin)

    def pose(self, i: int) -> Pose:
        s = self._states
        x, y, yaw = (float(s[k][i]) for k in ("x", "y", "yaw"))
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            return Pose(0.0, 0.0, 0.0)
        lx, ly = self.local(np.array([x, y]))
        return Pose(float(lx), float(ly), yaw)

    def speed(self, i: int) -> float:
        v = float(self._states["v"][i]) if "v" in self._states else float("nan")
        return v

    @cached_property
    def driven_path(self) -> np.ndarray:
        """(N, 2) the whole odometry path, local frame (non-finite samples left out)."""
        tr = self.excerpt.trajectory
        if not len(tr):
            return np.zeros((0, 2))
        xy = np.column_stack([tr.x, tr.y])
        return self.local(xy[np.isfinite(xy).all(1)])

    def future(self, i: int) -> np.ndarray:
        """(H, 2) the recorded path over the next 8 s from frame ``i``, local frame (its valid part)."""
        if self.has_camera:
            block = self.excerpt.future_of(i)
            j = i - block.lo
            return self.local(block.xy[j][block.valid[j]])

        xy, valid = future_world(self.excerpt.trajectory, self.t_ns[i : i + 1])
        return self.local(xy[0][valid[0]])

    # -- labels ----------------------------------------------------------------------------------
    def labels(self, i: int) -> dict:
        """The curated and true labels nearest frame ``i`` ({"curated": {...}, "truth": {...}}, keys where known)."""
        return _lru_get(self._labels, i, lambda: self.excerpt.labels_at(int(self.t_ns[i])), size=4096)

    def goal(self, i: int) -> np.ndarray | None:
        """(2,) the catalog's goal of the sample nearest frame ``i``, local frame, or None; in a closed-loop
        drive without one, the goal the policy step had (its current waypoint)."""
        lab = self.labels(i).get("curated", {})
        gx, gy = lab.get("goal_x"), lab.get("goal_y")
        if gx is None or gy is None or not (math.isfinite(gx) and math.isfinite(gy)):
            k = self.closed_loop_step(i)
            return None if k is None else self.local(self.closed_loop.goal_xy[k])
        return self.local(np.array([gx, gy]))

    # -- a closed-loop drive ---------------------------------------------------------------------
    @cached_property
    def closed_loop(self):
        """The log's :class:`~mimic_viz.closed_loop.ClosedLoopDrive` (its policy steps, route and outcome) when it
        is a saved closed-loop drive (``mimic closed-loop --save-logs``), else None."""
        if not is_closed_loop_log(self.log):
            return None
        return read_drive(self.log, scene=False)

    def closed_loop_step(self, i: int) -> int | None:
        """The closed-loop step shown at frame ``i`` (held :data:`~mimic_core.eval.hold.HOLD_S`), or None."""
        drive = self.closed_loop
        return None if drive is None else drive.step_at(int(self.t_ns[i]), HOLD_S)

    def _closed_loop_modes(self, i: int) -> Modes | None:
        k = self.closed_loop_step(i)
        if k is None:
            return None
        drive = self.closed_loop
        paths = drive.modes_world(k)
        if not len(paths):
            return None
        return Modes(self.local(paths), np.asarray(drive.scores[k], np.float64), int(drive.chosen[k]), f"step {k}")

    @cached_property
    def route(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A closed-loop drive's route: its polyline (K, 2) and waypoints (W, 2), local frame; else None."""
        drive = self.closed_loop
        if drive is None or len(drive.polyline) < 2:
            return None
        return self.local(drive.polyline), self.local(drive.waypoints)

    # -- the policy ------------------------------------------------------------------------------
    @property
    def policy(self):
        """This log's :class:`~mimic_viz.predictions.LogPolicy`, or None."""
        return self.excerpt.policy

    def sample_row(self, i: int) -> int | None:
        """The index into :attr:`policy`'s samples of the sample shown at frame ``i`` (held
        :data:`~mimic_core.eval.hold.HOLD_S`: :func:`~mimic_core.eval.hold.shown_at`), or None."""
        lp = self.policy
        return None if lp is None else shown_one(lp.t_ns, int(self.t_ns[i]))

    def modes(self, i: int) -> Modes | None:
        """The final modes shown at frame ``i`` (from the robot at the sample's time, local frame), or None.

        From the policy's predictions where they are given, else, in a closed-loop drive, the policy step's
        (``best``: the mode the controller followed)."""
        lp = self.policy
        if (lp is None or lp.final is None) and self.closed_loop is not None:
            return self._closed_loop_modes(i)
        j = self.sample_row(i)
        if j is None or lp.final is None:
            return None
        f = lp.final
        slots = np.flatnonzero(f.mask[j])
        if not len(slots):
            return None
        st = self.excerpt.trajectory.states_at(np.array([lp.t_ns[j]], np.int64))
        if not st["valid"][0]:
            return None
        ego = with_origin(f.traj[j, slots, :, :2].astype(np.float64))
        world = ego_to_world(ego, float(st["x"][0]), float(st["y"][0]), float(st["yaw"][0]))
        scores = f.score[j, slots].astype(np.float64)
        return Modes(self.local(world), scores, best_mode(scores), str(lp.sample_id[j]))

    def errors(self, i: int) -> dict | None:
        """The per-sample errors of the sample shown at frame ``i`` (the latest at or before it, held
        :data:`~mimic_core.eval.hold.HOLD_S`; a row of the errors table, with or without predictions), or None."""
        t, rows = self._error_rows
        j = shown_one(t, int(self.t_ns[i]))
        return None if j is None else rows[j]

    @cached_property
    def _error_rows(self) -> tuple[np.ndarray, list[dict]]:
        """This log's per-sample errors: times (E,) int64 sorted, and the rows."""
        lp = self.policy
        if lp is None or lp.errors is None or not lp.errors.height:
            return np.zeros(0, np.int64), []
        return lp.errors["t_ns"].to_numpy().astype(np.int64), lp.errors.to_dicts()

    @property
    def anchors(self) -> dict | None:
        """{head: (K, T, 3)} ego-frame anchors, or None."""
        lp = self.policy
        return None if lp is None else lp.anchors

    # -- camera ----------------------------------------------------------------------------------
    @cached_property
    def camera_fov(self) -> tuple[float, float]:
        """(vertical field of view rad, aspect width / height) of the frustum drawn for the fisheye."""
        return _fov(self.excerpt.camera)

    @cached_property
    def other_cameras(self) -> list[str]:
        """The log's cameras other than the one shown (see ``Log.cameras``), each a frustum and an image."""
        return self.log.other_cameras if self.has_camera else []

    def other_fov(self, name: str) -> tuple[float, float]:
        """:attr:`camera_fov` of another camera ``name``."""
        return _fov(self.log.camera_of(name))

    def other_image(self, name: str, i: int) -> np.ndarray | None:
        """Another camera's frame nearest frame ``i``'s time at :data:`PANEL_IMAGE_WIDTH`, or None."""
        frames = self.log.frames_of(name)
        if not len(frames):
            return None
        k = int(frames.index_at(int(self.t_ns[i])))

        def make():
            import cv2

            try:
                rgb = frames.image(k)
            except Exception:  # noqa: BLE001 - a damaged frame shows nothing, the rest goes on
                return np.zeros((0, 0, 3), np.uint8)
            scale = PANEL_IMAGE_WIDTH / rgb.shape[1]
            size = (PANEL_IMAGE_WIDTH, int(round(rgb.shape[0] * scale)))
            return cv2.resize(rgb, size, interpolation=cv2.INTER_LINEAR if scale > 1 else cv2.INTER_AREA)

        img = _lru_get(self._others, (name, k), make)
        return img if img.size else None

    def image(self, i: int) -> np.ndarray | None:
        """(H, W, 3) uint8 RGB of frame ``i``, or None (no camera, or a frame that does not decode)."""
        if not self.has_camera:
            return None

        def make():
            try:
                return self.excerpt.frames.image(self.frame_number(i))
            except Exception:  # noqa: BLE001 - a damaged frame shows nothing, the rest goes on
                return np.zeros((0, 0, 3), np.uint8)

        img = _lru_get(self._images, i, make)
        return img if img.size else None

    @cached_property
    def _cloud_pixels(self) -> np.ndarray:
        """The pixel subset of the cloud: flat indices (P,), every step-th pixel for at most ``max_points``."""
        cam = self.excerpt.camera
        n = int(cam.width) * int(cam.height)
        return np.arange(0, n, max(1, math.ceil(n / max(1, self.max_points))))

    def cloud(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``i``'s coloured cloud in the camera frame: points (N, 3) float32 metres, colours (N, 3) uint8.

        Empty without a camera, or where the frame has no depth."""
        empty = (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8))
        if not self.has_camera:
            return empty

        def make():
            from mimic_core.expansion.cloud import depth_points

            rgb = self.image(i)
            if rgb is None:
                return empty
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    dm = self.provider(self.log, self.frame_number(i), rgb)
            except MimicError:
                return empty
            pts, kept = depth_points(dm.depth, self.excerpt.camera, self._cloud_pixels, max_m=CLOUD_MAX_M)
            return pts.astype(np.float32), rgb.reshape(-1, 3)[kept]

        return _lru_get(self._clouds, i, make)

    def display_image(self, i: int) -> np.ndarray | None:
        """Frame ``i`` scaled to :data:`PANEL_IMAGE_WIDTH` (small simulated logs are upscaled), or None."""
        rgb = self.image(i)
        if rgb is None:
            return None

        def make():
            import cv2

            scale = PANEL_IMAGE_WIDTH / rgb.shape[1]
            size = (PANEL_IMAGE_WIDTH, int(round(rgb.shape[0] * scale)))
            return cv2.resize(rgb, size, interpolation=cv2.INTER_LINEAR if scale > 1 else cv2.INTER_AREA)

        return _lru_get(self._display, i, make)

    def panel_image(self, i: int) -> np.ndarray | None:
        """:meth:`display_image` with the future (amber, horizon marks), the goal (cyan) and the predicted
        modes drawn over it; None without an image."""
        shown = self.display_image(i)
        if shown is None:
            return None
        return _lru_get(self._panel_images, i, lambda: self._draw_panel(i, shown.copy()))

    def _draw_panel(self, i: int, out: np.ndarray) -> np.ndarray:
        import cv2

        cam, mount = self.excerpt.camera, self.excerpt.mount
        scale = out.shape[1] / cam.width
        width = max(2, int(round(out.shape[1] / 240)))
        s = self._states
        pose = (float(s["x"][i]), float(s["y"][i]), float(s["yaw"][i]))
        modes = self.modes(i)
        if modes is not None:
            colors = style.mode_colors(modes.scores)
            order = [k for k in range(len(modes.scores)) if k != modes.best] + [modes.best]
            for k in order:
                ego = world_to_ego_xy((modes.paths[k] + np.asarray(self.origin))[None], *(np.array([v]) for v in pose))[
                    0
                ]
                draw_ground_line(out, cam, mount, ego, scale, colors[k].rgb, width + (1 if k == modes.best else 0))
        block = self.excerpt.future_of(i)  # the futures of the frames around i, made once
        uv, seen = block.uv[i - block.lo], block.seen[i - block.lo]
        for a, b in true_runs(seen):
            if b - a >= 2:
                pts = np.round(uv[a:b] * scale).astype(np.int32)
                cv2.polylines(out, [pts], False, style.BLACK.rgb, width + 2, cv2.LINE_AA)
                cv2.polylines(out, [pts], False, style.TRUTH.rgb, width, cv2.LINE_AA)
        for m in FUTURE_MARKS_S:
            j = int(round(m / FUTURE_STEP_S))
            if j < len(seen) and seen[j]:
                c = tuple(int(v) for v in np.round(uv[j] * scale))
                cv2.circle(out, c, width + 2, style.TRUTH.rgb, -1, cv2.LINE_AA)
                cv2.putText(
                    out, f"{m:g}s", (c[0] + 6, c[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, style.WHITE.rgb, 1, cv2.LINE_AA
                )
        goal = self.goal(i)
        if goal is not None:
            ego = world_to_ego_xy((goal + np.asarray(self.origin))[None, None], *(np.array([v]) for v in pose))[0]
            g, ok = project_ego_ground(cam, mount, ego)
            if ok[0]:
                c = tuple(int(v) for v in np.round(g[0] * scale))
                cv2.circle(out, c, width + 4, style.BLACK.rgb, -1, cv2.LINE_AA)
                cv2.circle(out, c, width + 3, style.GOAL.rgb, -1, cv2.LINE_AA)
        return out


def _fov(cam) -> tuple[float, float]:
    rays = cam.unproject(np.array([[cam.cx, 0.0]]))
    half_h = min(float(np.arctan2(abs(rays[0, 1]), rays[0, 2])), math.radians(80))
    return 2.0 * half_h, cam.width / cam.height


def draw_ground_line(out: np.ndarray, camera, mount, ego_xy: np.ndarray, scale: float, rgb, width: int) -> None:
    """Draw an ego-frame ground polyline (T, 2) into ``out``, an image of ``camera`` (on ``mount``) scaled by
    ``scale`` (a dark outline under it, so it reads on any background)."""
    import cv2

    uv, ok = project_ego_ground(camera, mount, densify(np.asarray(ego_xy, np.float64)))
    for a, b in true_runs(ok):
        if b - a >= 2:
            pts = np.round(uv[a:b] * scale).astype(np.int32)
            cv2.polylines(out, [pts], False, style.BLACK.rgb, width + 2, cv2.LINE_AA)
            cv2.polylines(out, [pts], False, tuple(int(v) for v in rgb), width, cv2.LINE_AA)


__all__ = ["CACHE_FRAMES", "HOLD_S", "MAX_POINTS", "LogScene", "Modes", "Pose", "draw_ground_line"]
