"""Score the index's tags against the simulator's truth: per tag, event-level precision and recall.

For a simulated log, :func:`truth_frames` recomputes every quantity a
checkable tag reads from what the simulator knows instead of what the log's
sensors show: the true pose, speed and yaw rate and the quirks of ``/sim/truth``
(:func:`~mimic_core.io.truth.read_truth`), the true positions of the people
(``Scene.pedestrian_states``; a person counts where the camera sees some of
their body: one of five body points in the image and not hidden by what the
rendered depth shows in front of it; for the count of people near, walkers
whose centres are within a body's radius of each other are one), the ground classes and heights of the scene's
raster (``Scene.ground_class``, ``Scene.ground_height``), its obstacles'
footprints and its lighting (``/sim/scene``). :func:`truth_conditions` applies
each tag's thresholds to them, and the truth events are formed exactly as the
tags' (same minimum duration and gap merge).

How an analyst reads a tag is by its events ("the robot crossed a street from
12:03:04 to 12:03:21"), so the score is event-level:

- precision: the share of the index's events that overlap a truth event of
  the same log (within :data:`TOLERANCE_S` either side);
- recall: the share of truth events that overlap an index event.

A threshold on a measured quantity cannot be scored sharply against the same
threshold on the true one: a person at 1.49 m by the truth and 1.52 m by the
depth image is neither a hit nor a miss worth counting. So each thresholded tag
has a band (:data:`MARGINS`, in the threshold's unit): precision is scored
against the truth with the band's loose edge (is the found event real within
the band?), recall against the truth with its strict edge (is every clear truth
event found?). Tags on quirks and lighting have no band.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.errors import MimicError
from mimic_core.fleet.events import events
from mimic_core.fleet.measure import OBSTACLE_IDS, PERSON_IDS, ROADWAY_IDS, WALKABLE_IDS, MeasureConfig, run_width
from mimic_core.fleet.store import part_path, read_manifest
from mimic_core.fleet.tags import TAGS, Tag
from mimic_core.io import Log, open_log
from mimic_core.io.truth import TRUTH_TOPIC, has_truth, read_truth
from mimic_core.sim.scene import MATERIAL_CLASS, Scene
from mimic_core.sim.simulate import SCENE_TOPIC, load_scene

#: events within this of each other (s) overlap
TOLERANCE_S = 1.0
#: tag -> the half width of its threshold band (in the threshold's unit; see the module docstring)
MARGINS = {
    "turn_left_at_corner": 5.0,
    "turn_right_at_corner": 5.0,
    "pedestrian_crossing_ahead": 0.1,
    "pedestrian_close": 0.15,
    "passing_obstacle": 0.25,
    "narrow_passage": 0.15,
    "curb_ramp": 0.15,
    "waiting": 0.35,
    "crowded": 0.5,
    "hard_brake": 0.1,
}
#: a person's body radius (m): the truth's distance to a person is to their centre less this
BODY_RADIUS_M = 0.19
#: points of a person's body the audit asks the camera about, ``(across the line of sight m, height as a share
#: of the person's)``, all inside the simulator's body (torso: radius 0.19 m from 0.47 to 0.83 of the height;
#: legs 0.1 m either side of the centre; head at 0.91, radius 0.11): the torso on a 7 x 5 grid, the head on
#: 3 x 3, each leg at four heights. A fisheye's image corner can cut a body diagonally and leave a sliver of
#: upper torso or a leg in view (legs and hips seen between the people in front show a person too), so a
#: few probes miss what the camera sees.
BODY_PROBES = (
    tuple((o, zf) for zf in np.linspace(0.5, 0.82, 5) for o in np.linspace(-0.18, 0.18, 7))
    + tuple((o, zf) for zf in (0.87, 0.91, 0.95) for o in (-0.08, 0.0, 0.08))
    + tuple((o, zf) for zf in (0.1, 0.2, 0.3, 0.4) for o in (-0.1, 0.1))
)
#: tag -> (the index's columns, the truth's columns) that :func:`audit_frames` shows for its missed and false
#: events (the median over the event's frames)
EVIDENCE: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "turn_left_at_corner": (("heading_change_deg", "speed"), ("heading_change_deg", "v")),
    "turn_right_at_corner": (("heading_change_deg", "speed"), ("heading_change_deg", "v")),
    "crossing_street": (("crosswalk_under",), ("roadway_under",)),
    "pedestrian_crossing_ahead": (
        ("person_ahead_m", "person_bearing_deg", "person_cross_mps"),
        ("person_m", "person_bearing_deg", "person_lat_mps", "person_lat_m"),
    ),
    "pedestrian_close": (("person_ahead_m",), ("person_m",)),
    "passing_obstacle": (("obstacle_ahead_m", "speed"), ("obstacle_m", "v")),
    "narrow_passage": (("free_width_m", "speed"), ("free_width_m", "v")),
    "curb_ramp": (("curb_ahead_m", "speed"), ("curb_m", "v")),
    "waiting": (("speed", "person_ahead_m", "person_bearing_deg"), ("v", "person_m", "person_lat_m")),
    "reversing": (("speed",), ("q_reversing",)),
    "spin_in_place": (("turn_rate", "speed"), ("q_spin",)),
    "gps_jump": (("gps_jump_m",), ("q_gps_jump",)),
    "night": (("sky_brightness",), ("night",)),
    "crowded": (("people_within_5m",), ("people_5m",)),
    "hard_brake": (("accel",), ("accel",)),
}


def _quirks(log: Log) -> pl.DataFrame:
    """t_ns and one Boolean column per quirk of the truth messages."""
    names = ("reversing", "spin_in_place", "gps_jump", "heading_flip", "parked")
    rows = []
    for ts, msg in log.messages(TRUTH_TOPIC):
        if isinstance(msg, dict):
            q = set(msg.get("quirks") or ())
            rows.append((int(msg.get("t_ns", ts)), *(n in q for n in names)))
    schema = {"t_ns": pl.Int64, **{n: pl.Boolean for n in names}}
    return pl.DataFrame(rows, schema=schema, orient="row").sort("t_ns")


def _obstacle_points(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points (P, 2) on the outline of every static solid of the scene, with their z range (P,), (P,)
    (world m) and whether they are a vehicle's (P,) (not an obstacle of
    :data:`~mimic_core.fleet.measure.OBSTACLE_IDS`, but in the way of the free width)."""
    pts, z0s, z1s = [], [], []
    vehicle = []
    for b, mat in zip(scene.boxes, scene.box_mat):
        x0, y0, z0, x1, y1, z1 = b
        nx, ny = max(int((x1 - x0) / 0.05), 1), max(int((y1 - y0) / 0.05), 1)
        xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
        ring = np.concatenate(
            [
                np.c_[xs, np.full_like(xs, y0)],
                np.c_[xs, np.full_like(xs, y1)],
                np.c_[np.full_like(ys, x0), ys],
                np.c_[np.full_like(ys, x1), ys],
            ]
        )
        pts.append(ring)
        z0s.append(np.full(len(ring), z0))
        z1s.append(np.full(len(ring), z1))
        vehicle.append(np.full(len(ring), int(MATERIAL_CLASS[mat]) not in OBSTACLE_IDS))
    ang = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    for (cx, cy, r, z0, z1), mat in zip(scene.cyls, scene.cyl_mat):
        ring = np.c_[cx + r * np.cos(ang), cy + r * np.sin(ang)]
        pts.append(ring)
        z0s.append(np.full(len(ring), z0))
        z1s.append(np.full(len(ring), z1))
        vehicle.append(np.full(len(ring), int(MATERIAL_CLASS[mat]) not in OBSTACLE_IDS))
    for (cx, cy, cz, r), mat in zip(scene.spheres, scene.sph_mat):
        ring = np.c_[cx + r * np.cos(ang), cy + r * np.sin(ang)]
        pts.append(ring)
        z0s.append(np.full(len(ring), cz - r))
        z1s.append(np.full(len(ring), cz + r))
        vehicle.append(np.full(len(ring), int(MATERIAL_CLASS[mat]) not in OBSTACLE_IDS))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0, bool)
    return np.concatenate(pts), np.concatenate(z0s), np.concatenate(z1s), np.concatenate(vehicle)


