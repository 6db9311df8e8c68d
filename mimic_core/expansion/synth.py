"""Synthesising the history views of a perturbed window from one log.

:class:`WindowSynth` holds an open log, its cleaned poses and a small cache
of per-frame point clouds. ``synth.perturb(t_ns, cfg)`` gives the perturbed
window (or raises :class:`~mimic_core.expansion.errors.WindowSkipped`);
``synth.render_history(perturbed)`` re-renders every history frame from its shifted
pose. Each history frame's target camera is its recorded camera moved by the
frame's offset in its own ego frame (lateral, longitudinal, heading), so the
re-rendering depends only on the offsets, never on the absolute pose
accuracy; neighbour frames fused for disocclusions do use the recorded poses.
The shifted camera stands on the ground under the shifted position: it moves
up or down by the step in the ground there (a curb), estimated from the depth
of the frames before it (:mod:`.ground`; the recorded height where they did
not see that ground).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from mimic_core.curation.config import CurationConfig
from mimic_core.curation.motion import estimate_motion
from mimic_core.curation.smoothing import window_times
from mimic_core.errors import ConfigError
from mimic_core.expansion.cloud import PointCloud, camera_poses, depth_edges, frame_cloud, fuse_neighbours
from mimic_core.expansion.depth import DepthProvider, make_provider
from mimic_core.expansion.errors import DepthError, WindowSkipped
from mimic_core.expansion.ground import GroundSamples
from mimic_core.expansion.perturb import PerturbConfig, Perturbed, perturb_within_limits, require_expandable
from mimic_core.expansion.vignette import Vignetting, estimate_vignetting
from mimic_core.expansion.warp import PaddedSource, View, already_seen, forward_warp, pad_source
from mimic_core.geometry import SE2, SE3, CameraMount

if TYPE_CHECKING:
    from mimic_core.io.log import Log


@dataclass(frozen=True)
class SynthConfig:
    """How views are synthesised.

    size: output (width, height) (the model's 256 x 256); fuse: neighbour
    camera-frame offsets whose clouds fill disocclusions (() = off);
    fill_radius: hole filling reach, output pixels; depth: provider spec
    (``auto``, ``log``, ``ground``, ``mono:PATH``); vignetting: ``auto`` (the lens's radial
    darkening, estimated from the log's own frames, :mod:`.vignette`, is undone in the sources
    and put back in each re-rendered view) or ``none``; ground: ``depth`` (a shifted camera
    stands on the ground under its shifted position, estimated from earlier frames' depth,
    :mod:`.ground`) or ``recorded`` (at the recorded height).
    """

    size: tuple[int, int] = (256, 256)
    fuse: tuple[int, ...] = (-8, -4, 4)
    fill_radius: int = 8
    depth: str = "auto"
    vignetting: str = "auto"
    ground: str = "depth"
    curation: CurationConfig = field(default_factory=CurationConfig)


#: vignetting estimates per log file (and depth provider): viewers make a WindowSynth per request
_VIGNETTING: dict[tuple, Vignetting] = {}


def _log_key(log: Log, provider_key: object) -> tuple | None:
    """(path, size, mtime, provider_key) of an open log's file, or None when it has no file."""
    try:
        st = Path(log.path).stat()
    except (OSError, TypeError, AttributeError):
        return None
    return (str(Path(log.path).resolve()), st.st_size, st.st_mtime_ns, provider_key)


def ego_offset_transform(mount: CameraMount, lat: float, lon: float, dyaw: float, dz: float = 0.0) -> SE3:
    """T_tgtcam_srccam for a camera whose robot moved by (lon, lat, dyaw) in its own ego frame and
    ``dz`` up (m)."""
    T_e_c = mount.T_ego_cam
    D = SE3.from_se2(SE2(lon, lat, dyaw), dz)
    return (D @ T_e_c).inverse() @ T_e_c


def resize_image(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The resize used for originals (area averaging), (H, W, 3) -> (size[1], size[0], 3)."""
    if (rgb.shape[1], rgb.shape[0]) == tuple(size):
        return rgb
    return cv2.resize(rgb, tuple(size), interpolation=cv2.INTER_AREA)


def resize_labels(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if (a.shape[1], a.shape[0]) == tuple(size):
        return a
    return cv2.resize(a, tuple(size), interpolation=cv2.INTER_NEAREST)


@dataclass
class Window:
    """A recorded window: t_ns (M,), poses (M, 3) x, y, yaw (de-flipped), z (M,), speed, flip, valid (M,)."""

    t_ns: np.ndarray
    poses: np.ndarray
    z: np.ndarray
    speed: np.ndarray
    flip: np.ndarray
    valid: np.ndarray


@dataclass
class SynthWindow:
    """A synthesised window: views (T_h,) of :class:`~mimic_core.expansion.warp.View`, frames (T_h,), originals."""

    perturbed: Perturbed
    frames: np.ndarray
    views: list[View]
    originals: list[np.ndarray]


class WindowSynth:
    """Synthesis over one open log (see the module docstring)."""

    def __init__(
        self, log: Log, cfg: SynthConfig | None = None, provider: DepthProvider | None = None, cache_frames: int = 24
    ):
        self.log = log
        self.cfg = cfg or SynthConfig()
        self.provider = provider if provider is not None else make_provider(self.cfg.depth)
        # what the depth comes from, for the per-log caches (a given provider: that object)
        self._provider_key = self.cfg.depth if provider is None else ("provider", id(provider))
        self.camera = log.camera
        self.mount = log.mount
        self.target_camera = self.camera.scaled(*self.cfg.size)
        self.traj = log.trajectory
        self.motion = estimate_motion(self.traj)
        self._clouds: OrderedDict[int, PointCloud] = OrderedDict()
        self._cloud_depth: dict[int, np.ndarray] = {}
        self._sources: OrderedDict[int, tuple[np.ndarray, np.ndarray, np.ndarray, PaddedSource]] = OrderedDict()
        self._footprints: OrderedDict[int, tuple] = OrderedDict()
        self._secondary: OrderedDict[int, PointCloud | None] = OrderedDict()
        self._cache_n = cache_frames
        self._vignetting: Vignetting | None = None
        if self.cfg.vignetting not in ("auto", "none"):
            raise ConfigError(f"SynthConfig: vignetting must be 'auto' or 'none', got {self.cfg.vignetting!r}")
        if self.cfg.ground not in ("depth", "recorded"):
            raise ConfigError(f"SynthConfig: ground must be 'depth' or 'recorded', got {self.cfg.ground!r}")
        self.ground = GroundSamples(self.camera, self.mount, self._depth_only, self._valid_pose, self._labels_only)

    @property
    def vignetting(self) -> Vignetting:
        """The log's lens vignetting (estimated once, on first use; none when ``cfg.vignetting`` is none)."""
        if self._vignetting is None:
            if self.cfg.vignetting == "none":
                self._vignetting = Vignetting.none()
            else:
                key = _log_key(self.log, self._provider_key)
                v = _VIGNETTING.get(key) if key is not None else None
                if v is None:
                    w = self.states(np.asarray(self.log.frames.t_ns, np.int64))
                    v = estimate_vignetting(self.log, self.provider, w.poses, w.z, w.valid & ~w.flip)
                    if key is not None:
                        if len(_VIGNETTING) > 64:
                            _VIGNETTING.clear()
                        _VIGNETTING[key] = v
                self._vignetting = v
        return self._vignetting

    # -- poses --------------------------------------------------------------------
    def states(self, t_ns: np.ndarray) -> Window:
        t_ns = np.asarray(t_ns, np.int64)
        st = self.traj.states_at(t_ns)
        ts = (t_ns - self.traj.t_ns[0]) / 1e9
        yaw = np.interp(ts, self.motion.t_s, self.motion.yaw)
        speed = np.interp(ts, self.motion.t_s, self.motion.speed)
        # a sample is corrupt if any trajectory sample within +-0.15 s around it is a detected flip
        flip_t = self.motion.t_s[self.motion.heading_flip]
        flip = np.zeros(len(ts), bool)
        if flip_t.size:
            j = np.searchsorted(flip_t, ts)
            near = np.minimum(
                np.abs(flip_t[np.clip(j, 0, flip_t.size - 1)] - ts),
                np.abs(flip_t[np.clip(j - 1, 0, flip_t.size - 1)] - ts),
            )
            flip = near < 0.15
        return Window(t_ns, np.column_stack([st["x"], st["y"], yaw]), st["z"], speed, flip, st["valid"])

    def window(self, t_ns: int) -> Window:
        return self.states(window_times(t_ns, self.cfg.curation))

    def frame_pose(self, k: int) -> SE3:
        w = self.states(np.array([self.log.frames.t_ns[k]]))
        return SE3.from_se2(SE2(*w.poses[0]), w.z[0])

    def _valid_pose(self, k: int) -> SE3 | None:
        """Frame ``k``'s T_world_ego, or None where its state is invalid or its heading corrupt."""
        w = self.states(np.array([self.log.frames.t_ns[k]]))
        if not w.valid[0] or w.flip[0]:
            return None
        return SE3.from_se2(SE2(*w.poses[0]), w.z[0])

    # -- ground under shifted poses ---------------------------------------------
    def _depth_only(self, k: int) -> np.ndarray | None:
        """Frame ``k``'s depth (camera z, log size): its cloud's where made, else the provider's; None if none."""
        d = self._cloud_depth.get(k)
        if d is not None:
            return d
        try:
            return self.provider(self.log, k, None).depth
        except DepthError:
            return None

    def _labels_only(self, k: int) -> np.ndarray | None:
        """Frame ``k``'s semantic labels (H, W) where the log has them (as :meth:`cloud` uses them), else None."""
        if self.log.role_channel("semantic") is None:
            return None
        try:
            return self.log.frames.semantic(k)
        except Exception:  # noqa: BLE001 - semantics are optional
            return None

    def ground_step(self, k: int, lat: float, lon: float) -> float:
        """How far (m) the ground under frame ``k``'s robot moved by (lon, lat) in its ego frame lies above the
        ground under it, as the frames of the lookback before it saw it (:mod:`.ground`); 0 where they did
        not see it, and with ``cfg.ground == 'recorded'``."""
        if self.cfg.ground == "recorded" or (abs(lat) < 1e-4 and abs(lon) < 1e-4):
            return 0.0
        f = self._footprints.get(k)
        if f is None:
            T = self._valid_pose(k)
            if T is None:
                f = (None, 0.0, 0.0, 0.0, 0.0)
            else:
                R, (x, y) = np.asarray(T.rotation), np.asarray(T.translation)[:2]
                # the ground up to a metre around (the shifts' reach): every window re-rendering frame k uses it
                f = (
                    self.ground.footprint(self._ground_sources(k, x, y), (x, y), float(T.translation[2]), 1.0),
                    float(x),
                    float(y),
                    float(R[0, 0]),
                    float(R[1, 0]),
                )
            self._footprints[k] = f
            while len(self._footprints) > 4 * self._cache_n:
                self._footprints.popitem(last=False)
        else:
            self._footprints.move_to_end(k)
        fp, x, y, c, s = f
        if fp is None:
            return 0.0
        return fp.step((x + c * lon - s * lat, y + s * lon + c * lat))

    def _ground_sources(self, k: int, x: float, y: float) -> list[int]:
        """The earlier frames that saw the ground around frame ``k``'s robot at (x, y): the latest
        ``frames`` of those every ``step_s`` back whose robot stood ``min_dist_m`` to ``max_dist_m`` away."""
        g = self.ground.cfg
        t0 = int(self.log.frames.t_ns[0])
        n = int(round(g.lookback_s / g.step_s))
        t = int(self.log.frames.t_ns[k]) - np.round(np.arange(1, n + 1) * g.step_s * 1e9).astype(np.int64)
        t = t[t >= t0]
        if not t.size:
            return []
        w = self.states(t)
        d = np.hypot(w.poses[:, 0] - x, w.poses[:, 1] - y)
        ok = w.valid & ~w.flip & (d >= g.min_dist_m) & (d <= g.max_dist_m)
        src: list[int] = []
        for tt in t[ok]:
            j = self.log.frames.index_at(int(tt))
            if j < k and j not in src:
                src.append(j)
                if len(src) == g.frames:
                    break
        return src

    # -- clouds -------------------------------------------------------------------
    def cloud(self, k: int) -> PointCloud:
        c = self._clouds.get(k)
        if c is not None:
            self._clouds.move_to_end(k)
            return c
        rgb = self.log.frames.image(k)
        dm = self.provider(self.log, k, rgb)
        sem = self._labels_only(k)
        if sem is not None and sem.shape != dm.depth.shape:
            sem = None
        if dm.depth.shape != rgb.shape[:2]:
            raise DepthError(f"{self.log.path}: frame {k} depth is {dm.depth.shape}, image {rgb.shape[:2]}")
        c = frame_cloud(self.vignetting.undo(rgb, self.camera), dm, self.camera, semantic=sem)
        self._clouds[k] = c
        self._cloud_depth[k] = dm.depth  # what the frame sees, for pruning its neighbours' clouds
        while len(self._clouds) > self._cache_n:
            old, _ = self._clouds.popitem(last=False)
            self._cloud_depth.pop(old, None)
        return c

    def _depth(self, k: int) -> np.ndarray | None:
        """Frame ``k``'s depth as its cloud was made (camera z, log size), or None."""
        self.cloud(k)
        return self._cloud_depth.get(k)

    def secondary(self, k: int) -> PointCloud | None:
        """The neighbour frames' clouds in frame ``k``'s camera frame (cached: it depends on ``k`` only, and
        consecutive windows and both signs of a shift re-render the same frames)."""
        if k in self._secondary:
            self._secondary.move_to_end(k)
            return self._secondary[k]
        n = len(self.log.frames)
        ks = [k + o for o in self.cfg.fuse if 0 <= k + o < n]
        sec = None
        if ks:
            T = camera_poses(self.frame_pose(k), self.mount)
            sec = fuse_neighbours(
                T, [(self._without_edges(j), camera_poses(self.frame_pose(j), self.mount)) for j in ks]
            )
            depth = self._depth(k)
            if depth is not None:
                sec = sec.select(~already_seen(sec, depth, self.camera))
        self._secondary[k] = sec
        while len(self._secondary) > self._cache_n:
            self._secondary.popitem(last=False)
        return sec

    def _without_edges(self, k: int) -> PointCloud:
        """Frame ``k``'s cloud less its depth-edge pixels (:func:`depth_edges`), for fusing into a neighbour."""
        c = self.cloud(k)
        depth = self._depth(k)
        if depth is None or len(c) != depth.size:  # not one point per pixel: nothing to match the mask to
            return c
        return c.select(~depth_edges(depth).reshape(-1))

    # -- windows ------------------------------------------------------------------
    def perturb(self, t_ns: int, pcfg: PerturbConfig) -> Perturbed:
        """The window at ``t_ns`` shifted by ``pcfg`` (the amplitude limited to what its path allows, see
        :func:`~mimic_core.expansion.perturb.perturb_within_limits`; ``p.alpha`` is the one used)."""
        w = self.window(t_ns)
        require_expandable(w.poses, w.speed, w.flip, w.valid, pcfg)
        p = perturb_within_limits(w.poses, self.cfg.curation.history_frames, pcfg)
        require_expandable(w.poses, w.speed, w.flip, w.valid, pcfg, p)
        p.t_ns = w.t_ns
        return p

    def history_frames(self, t_ns: np.ndarray) -> np.ndarray:
        return np.array([self.log.frames.index_at(int(t)) for t in t_ns], np.int64)

    def _source_entry(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, PaddedSource]:
        s = self._sources.get(k)
        if s is not None:
            self._sources.move_to_end(k)
            return s
        rgb = self.log.frames.image(k)
        img = resize_image(rgb, self.cfg.size)
        flat = self.vignetting.undo(img, self.target_camera)
        dep = resize_labels(self.provider(self.log, k, rgb).depth, self.cfg.size)
        s = (flat, dep, img, pad_source(flat, dep))
        self._sources[k] = s
        while len(self._sources) > self._cache_n:
            self._sources.popitem(last=False)
        return s

    def source(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``k`` as the output camera sees it: (image (H, W, 3) uint8, depth (H, W) camera z, 0 = unknown).

        The image is the resized original with the lens's vignetting undone; the depth the
        provider's (what the cloud was made from), nearest-resized. What re-rendered pixels take
        their colour from (``forward_warp``'s ``source``).
        """
        img, dep, _, _ = self._source_entry(k)
        return img, dep

    def resized_original(self, k: int) -> np.ndarray:
        """Frame ``k``'s image resized to the output size, as recorded: (H, W, 3) uint8 (cached)."""
        return self._source_entry(k)[2]

    def render_frame(self, k: int, lat: float, lon: float, dyaw: float, dz: float | None = None) -> View:
        """Camera frame ``k`` re-rendered with its robot moved by (lon, lat, dyaw) in its ego frame and
        ``dz`` up (m; None: onto the ground under the shifted position, :meth:`ground_step`)."""
        if dz is None:
            dz = self.ground_step(k, lat, lon)
        T = ego_offset_transform(self.mount, lat, lon, dyaw, dz)
        sec = self.secondary(k) if self.cfg.fuse else None
        v = forward_warp(
            self.cloud(k),
            T,
            self.target_camera,
            secondary=sec,
            fill_radius=self.cfg.fill_radius,
            source=self._source_entry(k)[3],
            source_camera=self.target_camera,
            grid=(int(self.camera.height), int(self.camera.width)),
        )
        v.image = self.vignetting.apply(v.image, self.target_camera)  # unfilled pixels stay black
        return v

    def original(self, k: int) -> View:
        """Frame ``k`` resized to the output size, as a view with no holes."""
        img = resize_image(self.log.frames.image(k), self.cfg.size)
        W, H = self.cfg.size
        z = np.zeros((H, W), bool)
        sem = None
        if self.log.role_channel("semantic") is not None:
            s = self.log.frames.semantic(k)
            sem = None if s is None else resize_labels(s, self.cfg.size)
        dep = None
        try:
            dm = self.provider(self.log, k, None)
            dep = resize_labels(dm.depth, self.cfg.size)
        except DepthError:
            dep = np.zeros((H, W), np.float32)
        return View(img, dep, z, z.copy(), sem)

    def render_history(self, p: Perturbed) -> SynthWindow:
        """Every history frame of ``p`` from its shifted pose (frames with zero offset are the originals)."""
        if p.t_ns is None:
            raise ValueError("render_history: the window has no times (WindowSynth.perturb gives them)")
        t = p.t_ns[: p.current + 1]
        frames = self.history_frames(t)
        views, originals = [], []
        for i, k in enumerate(frames):
            lat, lon, dyaw = float(p.lateral[i]), float(p.longitudinal[i]), float(p.yaw_offset[i])
            if abs(lat) < 1e-4 and abs(lon) < 1e-4 and abs(dyaw) < 1e-6:
                views.append(self.original(int(k)))
                originals.append(views[-1].image)
            else:
                views.append(self.render_frame(int(k), lat, lon, dyaw))
                originals.append(self.resized_original(int(k)))  # cached by render_frame
        return SynthWindow(p, frames, views, originals)


__all__ = [
    "SynthConfig",
    "SynthWindow",
    "Window",
    "WindowSynth",
    "WindowSkipped",
    "ego_offset_transform",
    "resize_image",
    "resize_labels",
]
