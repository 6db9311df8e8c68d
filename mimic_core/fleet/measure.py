"""Per-frame measurements of one log: motion, GPS, brightness and the scene seen in depth + semantics.

:func:`measure_log` gives one row per camera frame with the measured columns of
:data:`~mimic_core.fleet.schema.FRAME_COLUMNS` (everything but the log's
identity, the catalog's columns, the reader's warnings and the tags, which
:mod:`mimic_core.fleet.index` adds).

- Motion (every frame): the trajectory interpolated at the image times, the
  heading cleaned as curation cleans it (:func:`~mimic_core.curation.motion.estimate_motion`),
  speed signed (odometry's forward speed), acceleration and heading change
  from it, distance driven within segments.
- GPS (every frame): the reported 1-sigma of the fix in force, and the change
  over 1 s of the GPS-minus-odometry residual (a jump moves it by metres, the
  slow drift of noise and odometry by decimetres).
- Brightness (every frame): mean luma of the JPEG decoded at 1/8 scale
  (libjpeg scales in the DCT, a few times cheaper than a full decode), and of
  its top quarter (mostly sky: what tells night from dusk, when street lamps
  and lit windows keep the whole image's mean up).
- Scene (every ``1 / scene_hz`` seconds, where the log has depth and
  semantic images): pixels become points in the robot's base frame through
  the camera model's rays (:func:`~mimic_core.expansion.depth.pixel_rays`,
  :func:`~mimic_core.expansion.cloud.ray_points`) and the mount; the frames in
  between take the nearest measured frame's values; the static distances
  (crosswalk, curb, obstacle ahead) are the latest measurement's, shortened by
  the distance driven since, and a static thing no longer seen is carried the
  same way if it was within ``carry_m`` ahead when last seen (it has left the
  view below the image: the camera sees the ground only from about 0.8 m
  ahead) and the heading has not turned by 25 degrees.

The corridor is the straight band ahead of the robot, ``|y| <= corridor_half_m``
(0.45 m: the 0.7 m body plus a margin each side), from the robot's centre.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import polars as pl

from mimic_core.curation.motion import estimate_motion, turn_rate
from mimic_core.errors import ConfigError, FrameIndexError
from mimic_core.expansion.cloud import MIN_RAY_Z, ray_points
from mimic_core.expansion.depth import pixel_rays
from mimic_core.io.windows import WINDOW_S, TrajectoryWindows, continuing_turns
from mimic_core.semantics import CocoClass

if TYPE_CHECKING:
    from mimic_core.io.log import Log
    from mimic_core.io.trajectory import EgoTrajectory

_C = CocoClass
PERSON_IDS = (int(_C.ACTOR_PERSON), int(_C.ACTOR_RIDER))
GROUND_IDS = tuple(
    int(c)
    for c in (
        _C.GROUND_CURB,
        _C.GROUND_CROSSWALK,
        _C.GROUND_DRIVEWAY,
        _C.GROUND_NATURAL,
        _C.GROUND_SIDEWALK,
        _C.GROUND_ROAD,
        _C.GROUND_ROAD_GUTTER,
    )
)
#: ground a sidewalk robot may drive on
WALKABLE_IDS = (int(_C.GROUND_SIDEWALK), int(_C.GROUND_CROSSWALK), int(_C.GROUND_DRIVEWAY))
#: ground that means "in the street"
ROADWAY_IDS = (int(_C.GROUND_CROSSWALK), int(_C.GROUND_ROAD), int(_C.GROUND_ROAD_GUTTER))
#: what blocks the robot's way (besides people)
OBSTACLE_IDS = tuple(
    int(c)
    for c in (_C.OBJECT_TRAFFIC_LIGHT, _C.OBJECT_OBSTACLE, _C.OBJECT_FOD, _C.VEGETATION_OBSTACLE, _C.STATIC_STRUCTURE)
)


def _lut(ids: tuple[int, ...]) -> np.ndarray:
    """(256,) bool: which uint8 class ids are in ``ids`` (``lut[labels]`` is a fast ``isin``)."""
    t = np.zeros(256, bool)
    t[list(ids)] = True
    return t


_PERSON, _GROUND, _WALK, _ROADWAY, _OBST = (
    _lut(i) for i in (PERSON_IDS, GROUND_IDS, WALKABLE_IDS, ROADWAY_IDS, OBSTACLE_IDS)
)
_BLOCK = _lut(OBSTACLE_IDS + PERSON_IDS + (int(_C.ACTOR_VEHICLE),))

#: bump when how a column is measured changes without a change of :class:`MeasureConfig` (re-indexes every log)
MEASURE_VERSION = "6"

#: the motion and GPS columns, in order (:func:`_motion_at`; ``turn_rate`` from the whole log's frames, in
#: :func:`_motion_columns`)
MOTION_COLUMNS = (
    "x",
    "y",
    "yaw",
    "speed",
    "yaw_rate",
    "turn_rate",
    "accel",
    "curvature",
    "dist_m",
    "heading_change_deg",
    "gps_std_m",
    "gps_jump_m",
)

#: the columns :func:`measure_log` gives, in order
MEASURED_COLUMNS = (
    "t_ns",
    "frame",
    *MOTION_COLUMNS,
    "brightness",
    "sky_brightness",
    "scene",
    "person_ahead_m",
    "person_bearing_deg",
    "person_in_corridor",
    "person_cross_mps",
    "people_within_5m",
    "crosswalk_under",
    "crosswalk_ahead_m",
    "curb_ahead_m",
    "obstacle_ahead_m",
    "free_width_m",
)


@dataclass(frozen=True)
class MeasureConfig:
    """How frames are measured (part of the index's settings: changing it re-indexes every log).

    scene_hz: scene measurements per second (the frames between take the nearest one's values);
    max_pixels: depth/semantic pixels used per frame (a larger image is strided to about this many);
    corridor_half_m: half width of the corridor ahead; ahead_max_m: how far ahead crosswalks, curbs and
    people are looked for; obstacle_max_m: how far ahead obstacles are; body_height_m: obstacle points
    above this are overhead (branches, awnings), not in the way; step_m: a change of the ground's height
    in the corridor by more than this is a curb or ramp edge; carry_m: a static thing no longer seen stays
    measured (carried over the travel) if it was within this ahead when last seen; near_people_m: the radius of
    ``people_within_5m``; free_band_m: the band ahead whose walkable width is ``free_width_m``. An obstacle
    nearer than the camera (the mount's x: level with the camera, beside the robot) is no longer ahead.
    """

    scene_hz: float = 5.0
    max_pixels: int = 40_000
    corridor_half_m: float = 0.45
    ahead_max_m: float = 12.0
    obstacle_max_m: float = 6.0
    body_height_m: float = 1.2
    step_m: float = 0.08
    carry_m: float = 1.5
    near_people_m: float = 5.0
    free_band_m: tuple[float, float] = (2.0, 4.0)

    def __post_init__(self) -> None:
        if not (self.scene_hz > 0 and math.isfinite(self.scene_hz)):
            raise ConfigError(f"MeasureConfig: scene_hz must be > 0, got {self.scene_hz!r}")
        if self.max_pixels < 100:
            raise ConfigError(f"MeasureConfig: max_pixels must be >= 100, got {self.max_pixels!r}")
        a, b = self.free_band_m
        if not 0 <= a < b:
            raise ConfigError(f"MeasureConfig: free_band_m must be (near, far) with 0 <= near < far, got {(a, b)!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["free_band_m"] = list(self.free_band_m)
        return d


# -- one frame's scene --------------------------------------------------------------------------------------------

#: scene values of one measured frame (NaN: nothing seen); internal columns start with "_"
_SCENE_KEYS = (
    "person_ahead_m",
    "person_bearing_deg",
    "person_in_corridor",
    "_person_x",
    "_person_y",
    "people_within_5m",
    "_road_strip",
    "_strip_x",
    "crosswalk_ahead_m",
    "curb_ahead_m",
    "obstacle_ahead_m",
    "free_width_m",
)


def _cluster_ids(px: np.ndarray, py: np.ndarray, cell: float = 0.3, reach: float = 15.0):
    """The person points' clusters on the ground: cells of ``cell`` m, 8-connected. Returns the indices of
    the points within ``reach`` (M,) and their cluster label (M,)."""
    keep = (np.abs(px) < reach) & (np.abs(py) < reach)
    idx = np.flatnonzero(keep)
    if not len(idx):
        return idx, np.zeros(0, np.int32)
    n = int(2 * reach / cell) + 1
    ix = ((px[idx] + reach) / cell).astype(np.int32)
    iy = ((py[idx] + reach) / cell).astype(np.int32)
    grid = np.zeros((n, n), np.uint8)
    grid[iy, ix] = 1
    _, lab = cv2.connectedComponents(grid, connectivity=8)
    return idx, lab[iy, ix]


def _clusters(px: np.ndarray, py: np.ndarray, cell: float = 0.3, reach: float = 15.0, ids=None):
    """People from their points' ground positions (M,) x, y: cells of ``cell`` m, 8-connected, are one
    person. Returns per cluster (K,): nearest point's index, point count, centroid x, centroid y.
    ``ids``: :func:`_cluster_ids` of the same points, where the caller has them already."""
    idx, lbl = _cluster_ids(px, py, cell, reach) if ids is None else ids
    if not len(idx):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    d = np.hypot(px[idx], py[idx])
    order = np.lexsort((d, lbl))
    lbl_s = lbl[order]
    starts = np.flatnonzero(np.concatenate([[True], lbl_s[1:] != lbl_s[:-1]]))
    counts = np.diff(np.concatenate([starts, [len(lbl_s)]]))
    nearest = idx[order[starts]]
    cx = np.add.reduceat(px[idx][order], starts) / counts
    cy = np.add.reduceat(py[idx][order], starts) / counts
    return nearest, counts, cx, cy


def _count_people(px: np.ndarray, py: np.ndarray, pz: np.ndarray, near_m: float, ids=None) -> int:
    """How many people the person points (M,) x, y, z show within ``near_m`` (to their nearest point). A
    cluster of :func:`_clusters` (at least 2 points) is one person or several standing close together: it
    is peeled nearest first, each piece the points within :data:`PERSON_REACH_M` of the nearest point left
    (one body's width); a piece after the cluster's first counts as another person where it has a chest or
    head of its own (2 points or more at :data:`PERSON_CHEST_Z_M` or higher), not only the far leg, hip or
    arm of the one before. ``ids``: :func:`_cluster_ids` of the same points (default cell and reach), where
    the caller has them already."""
    idx, lbl = _cluster_ids(px, py) if ids is None else ids
    if not len(idx):
        return 0
    d = np.hypot(px[idx], py[idx])
    n = 0
    for c in np.flatnonzero(np.bincount(lbl[d <= near_m])):  # np.unique's labels, sorted, for less
        mem = np.flatnonzero(lbl == c)
        if len(mem) < 2:
            continue
        mem = mem[np.argsort(d[mem], kind="stable")]
        mx, my, mz = px[idx[mem]], py[idx[mem]], pz[idx[mem]]
        left = np.ones(len(mem), bool)
        counted = False
        while left.any():
            q = int(np.argmax(left))  # the nearest point left (mem is sorted by distance)
            if d[mem[q]] > near_m:
                break
            piece = left & (np.hypot(mx - mx[q], my - my[q]) <= PERSON_REACH_M)
            if piece.sum() >= 2 and (not counted or int(np.sum(piece & (mz >= PERSON_CHEST_Z_M))) >= 2):
                n += 1
                counted = True
            left &= ~piece
    return n


def run_width(walk: np.ndarray, blocked: np.ndarray, centre: int, bin_m: float, bridge: int = 1) -> float:
    """Width (m) of the run of free bins holding ``centre``: bins with walkable ground (``walk``; gaps of up to
    ``bridge`` bins where no ground was seen are closed) and nothing standing in them (``blocked``, never
    bridged: a pole one bin wide still splits the way). Where the centre is blocked (something on the
    robot's line), the wider of the runs beside it (each starting within 3 bins of the centre: the way
    round it); 0 if there is none."""
    walk = np.asarray(walk, bool)
    if bridge:
        k = np.ones((1, 2 * bridge + 1), np.uint8)
        walk = cv2.erode(cv2.dilate(walk.astype(np.uint8)[None, :], k), k)[0].astype(bool)
    ok = walk & ~np.asarray(blocked, bool)

    def run(c: int) -> int:
        lo = hi = c
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        while hi < len(ok) - 1 and ok[hi + 1]:
            hi += 1
        return hi - lo + 1

    if ok[centre]:
        return run(centre) * bin_m
    best = 0
    for side in (-1, 1):
        for d in range(1, 4):
            c = centre + side * d
            if 0 <= c < len(ok) and ok[c]:
                best = max(best, run(c))
                break
    return best * bin_m


#: curb-class ground counts as a curb met ahead within this of the robot's line (m): the band of the wheels
#: (where the audit's truth looks for steps of the ground); curb class farther out is a curb alongside
CURB_CLASS_HALF_M = 0.2
#: a person's points lie within this of their nearest point seen (m, on the ground): their body's width
PERSON_REACH_M = 0.45
#: a person whose centre is within this of the free-width band (m) stands in it (their body's radius)
PERSON_BAND_REACH_M = 0.2
#: a person's upper body (m above the robot's ground): where their position is taken from (the legs swing)
PERSON_UPPER_Z_M = 0.8
#: above anyone's hips (m above the ground): a piece of a cluster with points this high is a person's chest or head
PERSON_CHEST_Z_M = 1.0
#: the centroid of a body's visible surface lies this much nearer the camera than its axis (m): a 0.19 m
#: torso seen from one side, its points denser where it faces the camera (pi/4 of the radius)
PERSON_SURFACE_OFFSET_M = 0.15


def _person_centre(px: np.ndarray, py: np.ndarray, pz: np.ndarray, eye: tuple[float, float]) -> tuple[float, float]:
    """A person's ground position from the points seen of them (M,): the centroid of the upper body (all
    points where none is that high), moved away from the camera at ``eye`` by
    :data:`PERSON_SURFACE_OFFSET_M` (the camera sees the near side only: the bare centroid lags a person
    walking across by about that over their distance, 5-10 % of their speed at 2-3 m)."""
    up = pz >= PERSON_UPPER_Z_M
    if up.sum() >= 2:
        px, py = px[up], py[up]
    cx, cy = float(px.mean()), float(py.mean())
    dx, dy = cx - eye[0], cy - eye[1]
    r = math.hypot(dx, dy)
    if r > 1e-6:
        cx, cy = cx + PERSON_SURFACE_OFFSET_M * dx / r, cy + PERSON_SURFACE_OFFSET_M * dy / r
    return cx, cy


def measure_scene(
    points: np.ndarray, labels: np.ndarray, cfg: MeasureConfig | None = None, eye: tuple[float, float] = (0.0, 0.0)
) -> dict[str, Any]:
    """The scene values of one frame from its points in the robot's base frame.

    points: (N, 3) float base-frame metres (x forward, y left, z up from the ground under the robot),
    labels: (N,) uint8 class ids; eye: the camera's ground position (x, y) in the base frame. Returns
    :data:`_SCENE_KEYS` -> value (NaN where nothing was seen), and ``_people``: (K, 2) every person's
    position seen within ``ahead_max_m`` + 2 m.
    """
    cfg = cfg or MeasureConfig()
    # contiguous axes (free for frame_points' points): every pass below is over one of them
    x, y, z = (np.ascontiguousarray(points[:, i], np.float64) for i in range(3))
    out: dict[str, Any] = dict.fromkeys(_SCENE_KEYS, math.nan)
    half = cfg.corridor_half_m
    ahead = x > 0.0
    corridor = ahead & (np.abs(y) <= half)

    # people
    labels = np.asarray(labels, np.uint8)
    pidx = np.flatnonzero(np.take(_PERSON, labels))  # np.take: a LUT lookup faster than _PERSON[labels]
    out["people_within_5m"] = 0.0
    out["person_in_corridor"] = 0.0
    out["_people"] = np.zeros((0, 2))
    if len(pidx):
        px, py, pz = x[pidx], y[pidx], z[pidx]  # the person points (M,)
        ids = _cluster_ids(px, py)  # one clustering for the people and their count
        nearest, counts, cx, cy = _clusters(px, py, ids=ids)
        real = counts >= 2
        nearest, cx, cy = nearest[real], cx[real], cy[real]
        if len(nearest):
            dist = np.hypot(px[nearest], py[nearest])
            out["people_within_5m"] = float(_count_people(px, py, pz, cfg.near_people_m, ids=ids))
            # every person's position (what the nearest one's walking speed is tracked through)
            centres = np.column_stack([cx, cy])
            for k in range(len(nearest)):
                # the points within a body's reach of the cluster's nearest point: one person, where two
                # walking close together make one cluster
                q = nearest[k]
                mem = _member_mask(px, py, px[q], py[q], PERSON_REACH_M)[1]
                if mem.any():
                    centres[k] = _person_centre(px[mem], py[mem], pz[mem], eye)
            out["_people"] = centres[dist <= cfg.ahead_max_m + 2.0]
            fwd = np.flatnonzero(cx > 0.0)
            if len(fwd):
                j = fwd[np.argmin(dist[fwd])]
                if dist[j] <= cfg.ahead_max_m:
                    q = nearest[j]
                    out["person_ahead_m"] = float(dist[j])
                    out["person_bearing_deg"] = math.degrees(math.atan2(py[q], px[q]))
                    out["_person_x"], out["_person_y"] = float(centres[j, 0]), float(centres[j, 1])
                    # the cluster's own points: any inside the corridor?
                    _, lab_pts = _member_mask(px, py, cx[j], cy[j])
                    inside = lab_pts & (px > 0) & (np.abs(py) <= half)
                    out["person_in_corridor"] = float(inside.any())

    # the corridor's points, in their order (the ground and obstacle passes below look at these only)
    ci = np.flatnonzero(corridor)
    xc_, yc_, zc_, lc_ = x[ci], y[ci], z[ci], labels[ci]

    # ground
    gi = np.flatnonzero(np.take(_GROUND, lc_) & (xc_ <= cfg.ahead_max_m))
    if len(gi):
        lab_g = lc_[gi]
        xg, yg, zg = xc_[gi], yc_[gi], zc_[gi]
        xw = xg[lab_g == int(_C.GROUND_CROSSWALK)]
        if len(xw):
            out["crosswalk_ahead_m"] = float(xw.min())
        # the strip right ahead (the nearest 0.6 m of corridor ground seen): where the robot will be
        near = xg.min()
        strip = (xg <= near + 0.6) & (np.abs(yg) <= 0.35)
        if strip.any():
            out["_road_strip"] = np.count_nonzero(np.take(_ROADWAY, lab_g[strip])) / np.count_nonzero(strip)
            out["_strip_x"] = _median(xg[strip])
        # curbs and ramps: curb class where the wheels go (a curb alongside, in the corridor's outer edge, is
        # passed, not driven over), or a step in the ground's height along the corridor
        cand = [math.inf]
        xc = xg[(lab_g == int(_C.GROUND_CURB)) & (np.abs(yg) <= CURB_CLASS_HALF_M)]
        if len(xc):
            cand.append(float(xc.min()))
        # per lane of the corridor (three of 0.3 m): a curb edge the robot meets at a slant crosses one
        # wheel's lane well before the other's, and the corridor's mean height would smear its step
        bin_m = 0.2
        b = ((xg - near) / bin_m).astype(np.int64)
        nb = int(b.max()) + 1
        lane = np.minimum(((yg + half) / (2 * half / 3)).astype(np.int64), 2)  # >= 0: |yg| <= half
        # (3, nb) point counts and height sums per lane and bin, in one bincount each (each bin's sum adds
        # its points in their order, as a bincount per lane would)
        cell = lane * nb + b
        cnt = np.bincount(cell, minlength=3 * nb).reshape(3, nb)
        zmean = np.bincount(cell, weights=zg, minlength=3 * nb).reshape(3, nb) / np.maximum(cnt, 1)
        have = cnt >= 3  # bins with fewer points have no height
        for ln in range(3):
            hb = np.flatnonzero(have[ln])
            if len(hb) >= 2:
                zl = zmean[ln, hb]
                step = np.flatnonzero(np.abs(zl - zl[0]) > cfg.step_m)
                if len(step):
                    cand.append(float(near + hb[step[0]] * bin_m))
        if min(cand) < math.inf:
            out["curb_ahead_m"] = min(cand)

    # obstacles in the corridor
    is_o = np.take(_OBST, lc_) & (zc_ < cfg.body_height_m) & (xc_ <= cfg.obstacle_max_m)
    if is_o.any():
        out["obstacle_ahead_m"] = float(xc_[is_o].min())

    # free walkable width in the band ahead: 0.15 m lateral bins that have walkable ground and nothing
    # standing in them; the run round the robot's line
    a, b2 = cfg.free_band_m
    band = np.flatnonzero((x >= a) & (x <= b2) & (np.abs(y) <= 4.0))
    if len(band):
        bin_m = 0.15
        nbins = int(round(8.0 / bin_m))
        yb = np.minimum(((y[band] + 4.0) / bin_m).astype(np.int64), nbins - 1)  # >= 0: |y| <= 4
        lb = labels[band]
        walk = np.bincount(yb, weights=np.take(_WALK, lb), minlength=nbins) > 0
        block_pts = np.take(_BLOCK, lb) & (z[band] < cfg.body_height_m)
        blocked = np.bincount(yb, weights=block_pts, minlength=nbins) > 0
        # a person whose body reaches into the band blocks 0.25 m either side of their centre (the camera sees
        # only their near side: one standing at the band's near edge has no points in it)
        ppl = out["_people"]
        inb = (ppl[:, 0] >= a - PERSON_BAND_REACH_M) & (ppl[:, 0] <= b2 + PERSON_BAND_REACH_M)
        if inb.any():
            centres_y = -4.0 + (np.arange(nbins) + 0.5) * bin_m
            blocked |= (np.abs(centres_y[None, :] - ppl[inb, 1][:, None]) <= 0.25 + bin_m / 2).any(axis=0)
        out["free_width_m"] = run_width(walk, blocked, nbins // 2, bin_m)
    return out


def _median(a: np.ndarray) -> float:
    """``np.median`` of a non-empty 1-D float array without NaN, the same value (the middle one, or the mean of
    the two middle ones) at a fraction of its cost: numpy's checks and dispatch cost more than the
    partition on arrays of a few hundred values, once per measured frame."""
    n = len(a)
    h = n // 2
    if n % 2:
        return float(np.partition(a, h)[h])
    part = np.partition(a, (h - 1, h))
    return float((part[h - 1] + part[h]) / 2.0)


def _member_mask(px: np.ndarray, py: np.ndarray, cx: float, cy: float, reach: float = 0.8):
    """Points within ``reach`` of a cluster's centroid (the cluster's members, near enough)."""
    d = np.hypot(px - cx, py - cy)
    return d, d <= reach


# -- the log ------------------------------------------------------------------------------------------------------


@dataclass
class _Geometry:
    """What turns a frame's depth into base-frame points, worked out once per log (the camera and mount are
    fixed): per frame only a multiply-add is left.

    shape: the camera's (H, W); pix: (P,) flat indices into the (H, W) image of the pixels used (strided to
    about ``max_pixels``; rays with z under :data:`~mimic_core.expansion.cloud.MIN_RAY_Z` left out), or None
    where that is every pixel, in order (no gather needed); dirs: (3, P) float64, base-frame metres per metre
    of camera-z depth at each pixel (the mount's rotation of ``ray / ray_z``), one contiguous row per axis;
    t: (3,) the camera's position in the base frame (m).
    """

    shape: tuple[int, int]
    pix: np.ndarray | None
    dirs: np.ndarray
    t: np.ndarray


def _geometry(log: Log, cfg: MeasureConfig) -> _Geometry:
    cam = log.camera
    H, W = int(cam.height), int(cam.width)
    stride = max(1, math.ceil(math.sqrt(H * W / cfg.max_pixels)))
    rays = pixel_rays(cam)
    vv, uu = np.mgrid[0:H:stride, 0:W:stride]
    pix = (vv * W + uu).reshape(-1)
    r = rays.reshape(-1, 3)[pix]
    ok = r[:, 2] > MIN_RAY_Z
    T = log.mount.T_ego_cam
    R = np.asarray(T.rotation, np.float64)
    # a point at camera-z depth d is ray * d / ray_z (ray_points), then R p + t; R (ray / ray_z) is per pixel
    dirs = np.ascontiguousarray(R @ ray_points(r[ok], np.ones(int(ok.sum()))).T)
    pix = pix[ok]
    every = len(pix) == H * W  # stride 1 and no ray left out: pix is 0..H*W-1
    return _Geometry((H, W), None if every else pix, dirs, np.asarray(T.translation, np.float64))


def frame_points(depth: np.ndarray, semantic: np.ndarray, geo: _Geometry) -> tuple[np.ndarray, np.ndarray]:
    """A frame's points in the base frame (N, 3) and their labels (N,) from depth (H, W) camera-z metres
    (0 or NaN: unknown) and semantic (H, W) class ids, at the pixels of ``geo``.

    The points are the transpose of a (3, N) array: each axis (``points[:, 0]`` ...) is contiguous, which
    makes the many per-axis passes of :func:`measure_scene` cheaper than on the strided columns of (N, 3).
    """
    H, W = geo.shape
    if depth.shape[:2] != (H, W):
        depth = cv2.resize(np.ascontiguousarray(depth, np.float32), (W, H), interpolation=cv2.INTER_NEAREST)
    if semantic.shape[:2] != (H, W):
        semantic = cv2.resize(np.ascontiguousarray(semantic, np.uint8), (W, H), interpolation=cv2.INTER_NEAREST)
    d = np.asarray(depth, np.float32).reshape(-1)
    s = np.asarray(semantic).reshape(-1)
    if geo.pix is not None:
        d, s = d[geo.pix], s[geo.pix]
    with np.errstate(invalid="ignore"):
        ok = np.flatnonzero((d > 0) & (d < np.inf))  # known: finite and positive (NaN fails both)
    pts = np.take(geo.dirs, ok, axis=1)  # (3, N), a copy; several times faster than dirs[:, ok]
    pts *= d[ok]  # float32 depth widened to float64 in the multiply
    pts += geo.t[:, None]
    return pts.T, s[ok].astype(np.uint8, copy=False)


def _brightness(log: Log, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n,) mean luma 0..1 of every frame and (n,) of its top quarter (the sky, mostly); NaN where a frame
    does not read."""
    fr = log.frames
    out = np.full(n, np.nan)
    sky = np.full(n, np.nan)
    for k in range(n):
        try:
            enc = fr.encoded(k)
            g = cv2.imdecode(np.frombuffer(enc.data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8)
        except FrameIndexError:
            try:  # raw images: decoded whole
                g = cv2.cvtColor(fr.image(k), cv2.COLOR_RGB2GRAY)
            except FrameIndexError:
                continue
        if g is not None and g.size:
            # sums of uint8 pixels are exact in a double, so sum / count is np.mean's value, for less
            top = g[: max(1, g.shape[0] // 4)]
            out[k] = cv2.sumElems(g)[0] / g.size / 255.0
            sky[k] = cv2.sumElems(top)[0] / top.size / 255.0
    return out, sky


#: the semantic class of the sky
SKY_ID = int(_C.SKY)
_ERODE_3X3 = np.ones((3, 3), np.uint8)
#: a frame whose sky pixels (after a one-pixel erosion) are fewer than this share of the image has no sky measured
SKY_MIN_SHARE = 0.01


def _sky_luma(log: Log, k: int, semantic: np.ndarray) -> float:
    """Mean luma 0..1 of frame ``k``'s sky pixels (``semantic`` (H, W) class ids: :data:`SKY_ID`, eroded by
    a pixel so that the JPEG's blur of the sky's edge with what stands before it is left out); NaN where
    they are under :data:`SKY_MIN_SHARE` of the image or the image does not read. Images 320 pixels wide or
    more are decoded at half scale (libjpeg scales in the DCT)."""
    fr = log.frames
    try:
        enc = fr.encoded(k)
        flag = cv2.IMREAD_REDUCED_GRAYSCALE_2 if int(log.camera.width) >= 320 else cv2.IMREAD_GRAYSCALE
        g = cv2.imdecode(np.frombuffer(enc.data, np.uint8), flag)
    except FrameIndexError:
        try:  # raw images
            g = cv2.cvtColor(fr.image(k), cv2.COLOR_RGB2GRAY)
        except FrameIndexError:
            return math.nan
    if g is None or not g.size:
        return math.nan
    m = (np.asarray(semantic) == SKY_ID).astype(np.uint8)
    if m.shape != g.shape:
        m = cv2.resize(m, (g.shape[1], g.shape[0]), interpolation=cv2.INTER_NEAREST)
    m = cv2.erode(m, _ERODE_3X3).astype(bool)
    cnt = np.count_nonzero(m)
    if cnt / m.size < SKY_MIN_SHARE:
        return math.nan
    return int(g[m].sum(dtype=np.int64)) / cnt / 255.0  # the mean (an exact sum over the count), for less


def _nearest_index(t_all: np.ndarray, t_sub: np.ndarray) -> np.ndarray:
    """For each of ``t_all`` the index into (sorted) ``t_sub`` of the nearest time."""
    j = np.clip(np.searchsorted(t_sub, t_all), 1, max(len(t_sub) - 1, 1))
    if len(t_sub) == 1:
        return np.zeros(len(t_all), np.int64)
    left = t_sub[j - 1]
    right = t_sub[np.minimum(j, len(t_sub) - 1)]
    return np.where(np.abs(t_all - left) <= np.abs(right - t_all), j - 1, j)


def _motion_at(traj: EgoTrajectory, t_ns: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Motion and GPS columns at the frame times ``t_ns`` (M,) from a trajectory (of at least 2 poses) that
    covers them, the signed arc length (m) driven from its first pose (for carrying), and where the
    recorded heading turns while the robot stands (M,) bool."""
    n = len(t_ns)
    nan = np.full(n, np.nan)
    mo = estimate_motion(traj)
    base = traj.t_ns[0]
    ts = (traj.t_ns - base) / 1e9
    tq = (t_ns - base) / 1e9
    x, y = np.interp(tq, ts, traj.x), np.interp(tq, ts, traj.y)
    yaw = np.interp(tq, ts, mo.yaw)
    v_tr = np.where(np.isfinite(traj.v), traj.v, np.where(mo.reversing, -mo.speed, mo.speed))
    w_tr = np.where(np.isfinite(traj.w), traj.w, np.gradient(mo.yaw, ts) if len(ts) > 1 else 0.0)
    speed = np.interp(tq, ts, v_tr)
    yaw_rate = np.interp(tq, ts, w_tr)
    # acceleration: speed's slope over +-0.25 s
    v_lo, v_hi = np.interp(ts - 0.25, ts, v_tr), np.interp(ts + 0.25, ts, v_tr)
    span = np.interp(ts + 0.25, ts, ts) - np.interp(ts - 0.25, ts, ts)
    acc_tr = np.where(span > 1e-3, (v_hi - v_lo) / np.maximum(span, 1e-3), 0.0)
    accel = np.interp(tq, ts, acc_tr)
    with np.errstate(divide="ignore", invalid="ignore"):
        curvature = np.where(np.abs(speed) >= 0.2, yaw_rate / speed, np.nan)
    step = np.hypot(np.diff(traj.x), np.diff(traj.y))
    same = np.diff(traj.segment) == 0
    cum = np.concatenate([[0.0], np.cumsum(np.where(same & np.isfinite(step), step, 0.0))])
    dist = np.interp(tq, ts, cum)
    # signed arc (reversing counts backwards): what static things ahead are carried along
    sgn = np.sign(np.where(np.abs(v_tr[1:]) > 0.02, v_tr[1:], 1.0))
    arc_tr = np.concatenate([[0.0], np.cumsum(np.where(same & np.isfinite(step), step, 0.0) * sgn)])
    arc = np.interp(tq, ts, arc_tr)
    # heading change over the 4 s round the frame, counting rotation only while the robot moves (as curation's
    # behaviour classes do): a heading that turns while it stands is the spin-in-place quirk, not a corner
    dyaw = np.diff(mo.yaw, prepend=mo.yaw[0])
    dyaw[mo.stationary | np.r_[True, traj.segment[1:] != traj.segment[:-1]]] = 0.0
    turned = np.cumsum(dyaw)
    heading_change = np.degrees(np.interp(tq + 2.0, ts, turned) - np.interp(tq - 2.0, ts, turned))
    cols = {
        "x": x,
        "y": y,
        "yaw": yaw,
        "speed": speed,
        "yaw_rate": yaw_rate,
        "accel": accel,
        "curvature": curvature,
        "dist_m": dist,
        "heading_change_deg": heading_change,
    }
    # GPS: the fix in force (latest at or before the frame, within 1 s)
    ft = traj.fix_t_ns
    if len(ft) and not bool(traj.pose_from_gps[0]):
        j = np.searchsorted(ft, t_ns, "right") - 1
        ok = (j >= 0) & (t_ns - ft[np.maximum(j, 0)] <= 1_000_000_000)
        std = np.where(ok, traj.fix_std[np.maximum(j, 0)], np.nan)
        fts = (ft - base) / 1e9
        rx = traj.fix_e - np.interp(fts, ts, traj.x)
        ry = traj.fix_n - np.interp(fts, ts, traj.y)
        prev = np.searchsorted(ft, ft - 1_000_000_000, "left")
        jump = np.hypot(rx - rx[prev], ry - ry[prev])
        cols["gps_std_m"] = std
        cols["gps_jump_m"] = np.where(ok, jump[np.maximum(j, 0)], np.nan)
    else:
        cols["gps_std_m"] = nan.copy()
        cols["gps_jump_m"] = nan.copy()
    # a recorded heading that turns while the robot stands (spin quirk) is not the camera turning
    hold = np.interp(tq, ts, mo.spin.astype(float)) > 0.5
    return cols, arc, hold


def _motion_columns(log: Log, t_ns: np.ndarray, window_s: float = WINDOW_S) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Motion and GPS columns at the frame times (F,), the signed arc length (m) driven (for carrying),
    and ``_yaw_world``, the heading held through spins in place.

    The trajectory is read a window at a time (:class:`~mimic_core.io.windows.TrajectoryWindows`): each
    window's frames take its columns; the running sums (distance, arc) and the unwrapped heading of a
    window continue the window before at the last frame they share, so the columns are those of the
    whole trajectory.
    """
    n = len(t_ns)
    cols = {c: np.full(n, np.nan) for c in MOTION_COLUMNS}
    arc, hold = np.zeros(n), np.zeros(n, bool)
    windows = TrajectoryWindows(log, window_s)
    outline = windows.outline
    last: int | None = None  # the previous window's last frame
    for win in windows:
        idx = np.flatnonzero(win.holds(t_ns))
        if not len(idx) or len(win.trajectory) < 2:
            continue
        at = idx if last is None else np.r_[last, idx]  # that frame again: where this window continues it
        c, a, h = _motion_at(win.trajectory, t_ns[at])
        if last is not None:
            same = outline.segment_at(t_ns[idx]) == outline.segment_at(t_ns[last : last + 1])[0]
            turns = continuing_turns(cols["yaw"][last], c["yaw"][0])
            c["yaw"] = c["yaw"] + np.where(np.r_[True, same], turns, 0.0)
            c["dist_m"] = c["dist_m"] + (cols["dist_m"][last] - c["dist_m"][0])
            a = a + (arc[last] - a[0])
            c, a, h = {k: v[1:] for k, v in c.items()}, a[1:], h[1:]
        for k, v in c.items():
            cols[k][idx] = v
        arc[idx], hold[idx] = a, h
        last = int(idx[-1])
    # from the whole log's frame columns, so a window's edges cannot change it
    if n:
        cols["turn_rate"] = turn_rate((t_ns - t_ns[0]) / 1e9, cols["yaw"], cols["yaw_rate"], outline.segment_at(t_ns))
    return cols | {"_yaw_world": _hold_where(cols["yaw"], hold)}, arc


def _hold_where(a: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """``a`` with each run where ``hold`` is true replaced by the value just before it."""
    idx = np.where(hold, 0, np.arange(len(a)))
    return a[np.maximum.accumulate(idx)]


def _carry(
    value: np.ndarray,
    seen_arc: np.ndarray,
    arc: np.ndarray,
    yaw: np.ndarray,
    seen_yaw: np.ndarray,
    fresh: np.ndarray,
    cfg: MeasureConfig,
) -> np.ndarray:
    """A static distance ahead (m) measured at arc ``seen_arc`` (NaN: not seen), carried to arc ``arc``:
    shortened by the travel since. Kept where it was seen in the latest measurement (``fresh``), or where it
    was within ``carry_m`` ahead when last seen (so it left the view below the image; one lost farther away
    left the corridor or was hidden), while the heading stayed within 25 degrees and the thing is not more
    than 0.5 m behind the robot's centre."""
    out = value - (arc - seen_arc)
    ok = np.isfinite(out) & (out >= -0.5) & (np.abs(yaw - seen_yaw) < math.radians(25.0))
    ok &= fresh | (value <= cfg.carry_m)
    return np.where(ok, out, np.nan)


def measure_log(log: Log, cfg: MeasureConfig | None = None, *, window_s: float = WINDOW_S) -> pl.DataFrame:
    """One row per camera frame of ``log`` with :data:`MEASURED_COLUMNS` (see the module docstring).

    ``log``: an open :class:`~mimic_core.io.log.Log` with a camera (else
    :class:`~mimic_core.errors.NoCameraError`); its trajectory is read ``window_s`` seconds at a time.
    """
    cfg = cfg or MeasureConfig()
    fr = log.frames
    t_ns = np.asarray(fr.t_ns, np.int64)
    n = len(t_ns)
    cols, arc = _motion_columns(log, t_ns, window_s)
    yaw_world = cols.pop("_yaw_world", cols["yaw"])
    cols["brightness"], cols["sky_brightness"] = _brightness(log, n)
    scene = _scene_columns(log, t_ns, arc, cols, yaw_world, cfg)
    df = pl.DataFrame(
        {
            "t_ns": t_ns,
            "frame": np.arange(n, dtype=np.int64),
            **{k: pl.Series(k, v, dtype=pl.Float64, nan_to_null=True) for k, v in cols.items()},
        }
    )
    return df.with_columns(**scene).select(MEASURED_COLUMNS)


def scene_frames(t_ns: np.ndarray, scene_hz: float) -> np.ndarray:
    """Indices of the frames the scene is measured at: one per period of ``scene_hz``, the first at or after
    each period's start. ``t_ns`` (N,) ascending."""
    if not len(t_ns):
        return np.zeros(0, np.int64)
    slots = (t_ns - t_ns[0]) // int(1e9 / scene_hz)
    return np.flatnonzero(np.concatenate([[True], slots[1:] != slots[:-1]]))


def _scene_columns(
    log: Log, t_ns: np.ndarray, arc: np.ndarray, cols: dict, yaw_world: np.ndarray, cfg: MeasureConfig
) -> dict[str, pl.Series]:
    n = len(t_ns)
    fr = log.frames
    chans = [log.role_channel(r) for r in ("depth", "semantic")]
    has = all(ch is not None and ch.decodable for ch in chans)
    # per measured frame: the scene's values as columns (an hour at 5 Hz is 18 000 measurements: kept as
    # dicts of Python floats they would be some 30 MB), the people seen (K, 2) and the sky's luma
    picked: list[int] = []
    people: list[np.ndarray] = []
    values: dict[str, np.ndarray] = {}
    if has and n:
        first = scene_frames(t_ns, cfg.scene_hz)
        values = {key: np.full(len(first), np.nan) for key in (*_SCENE_KEYS, "_sky")}
        geo = _geometry(log, cfg)
        for k in first:
            d = fr.depth(int(k))
            s = fr.semantic(int(k))
            if d is None or s is None:
                continue
            if d.ndim == 3:
                d = d[..., 0]
            if s.ndim == 3:
                s = s[..., 0]
            pts, lab = frame_points(d, s, geo)
            r = measure_scene(pts, lab, cfg, eye=(float(geo.t[0]), float(geo.t[1])))
            j = len(picked)
            for key in _SCENE_KEYS:
                values[key][j] = r[key]
            values["_sky"][j] = _sky_luma(log, int(k), s)
            people.append(np.asarray(r["_people"], np.float64).reshape(-1, 2))
            picked.append(int(k))
    f64 = {k: pl.Series(k, [None] * n, dtype=pl.Float64) for k in ("person_ahead_m", "person_bearing_deg")}
    if not picked:
        out = {
            "scene": pl.Series("scene", [False] * n, dtype=pl.Boolean),
            **f64,
            "person_in_corridor": pl.Series([None] * n, dtype=pl.Boolean),
            "person_cross_mps": pl.Series([None] * n, dtype=pl.Float64),
            "people_within_5m": pl.Series([None] * n, dtype=pl.Int32),
            "crosswalk_under": pl.Series([None] * n, dtype=pl.Boolean),
        }
        for c in ("crosswalk_ahead_m", "curb_ahead_m", "obstacle_ahead_m", "free_width_m"):
            out[c] = pl.Series([None] * n, dtype=pl.Float64)
        return out
    k_m = np.array(picked)
    m = {key: v[: len(picked)] for key, v in values.items()}
    near = _nearest_index(t_ns, t_ns[k_m])  # the measured frame each frame takes its values from
    yaw = cols["yaw"]
    # people: the nearest measurement's, and the nearest person's speed across the robot's heading
    px_w, py_w = _to_world(m["_person_x"], m["_person_y"], cols["x"][k_m], cols["y"][k_m], yaw_world[k_m])
    # every person seen, in the world: all measurements' at once (each person with their measurement's pose)
    seen = np.concatenate(people)
    at = np.repeat(k_m, [len(p) for p in people])
    seen_w = np.column_stack(_to_world(seen[:, 0], seen[:, 1], cols["x"][at], cols["y"][at], yaw_world[at]))
    people_w = np.split(seen_w, np.cumsum([len(p) for p in people])[:-1])
    cross = _crossing_speed(t_ns[k_m], px_w, py_w, yaw_world[k_m], people_w)
    # static things ahead: carried over the travel since they were seen
    carried = {}
    prev = np.clip(np.searchsorted(t_ns[k_m], t_ns, "right") - 1, 0, len(k_m) - 1)  # latest measurement
    for key in ("crosswalk_ahead_m", "curb_ahead_m", "obstacle_ahead_m"):
        lm = _last_seen(m[key])[prev]  # the latest sighting at or before each frame
        v = np.where(lm >= 0, m[key][np.maximum(lm, 0)], np.nan)
        at = k_m[np.maximum(lm, 0)]
        dist = _carry(v, arc[at], arc, yaw, yaw[at], lm == prev, cfg)
        # a thing that left the view below the image stays carried while a farther one is seen
        ln = _last_seen(np.where(m[key] <= cfg.carry_m, m[key], np.nan))[prev]
        at_n = k_m[np.maximum(ln, 0)]
        v_n = np.where(ln >= 0, m[key][np.maximum(ln, 0)], np.nan)
        dist = np.fmin(dist, _carry(v_n, arc[at_n], arc, yaw, yaw[at_n], ln == prev, cfg))
        lim = cfg.obstacle_max_m if key == "obstacle_ahead_m" else cfg.ahead_max_m
        # an obstacle counts until it is level with the camera (beside the robot it is being passed, not ahead)
        low = float(log.mount.x) if key == "obstacle_ahead_m" else -math.inf
        carried[key] = np.where((dist <= lim) & (dist >= low), dist, np.nan)
    # on the road: the strip right ahead, as seen when the robot was a strip's distance behind
    under = _under(m["_road_strip"], m["_strip_x"], arc[k_m], arc)
    ppl = m["people_within_5m"][near]
    # the sky's brightness: of the sky's own pixels where the semantics show some (a wall or a canopy over the
    # image's top quarter darkens that by day), from the nearest measured frame that saw sky
    sky = m["_sky"]
    has_sky = np.flatnonzero(np.isfinite(sky))
    sky_cols = {}
    if len(has_sky):
        sky_cols["sky_brightness"] = pl.Series(sky[has_sky][_nearest_index(t_ns, t_ns[k_m[has_sky]])])
    out = {
        "scene": pl.Series("scene", np.ones(n, bool)),
        "person_ahead_m": pl.Series(m["person_ahead_m"][near], nan_to_null=True),
        "person_bearing_deg": pl.Series(m["person_bearing_deg"][near], nan_to_null=True),
        "person_in_corridor": pl.Series(m["person_in_corridor"][near] > 0.5),
        "person_cross_mps": pl.Series(cross[near], nan_to_null=True),
        "people_within_5m": pl.Series(np.nan_to_num(ppl).astype(np.int32)),
        "crosswalk_under": pl.Series(under),
        "crosswalk_ahead_m": pl.Series(carried["crosswalk_ahead_m"], nan_to_null=True),
        "curb_ahead_m": pl.Series(carried["curb_ahead_m"], nan_to_null=True),
        "obstacle_ahead_m": pl.Series(carried["obstacle_ahead_m"], nan_to_null=True),
        "free_width_m": pl.Series(m["free_width_m"][near], nan_to_null=True),
    }
    return out | sky_cols


def _to_world(px, py, x, y, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * px - s * py, y + s * px + c * py


def _track(people: list[np.ndarray], i: int, a: int, px: float, py: float, gate_m: float) -> tuple[float, float]:
    """The position in measurement ``a`` of the person at (px, py) in measurement ``i``: the person of
    ``people[a]`` nearest it, if within ``gate_m`` (NaN otherwise)."""
    if a == i or not len(people[a]):
        return math.nan, math.nan
    d = np.hypot(people[a][:, 0] - px, people[a][:, 1] - py)
    k = int(np.argmin(d))
    return (float(people[a][k, 0]), float(people[a][k, 1])) if d[k] <= gate_m else (math.nan, math.nan)


#: people walk slower than this (m/s): a faster step is another person
MAX_WALK_MPS = 2.2


def _crossing_speed(
    t_ns: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    yaw: np.ndarray,
    people: list[np.ndarray] | None = None,
    half_s: float = 0.4,
):
    """(M,) speed (m/s, left positive) of the nearest person ahead across the robot's heading, from their
    world positions ``half_s`` before, now and ``half_s`` after (the index is built offline, so the
    estimate needs no lag). The person is followed through every person seen (``people``: per measurement
    (K, 2) world positions; the nearest one then may change without losing the track): the one nearest
    their position within a walk's reach (:data:`MAX_WALK_MPS`). The mean of the two steps' speeds where
    both are found and agree within 0.8 m/s, the one step's where only one is found (the person just came
    into view or is leaving it); else NaN. Without ``people`` the nearest person's positions are taken
    as they are (a changed nearest person is caught by its step's speed)."""
    t = t_ns / 1e9
    n = len(t)
    j2 = np.searchsorted(t, t - half_s + 0.05, "left")  # the measurement about half_s before
    j1 = np.clip(np.searchsorted(t, t + half_s - 0.05, "right"), 0, n - 1)  # about half_s after
    c, s = -np.sin(yaw), np.cos(yaw)
    if people is None:
        ax, ay, bx, by = px[j1], py[j1], px[j2], py[j2]
    else:
        ax, ay, bx, by = (np.full(n, np.nan) for _ in range(4))
        for i in np.flatnonzero(np.isfinite(px) & np.isfinite(py)):
            for a, ox, oy in ((j1[i], ax, ay), (j2[i], bx, by)):
                ox[i], oy[i] = _track(people, int(i), int(a), px[i], py[i], MAX_WALK_MPS * abs(t[a] - t[i]) + 0.1)

    def step(qx, qy, rx, ry, dt):
        with np.errstate(invalid="ignore", divide="ignore"):
            vx, vy = (qx - rx) / dt, (qy - ry) / dt
            return c * vx + s * vy, np.hypot(vx, vy)

    dt1, dt2 = t[j1] - t, t - t[j2]
    lat1, sp1 = step(ax, ay, px, py, dt1)
    lat2, sp2 = step(px, py, bx, by, dt2)
    with np.errstate(invalid="ignore"):
        ok1 = (dt1 > 0.15) & (sp1 < MAX_WALK_MPS)
        ok2 = (dt2 > 0.15) & (sp2 < MAX_WALK_MPS)
        both = ok1 & ok2 & (np.abs(lat1 - lat2) <= 0.8)
    one = np.where(ok1 & ~ok2, lat1, np.where(ok2 & ~ok1, lat2, np.nan)) if people is not None else np.nan
    return np.where(both, (lat1 + lat2) / 2, one)


def _last_seen(v: np.ndarray) -> np.ndarray:
    """Index of the latest finite entry at or before each entry (-1: none yet)."""
    idx = np.where(np.isfinite(v), np.arange(len(v)), -1)
    return np.maximum.accumulate(idx) if len(idx) else idx


def _under(strip: np.ndarray, strip_x: np.ndarray, arc_m: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """(N,) bool: the ground under the robot is roadway (crosswalk, road, gutter), from the strip ahead
    of each measurement (roadway share ``strip`` at ``strip_x`` m ahead, measured at arc ``arc_m``) at the
    robot's furthest arc so far (a reversing robot keeps the ground where it turned back)."""
    ok = np.isfinite(strip) & np.isfinite(strip_x)
    if not ok.any():
        return np.zeros(len(arc), bool)
    pos = np.maximum.accumulate(np.maximum.accumulate(arc_m[ok]) + strip_x[ok])
    val = strip[ok] >= 0.5
    run = np.maximum.accumulate(arc)
    j = np.searchsorted(pos, run, "right") - 1
    return val[np.clip(j, 0, len(val) - 1)]


__all__ = [
    "GROUND_IDS",
    "MEASURED_COLUMNS",
    "MEASURE_VERSION",
    "OBSTACLE_IDS",
    "PERSON_IDS",
    "ROADWAY_IDS",
    "WALKABLE_IDS",
    "MeasureConfig",
    "frame_points",
    "run_width",
    "measure_log",
    "scene_frames",
    "measure_scene",
]