#: a body point is hidden where the rendered depth at its pixel is nearer than it by more than this (m)
OCCLUSION_M = 0.45


def _unoccluded(
    log: Log, t_ns: np.ndarray, probes: tuple[np.ndarray, np.ndarray, np.ndarray], seen: np.ndarray, cam
) -> np.ndarray:
    """(F, K) bool: the camera sees some of each person: of the body points ``probes`` (pixels (P, F, K, 2),
    camera depths (P, F, K), in the image (P, F, K); :data:`BODY_PROBES`), one in the image where the
    simulator's rendered depth (the frame nearest each time) is not nearer than the point by more than
    :data:`OCCLUSION_M` (nothing stands in front of it) and, where the log has semantics, the pixel shows a
    person (a wall or fence within the margin in front of someone walking along it hides them as well). All
    true where the log has no depth images."""
    out = np.ones(seen.shape, bool)
    ch = log.role_channel("depth")
    if ch is None or not ch.decodable or not seen.any():
        return out
    sem_ch = log.role_channel("semantic")
    has_sem = sem_ch is not None and sem_ch.decodable
    fr = log.frames
    ft = np.asarray(fr.t_ns, np.int64)
    if not len(ft):
        return out
    k_of = np.clip(np.searchsorted(ft, t_ns), 0, len(ft) - 1)
    prev = np.clip(k_of - 1, 0, len(ft) - 1)
    k_of = np.where(np.abs(ft[prev] - t_ns) < np.abs(ft[k_of] - t_ns), prev, k_of)
    puv, pz, pok = probes
    for f in np.flatnonzero(seen.any(axis=1)):
        try:
            d = fr.depth(int(k_of[f]))
            lab = fr.semantic(int(k_of[f])) if has_sem else None
        except MimicError:
            continue
        if d is None:
            continue
        d = np.asarray(d[..., 0] if d.ndim == 3 else d, np.float32)
        h, w = d.shape
        person = None
        if lab is not None:
            lab = np.asarray(lab[..., 0] if lab.ndim == 3 else lab)
            if lab.shape[:2] == (h, w):
                person = np.isin(lab, PERSON_IDS)
        ks = np.flatnonzero(seen[f])
        u = np.clip((puv[:, f, ks, 0] * w / cam.width).astype(np.int64), 0, w - 1)  # (P, k)
        v = np.clip((puv[:, f, ks, 1] * h / cam.height).astype(np.int64), 0, h - 1)
        dv = d[v, u]
        with np.errstate(invalid="ignore"):
            clear = ~np.isfinite(dv) | (dv <= 0) | (dv >= pz[:, f, ks] - OCCLUSION_M)
        if person is not None:
            clear &= person[v, u]
        out[f, ks] = (pok[:, f, ks] & clear).any(axis=0)
    return out


#: two people whose centres are nearer than this (m: one's centre inside the other's body) are one body to the
#: camera: the simulator lets walkers pass through each other
OVERLAP_M = BODY_RADIUS_M


def _overlapped(ex: np.ndarray, ey: np.ndarray, d: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(F, K) bool: the seen person overlaps a nearer seen person who counts (their centres within
    :data:`OVERLAP_M`; nearest first, so of a pile of overlapping walkers one counts). ``ex``, ``ey``: ego
    positions (F, K); ``d``: distances (F, K)."""
    F, K = seen.shape
    out = np.zeros((F, K), bool)
    if K < 2:
        return out
    order = np.argsort(np.where(seen, d, np.inf), axis=1, kind="stable")
    rows = np.arange(F)
    counted = np.zeros((F, K), bool)
    for r in range(K):
        i = order[:, r]
        ok = seen[rows, i]
        if not ok.any():
            break
        near = (np.hypot(ex - ex[rows, i][:, None], ey - ey[rows, i][:, None]) < OVERLAP_M) & counted
        dup = ok & near.any(axis=1)
        out[rows, i] = dup
        counted[rows, i] = ok & ~dup
    return out


def truth_frames(log: Log, t_ns: np.ndarray, cfg: MeasureConfig | None = None) -> pl.DataFrame | None:
    """The true quantities behind the checkable tags at the frame times ``t_ns`` (F,) of an open simulated
    ``log``; None when the log has no truth or scene."""
    cfg = cfg or MeasureConfig()
    if not has_truth(log) or SCENE_TOPIC not in {c.topic for c in log.channels}:
        return None
    truth = read_truth(log)
    if truth is None:
        return None
    scene = load_scene(log)
    t_ns = np.asarray(t_ns, np.int64)
    tr = truth.filter(pl.col("x").is_not_null())
    tt = tr["t_ns"].to_numpy()
    ts = (tt - tt[0]) / 1e9
    tq = (t_ns - tt[0]) / 1e9
    yaw_u = np.unwrap(tr["yaw"].to_numpy())
    X, Y = np.interp(tq, ts, tr["x"].to_numpy()), np.interp(tq, ts, tr["y"].to_numpy())
    Z = np.interp(tq, ts, tr["z"].fill_null(0.0).to_numpy())
    YAW = np.interp(tq, ts, yaw_u)
    V = np.interp(tq, ts, tr["v"].to_numpy())
    vv = tr["v"].to_numpy()
    acc = (np.interp(ts + 0.25, ts, vv) - np.interp(ts - 0.25, ts, vv)) / np.maximum(
        np.interp(ts + 0.25, ts, ts) - np.interp(ts - 0.25, ts, ts), 1e-3
    )
    heading = np.degrees(np.interp(tq + 2.0, ts, yaw_u) - np.interp(tq - 2.0, ts, yaw_u))
    q = _quirks(log)
    qj = np.clip(np.searchsorted(q["t_ns"].to_numpy(), t_ns), 0, max(len(q) - 1, 0))
    F = len(t_ns)
    c, s = np.cos(YAW), np.sin(YAW)

    def to_ego(px, py):  # world (F, K) -> ego (F, K)
        dx, dy = px - X[:, None], py - Y[:, None]
        return c[:, None] * dx + s[:, None] * dy, -s[:, None] * dx + c[:, None] * dy

    def to_world(ex, ey):  # ego (..., K) -> world, per frame
        return X[:, None] + c[:, None] * ex - s[:, None] * ey, Y[:, None] + s[:, None] * ex + c[:, None] * ey

    # people: the nearest seen ahead, and how many are seen near
    cam, mount = log.camera, log.mount
    peds = np.stack([scene.pedestrian_states(int(t)) for t in t_ns]) if scene.pedestrians else np.zeros((F, 0, 4))
    peds_next = np.stack([scene.pedestrian_states(int(t) + 100_000_000) for t in t_ns]) if scene.pedestrians else peds
    K = peds.shape[1]
    near_d = np.full(F, np.nan)
    near_lat = np.full(F, np.nan)
    near_cross = np.full(F, np.nan)
    near_bearing = np.full(F, np.nan)
    counts = {r: np.zeros(F, np.int64) for r in (4.5, 5.0, 5.5)}
    if K:
        ex, ey = to_ego(peds[..., 0], peds[..., 1])
        height = np.array([p.height for p in scene.pedestrians])
        gz = scene.ground_height(peds[..., 0], peds[..., 1]) - Z[:, None]
        T = mount.T_cam_ego
        r = np.hypot(ex, ey)
        sx, sy = -ey / np.maximum(r, 1e-6), ex / np.maximum(r, 1e-6)
        uv_l, z_l, ok_l = [], [], []
        for ox, zf in BODY_PROBES:  # across the line of sight, height as a share of the person's
            bq = np.stack([ex + ox * sx, ey + ox * sy, gz + zf * height[None, :]], -1).reshape(-1, 3)
            qc = bq @ np.asarray(T.rotation).T + np.asarray(T.translation)
            uv, inimg = cam.project_with_mask(qc)
            uv_l.append(np.asarray(uv).reshape(F, K, 2))
            z_l.append(qc[:, 2].reshape(F, K))
            ok_l.append(np.asarray(inimg, bool).reshape(F, K))
        probes = (np.stack(uv_l), np.stack(z_l), np.stack(ok_l))  # (P, F, K, 2), (P, F, K), (P, F, K)
        seen = np.asarray(probes[2].any(axis=0))  # some of the body in the image (not only the torso)
        seen &= _unoccluded(log, t_ns, probes, seen, cam)
        d = np.hypot(ex, ey) - BODY_RADIUS_M
        own = seen & ~_overlapped(ex, ey, d, seen)
        for r in counts:
            counts[r] = np.sum(own & (d <= r), axis=1)
        ahead = seen & (ex > 0)
        dd = np.where(ahead, d, np.inf)
        j = np.argmin(dd, axis=1)
        has = np.isfinite(dd[np.arange(F), j])
        near_d = np.where(has, dd[np.arange(F), j], np.nan)
        near_lat = np.where(has, ey[np.arange(F), j], np.nan)
        near_bearing = np.where(has, np.degrees(np.arctan2(ey[np.arange(F), j], ex[np.arange(F), j])), np.nan)
        vx = (peds_next[..., 0] - peds[..., 0]) / 0.1
        vy = (peds_next[..., 1] - peds[..., 1]) / 0.1
        lat_v = -s[:, None] * vx + c[:, None] * vy
        near_cross = np.where(has, lat_v[np.arange(F), j], np.nan)

    # obstacles in the corridor ahead, and what stands in the free-width band (points sorted by x: each frame
    # looks at the slice of them within 7 m in x)
    P, z0, z1, vehicle = _obstacle_points(scene)
    order = np.argsort(P[:, 0], kind="stable")
    P, z0, z1, vehicle = P[order], z0[order], z1[order], vehicle[order]
    obst = np.full(F, np.nan)
    a_band, b_band = cfg.free_band_m
    bin_m = 0.15
    nbins = int(round(8.0 / bin_m))
    blocked = np.zeros((F, nbins), bool)
    lo_i = np.searchsorted(P[:, 0], X - 7.0)
    hi_i = np.searchsorted(P[:, 0], X + 7.0)
    for f in range(F):
        sl = slice(lo_i[f], hi_i[f])
        dx, dy = P[sl, 0] - X[f], P[sl, 1] - Y[f]
        near = np.abs(dy) < 7.0
        if not near.any():
            continue
        dx, dy = dx[near], dy[near]
        ox, oy = c[f] * dx + s[f] * dy, -s[f] * dx + c[f] * dy
        low = (z0[sl][near] - Z[f] < cfg.body_height_m) & (z1[sl][near] - Z[f] > 0.0)
        m = low & ~vehicle[sl][near] & (ox >= float(mount.x)) & (np.abs(oy) <= cfg.corridor_half_m)
        m &= ox <= cfg.obstacle_max_m
        if m.any():
            obst[f] = float(ox[m].min())
        blk = low & (ox >= a_band) & (ox <= b_band) & (np.abs(oy) <= 4.0)
        if blk.any():
            blocked[f, np.clip(((oy[blk] + 4.0) / bin_m).astype(np.int64), 0, nbins - 1)] = True
    if K:  # people in the band block 0.25 m either side of them
        yb = -4.0 + (np.arange(nbins) + 0.5) * bin_m
        pk = seen & (ex >= a_band - 0.2) & (ex <= b_band + 0.2) & (np.abs(ey) <= 4.0)
        blocked |= (pk[:, :, None] & (np.abs(yb[None, None, :] - ey[:, :, None]) <= 0.25 + bin_m / 2)).any(axis=1)
    # free width: lateral bins of the band with walkable ground (the scene's raster) and nothing standing there
    yb = -4.0 + (np.arange(nbins) + 0.5) * bin_m
    xb = np.arange(a_band, b_band + 1e-9, 0.25)
    gx, gy = np.meshgrid(xb, yb, indexing="ij")
    gx, gy = gx.reshape(1, -1).repeat(F, 0), gy.reshape(1, -1).repeat(F, 0)
    wx, wy = to_world(gx, gy)
    walk = np.isin(scene.ground_class(wx, wy), WALKABLE_IDS).reshape(F, len(xb), nbins)
    walk_bins = np.any(walk, axis=1)
    free = np.array([run_width(walk_bins[f], blocked[f], nbins // 2, bin_m) for f in range(F)])
    # ground steps along the corridor, from 0.3 m behind the centre to 1.6 m ahead (nearest step's distance)
    xs = np.arange(-0.3, 1.6 + 1e-9, 0.05)
    lat = np.array([-0.2, 0.0, 0.2])
    gx, gy = np.meshgrid(xs, lat, indexing="ij")
    wx, wy = to_world(gx.reshape(1, -1).repeat(F, 0), gy.reshape(1, -1).repeat(F, 0))
    h = scene.ground_height(wx, wy).reshape(F, len(xs), len(lat))
    h_ref = scene.ground_height(X, Y)[:, None, None]
    stepped = (np.abs(h - h_ref) > 0.05).any(axis=2)
    first = np.argmax(stepped, axis=1)
    curb = np.where(stepped.any(axis=1), xs[first], np.nan)
    roadway = np.isin(scene.ground_class(X, Y), ROADWAY_IDS)
    return pl.DataFrame(
        {
            "t_ns": t_ns,
            "v": V,
            "accel": np.interp(tq, ts, acc),
            "heading_change_deg": heading,
            "roadway_under": roadway,
            "person_m": pl.Series(near_d, nan_to_null=True),
            "person_lat_m": pl.Series(near_lat, nan_to_null=True),
            "person_bearing_deg": pl.Series(near_bearing, nan_to_null=True),
            "person_lat_mps": pl.Series(near_cross, nan_to_null=True),
            "people_4_5m": counts[4.5],
            "people_5m": counts[5.0],
            "people_5_5m": counts[5.5],
            "obstacle_m": pl.Series(obst, nan_to_null=True),
            "curb_m": pl.Series(curb, nan_to_null=True),
            "free_width_m": free,
            "q_reversing": q["reversing"].to_numpy()[qj] if len(q) else np.zeros(F, bool),
            "q_spin": q["spin_in_place"].to_numpy()[qj] if len(q) else np.zeros(F, bool),
            "q_gps_jump": q["gps_jump"].to_numpy()[qj] if len(q) else np.zeros(F, bool),
            "night": np.full(F, scene.lighting == "night"),
        }
    )


def truth_conditions(tf: pl.DataFrame, edge: float) -> dict[str, pl.Expr]:
    """Per checkable tag, its truth over :func:`truth_frames`' columns; ``edge`` +1 is the band's loose
    edge (for precision), -1 its strict one (for recall), 0 the tag's own threshold."""
    c = pl.col

    def m(name: str) -> float:
        return edge * MARGINS.get(name, 0.0)

    lat = c("person_lat_m").abs()
    return {
        "turn_left_at_corner": (c("heading_change_deg") >= 45.0 - m("turn_left_at_corner")) & (c("v") >= 0.15),
        "turn_right_at_corner": (c("heading_change_deg") <= -45.0 + m("turn_right_at_corner")) & (c("v") >= 0.15),
        "crossing_street": c("roadway_under"),
        "pedestrian_crossing_ahead": (c("person_m") <= 6.0 + 5 * m("pedestrian_crossing_ahead"))
        & (c("person_lat_mps").abs() >= 0.5 - m("pedestrian_crossing_ahead"))
        & (lat <= 2.5 + 2.5 * m("pedestrian_crossing_ahead"))
        & (c("person_bearing_deg").abs() <= 50.0 + 50 * m("pedestrian_crossing_ahead")),
        "pedestrian_close": c("person_m") < 1.5 + m("pedestrian_close"),
        "passing_obstacle": (c("obstacle_m") <= 2.5 + m("passing_obstacle")) & (c("v") >= 0.2),
        "narrow_passage": (c("free_width_m") < 1.2 + m("narrow_passage")) & (c("v") >= 0.2),
        "curb_ramp": (c("curb_m") <= 1.0 + m("curb_ramp")) & (c("v") >= 0.1),
        "waiting": (c("v").abs() < 0.1) & (c("person_m") <= 4.0 + m("waiting")) & (lat <= 1.0 + 0.5 * m("waiting")),
        "reversing": c("q_reversing"),
        "spin_in_place": c("q_spin"),
        "gps_jump": c("q_gps_jump"),
        "night": c("night"),
        "crowded": c("people_5m" if edge == 0 else ("people_5_5m" if edge > 0 else "people_4_5m")) >= 3,
        "hard_brake": c("accel") <= -1.2 + m("hard_brake"),
    }


def _overlap_counts(a: pl.DataFrame, b: pl.DataFrame, tol_s: float) -> list[int]:
    """Per event of ``a``, how many events of ``b`` (same log) it overlaps within ``tol_s``."""
    if a.is_empty():
        return []
    tol = int(tol_s * 1e9)
    bs = b.select("log", "start_ns", "end_ns").to_dict(as_series=False) if not b.is_empty() else {}
    by_log: dict[str, list[tuple[int, int]]] = {}
    for lg, s0, e0 in zip(bs.get("log", ()), bs.get("start_ns", ()), bs.get("end_ns", ())):
        by_log.setdefault(lg, []).append((s0, e0))
    return [
        sum(s0 <= e1 + tol and e0 >= s1 - tol for s1, e1 in by_log.get(lg, ()))
        for lg, s0, e0 in a.select("log", "start_ns", "end_ns").iter_rows()
    ]


def _overlaps(a: pl.DataFrame, b: pl.DataFrame, tol_s: float) -> int:
    """How many events of ``a`` overlap one of ``b`` (same log) within ``tol_s``."""
    return sum(n > 0 for n in _overlap_counts(a, b, tol_s))


def _describe(
    ev: pl.DataFrame, frames: pl.DataFrame, truth: pl.DataFrame, cols: tuple[tuple[str, ...], tuple[str, ...]]
) -> list[dict]:
    """Per event of ``ev``: its log, start and end (s from the log's first frame), and the median over its
    frames of the index's columns ``cols[0]`` (``seen``) and the truth's ``cols[1]`` (``truth``)."""
    out = []
    for lg, s0, e0 in ev.select("log", "start_ns", "end_ns").iter_rows():
        t0 = frames.filter(pl.col("log") == lg)["t_ns"].min()
        row: dict = {"log": lg, "start_s": round((s0 - t0) / 1e9, 2), "end_s": round((e0 - t0) / 1e9, 2)}
        for name, df, cs in (("seen", frames, cols[0]), ("truth", truth, cols[1])):
            sub = df.filter((pl.col("log") == lg) & pl.col("t_ns").is_between(s0, e0))
            vals = {}
            for c in cs:
                if c not in sub.columns:
                    continue
                v = sub[c].cast(pl.Float64).median() if sub.height else None
                vals[c] = None if v is None else round(float(v), 3)  # type: ignore[arg-type]
            row[name] = vals
        out.append(row)
    return out


def audit_frames(
    frames: pl.DataFrame,
    truth: pl.DataFrame,
    tags: Iterable[Tag] = TAGS,
    *,
    tol_s: float = TOLERANCE_S,
    misses: bool = False,
) -> dict[str, dict]:
    """Per checkable tag: found events, truth events, matched counts, precision and recall, and
    ``split``: how many found events the found truth events overlap, on average (1.0: each true event is
    found as one event; more: found in pieces).

    frames: the index's frames (``log``, ``t_ns``, ``frame`` and the columns the tags read) of simulated logs;
    truth: :func:`truth_frames` of the same frames with ``log`` and ``frame`` added. misses: also list the
    truth events not found (``missed``) and the found events not true (``false``), each with its log, start
    and end (s into the log) and the median of what the index and the truth saw (:data:`EVIDENCE`).
    """
    out: dict[str, dict] = {}
    tf = truth.sort("log", "t_ns")
    strict = truth_conditions(tf, -1.0)
    loose = truth_conditions(tf, +1.0)
    for t in tags:
        if not t.sim_checkable or t.name not in strict:
            continue
        found, t_strict, t_loose = (
            events(df, where, name=t.name, merge_gap_s=t.merge_gap_s, min_duration_s=t.min_duration_s)
            for df, where in ((frames, t.where), (tf, strict[t.name]), (tf, loose[t.name]))
        )
        n_found = _overlap_counts(found, t_loose, tol_s)
        n_truth = _overlap_counts(t_strict, found, tol_s)
        tp_found = sum(n > 0 for n in n_found)
        tp_truth = sum(n > 0 for n in n_truth)
        row: dict = {
            "found": found.height,
            "truth": t_strict.height,
            "found_true": tp_found,
            "truth_found": tp_truth,
            "precision": tp_found / found.height if found.height else None,
            "recall": tp_truth / t_strict.height if t_strict.height else None,
            "split": round(sum(n_truth) / tp_truth, 2) if tp_truth else None,
        }
        if misses:
            cols = EVIDENCE.get(t.name, ((), ()))
            missed = t_strict.filter(pl.Series([n == 0 for n in n_truth], dtype=pl.Boolean))
            false = found.filter(pl.Series([n == 0 for n in n_found], dtype=pl.Boolean))
            row["missed"] = _describe(missed, frames, tf, cols)
            row["false"] = _describe(false, frames, tf, cols)
        out[t.name] = row
    return out


def audit_index(fleet_dir: str | os.PathLike, *, tol_s: float = TOLERANCE_S, misses: bool = False) -> dict:
    """Audit an index's simulated logs (those whose log is still where it was indexed and has truth):
    ``{"logs": n, "frames": n, "tags": {tag: audit_frames' row}}`` (``misses``: see :func:`audit_frames`)."""
    doc = read_manifest(fleet_dir)
    frames_parts, truth_parts = [], []
    for key, e in sorted(doc.get("logs", {}).items()):
        if not e.get("rows"):
            continue
        path = Path(e["root"]) / key
        if not path.is_file():
            continue
        part = pl.read_parquet(part_path(fleet_dir, key))
        try:
            with open_log(path) as log:
                tf = truth_frames(log, part["t_ns"].to_numpy())
        except MimicError:
            continue
        if tf is None:
            continue
        frames_parts.append(part)
        truth_parts.append(tf.with_columns(pl.lit(key).alias("log"), part["frame"]))
    if not frames_parts:
        return {"logs": 0, "frames": 0, "tags": {}}
    frames = pl.concat(frames_parts, how="vertical_relaxed")
    truth = pl.concat(truth_parts, how="vertical_relaxed")
    return {
        "logs": len(frames_parts),
        "frames": frames.height,
        "tags": audit_frames(frames, truth, tol_s=tol_s, misses=misses),
    }


__all__ = [
    "BODY_RADIUS_M",
    "EVIDENCE",
    "MARGINS",
    "TOLERANCE_S",
    "audit_frames",
    "audit_index",
    "truth_conditions",
    "truth_frames",
]
