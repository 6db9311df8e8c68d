"""Build a log's companion MCAP: what the toolkit knows about a log, time-aligned, in Foxglove's schemas.

Every message is stamped on the log's own clock: the transforms, the future
and its image annotations at each camera frame's time (the annotations carry
the image's own header stamp, which Foxglove's Image panel pairs them by),
the curation rows and the policy's modes at their samples' times (which are
camera frame times). A sample's goal and modes are drawn on the frames from
its time until the next sample, for at most :data:`~mimic_core.eval.hold.HOLD_S`
(:func:`~mimic_core.eval.hold.shown_at`, as in every viewer). A log without a
camera gets everything but the image annotations, drawn at its trajectory's
samples (at most 20 Hz) instead of at camera frames.

A log with several cameras: the selected camera's annotations are on the plain image topics, each other
camera's on its own (:func:`~mimic_core.foxglove.topics.camera_topic`: ``/mimic/image/future/left``,
stamped with that camera's image stamps, drawn with its calibration and mount), and every camera's mount is
in ``/mimic/tf``.

Geometry is the toolkit's own: the recorded future of each frame
(:func:`~mimic_core.io.futures.future_world`) in that frame's ego frame, and
its pixels from :func:`~mimic_core.io.futures.project_ego_ground` (the log's
camera model and mount), as the Rerun recordings and the figures draw them.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError, LogError, LogWarning
from mimic_core.eval.hold import HOLD_S, shown_at
from mimic_core.eval.mode_rank import MODES_SHOWN, best_last
from mimic_core.foxglove import messages as fm
from mimic_core.foxglove.palette import DEFAULT_PALETTE, CompanionPalette
from mimic_core.foxglove.topics import (
    CURATION_FIELDS,
    DEFAULT_CAMERA_FRAME,
    DEFAULT_EGO_FRAME,
    DEFAULT_WORLD_FRAME,
    IMAGE_TOPICS,
    NO_CAMERA_RATE_HZ,
    TOPICS,
    camera_topic,
)
from mimic_core.foxglove.writer import write_companion
from mimic_core.geometry import quat_from_yaw
from mimic_core.io import adapters, open_log
from mimic_core.io.discover import naming_log
from mimic_core.io.futures import (
    FUTURE_MARKS_S,
    FUTURE_STEP_S,
    densify,
    ego_to_world,
    future_world,
    project_ego_ground,
    true_runs,
    with_origin,
    world_to_ego_xy,
)

# HOLD_S (mimic_core.eval.hold): how long a sample's goal and modes stay drawn when no next sample follows
# sooner, as in every viewer; also the lifetime of every 3-D entity, so that nothing stale is drawn in a gap.
# MODES_SHOWN (mimic_core.eval.mode_rank): the final modes drawn per sample.

#: half-size of the diamond drawn around the goal in 3-D (m)
GOAL_MARK_M = 0.3
#: where the label text sits in the image (pixels from the top-left corner)
LABEL_AT_PX = (6.0, 16.0)
EVENTS_NAME = "mimic.curation"


@dataclass
class CompanionResult:
    """What :func:`export_companion` wrote: the file, the log's range (ns), counts per topic."""

    path: Path
    log: Path
    start_ns: int
    end_ns: int
    frames: int
    catalog_rows: int = 0
    samples: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    frame_ids: dict[str, str] = field(default_factory=dict)


@dataclass
class _Frames:
    """The times the companion draws at, F of them: the camera frames, or (a log without a camera) the
    trajectory's samples at most :data:`~mimic_core.foxglove.topics.NO_CAMERA_RATE_HZ` apart."""

    t_ns: np.ndarray  # (F,) int64, log time
    stamp_ns: np.ndarray  # (F,) int64, the image messages' own header stamps
    states: dict  # EgoTrajectory.states_at at t_ns: (F,) arrays
    world: str
    ego: str
    camera: str | None  # the camera's frame id; None without a camera


def export_companion(
    log_path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    catalog: str | os.PathLike | None = None,
    predictions: str | os.PathLike | Iterable[str | os.PathLike] = (),
    samples: str | os.PathLike | Iterable[str | os.PathLike] = (),
    palette: CompanionPalette = DEFAULT_PALETTE,
    roles: dict[str, str] | None = None,
    camera: str | None = None,
) -> CompanionResult:
    """Write the companion MCAP of one log; returns a :class:`CompanionResult`.

    ``catalog``: a curation catalog (parquet path) for the labels, abnormal
    flags and goals; ``predictions``: PREDICTIONS file(s) for the policy's
    final modes, read with ``samples`` (SAMPLES file(s); default: the
    SAMPLES.parquet beside each PREDICTIONS file). A catalog or SAMPLES with no
    row of this log is a warning (their topics are then empty). ``camera``: the
    log's camera annotated on the plain image topics (default the front one;
    the others on their own topics). The output is written atomically.
    """
    log_path, out = Path(log_path), Path(out)
    _check_out(log_path, out)
    predictions = _as_paths(predictions)
    samples = _as_paths(samples) or _samples_beside(predictions)
    with open_log(log_path, roles=roles, camera=camera) as log:
        frames = _frames(log)
        rows = _catalog_rows(catalog, log.path) if catalog is not None else None
        if rows is not None and not len(rows["t_ns"]):
            warnings.warn(
                LogWarning(f"{catalog}: no catalog rows of {log.name}; the companion has no labels or goals"),
                stacklevel=2,
            )
        policy = _policy(predictions, samples, log) if predictions else None
        if policy is not None and not len(policy["t_ns"]):
            warnings.warn(
                LogWarning(f"{samples[0]}: no samples of {log.name}; the companion has no modes"), stacklevel=2
            )
            policy = None  # no mode topics at all (an empty annotation per frame would read as 1200 modes)
        streams = _streams(log, frames, rows, policy, palette)
        start, end = int(log.start_ns), int(log.end_ns)
        meta = {
            "log": log.name,
            "log_start_ns": str(start),
            "log_end_ns": str(end),
            "camera_topic": log.roles.get("camera", ""),
            "world_frame": frames.world,
            "ego_frame": frames.ego,
            "camera_frame": frames.camera or "",
            **({"other_cameras": ",".join(log.other_cameras)} if frames.camera and log.other_cameras else {}),
            "catalog": str(catalog or ""),
            "predictions": ",".join(map(str, predictions)),
        }
    write_companion(out, streams, meta)
    return CompanionResult(
        out,
        log_path,
        start,
        end,
        len(frames.t_ns),
        catalog_rows=0 if rows is None else len(rows["t_ns"]),
        samples=0 if policy is None else len(policy["t_ns"]),
        counts={t: len(v) for t, v in streams.items()},
        frame_ids={"world": frames.world, "ego": frames.ego, "camera": frames.camera or ""},
    )


# -- inputs ------------------------------------------------------------------------------------------


def _as_paths(v) -> list[Path]:
    if v is None:
        return []
    if isinstance(v, (str, os.PathLike)):
        return [Path(v)]
    return [Path(p) for p in v]


def _samples_beside(predictions: list[Path]) -> list[Path]:
    """The SAMPLES.parquet that ``mimic predict`` writes beside each PREDICTIONS file."""
    from mimic_core.eval.contract import ContractError

    out = []
    for p in predictions:
        s = p.with_name("SAMPLES.parquet")
        if not s.is_file():
            raise ContractError(p, "no --samples given and no SAMPLES.parquet beside it")
        if s not in out:
            out.append(s)
    return out


def _check_out(log_path: Path, out: Path) -> None:
    if out.suffix.lower() != ".mcap":
        raise ConfigError(f"{out}: the companion is an MCAP file; name it *.mcap")
    if out.is_dir():
        raise ConfigError(f"{out}: is a folder; give the companion's file name")
    if out.exists() and log_path.exists() and out.resolve() == log_path.resolve():
        raise ConfigError(f"{out}: is the log itself; the companion goes in a file of its own")


def _frames(log) -> _Frames:
    if not len(log.trajectory):
        raise LogError(log.path, "has no pose or GPS messages to place the robot with")
    world, ego = None, None
    odo = log.role_channel("odometry")
    if odo is not None:
        msg = next(iter(log.messages(odo.topic)), None)
        if msg is not None:
            world, ego = adapters.pose_frame_ids(odo.schema_name, msg[1])
    world, ego = world or DEFAULT_WORLD_FRAME, ego or DEFAULT_EGO_FRAME
    if not log.has_camera:
        t_ns = _thinned(log.trajectory.t_ns, NO_CAMERA_RATE_HZ)
        return _Frames(t_ns, t_ns, log.trajectory.states_at(t_ns), world, ego, None)
    frames = log.frames
    if not len(frames):
        raise LogError(log.path, "the camera topic has no frames")
    return _camera_frames(log, frames, log.roles["camera"], world, ego, DEFAULT_CAMERA_FRAME)


def _camera_frames(log, frames, topic: str, world: str, ego: str, default_frame: str) -> _Frames:
    """The :class:`_Frames` of one camera's frames (``frames``, a FrameIndex over ``topic``)."""
    t_ns = frames.t_ns.astype(np.int64)
    first = next(iter(log.messages(topic)), None)
    camera = (adapters.frame_id(first[1]) if first else None) or default_frame
    stamps = t_ns
    first_stamp = adapters.stamp_ns(first[1]) if first else None
    if first is not None and first_stamp is not None and first_stamp != first[0]:
        # header stamps differ from log times (not the toolkit's layout): read every frame's own
        by_time = {t: adapters.stamp_ns(m) for t, m in log.messages(topic)}
        stamps = np.array([by_time.get(int(t)) or int(t) for t in t_ns], np.int64)
    return _Frames(t_ns, stamps, frames.states, world, ego, camera)


def _thinned(t_ns: np.ndarray, rate_hz: float) -> np.ndarray:
    """The times (sorted int64 ns) kept so that each is at least 1 / rate_hz after the previous kept one."""
    gap = int(round(1e9 / rate_hz))
    keep, last = [], None
    for t in np.asarray(t_ns, np.int64).tolist():
        if last is None or t - last >= gap:
            keep.append(t)
            last = t
    return np.array(keep, np.int64)


def _catalog_rows(catalog, log_name: str | os.PathLike) -> dict[str, np.ndarray]:
    """This log's catalog rows sorted by time: {column: (R,) array} of ``t_ns`` and :data:`CURATION_FIELDS`."""
    import polars as pl

    from mimic_core.curation import scan_catalog

    lf = scan_catalog(catalog)
    cols = lf.collect_schema().names()
    missing = [c for c in ("log", "t_ns") if c not in cols]
    if missing:
        raise LogError(catalog, f"not a curation catalog: lacks column(s) {', '.join(missing)}")
    keep = [c for c in CURATION_FIELDS if c in cols]
    df = lf.select("log", *keep).collect()
    df = df.filter(pl.Series(naming_log(df["log"].to_list(), log_name))).sort("t_ns")
    return {c: df[c].to_numpy() for c in keep}


def _policy(predictions: list[Path], samples: list[Path], log) -> dict[str, np.ndarray]:
    """This log's samples with their final modes, sorted by time: ``t_ns`` (S,), ``traj`` (S, M, T, 2) ego
    frame at t_ns, ``score`` (S, M), ``mask`` (S, M)."""
    from mimic_core.eval.contract import read_predictions, read_samples

    s = read_samples(samples)
    final = read_predictions(predictions, s, heads=["final"], max_modes=MODES_SHOWN).heads["final"]
    table = s.table
    rows = np.flatnonzero(naming_log(table["log"].to_list(), log.path))
    t = table["t_ns"].to_numpy().astype(np.int64)[rows]
    order = np.argsort(t, kind="stable")
    rows, t = rows[order], t[order]
    return {
        "t_ns": t,
        "traj": np.asarray(final.traj[rows, :, :, :2], np.float64),
        "score": np.asarray(final.score[rows], np.float64),
        "mask": np.asarray(final.mask[rows], bool),
    }


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v))


# -- the streams -------------------------------------------------------------------------------------


def _streams(log, fr: _Frames, rows, policy, pal: CompanionPalette) -> dict[str, list[tuple[int, bytes]]]:
    """{topic: [(log time ns, serialised message)], time-sorted} of every topic the inputs allow."""
    st = fr.states
    ok = st["valid"]
    xy, valid = future_world(log.trajectory, fr.t_ns)
    ego_future = world_to_ego_xy(xy, st["x"], st["y"], st["yaw"])
    goal_at = shown_at(rows["t_ns"], fr.t_ns) if rows is not None else np.full(len(fr.t_ns), -1)
    images = _image_streams(log, fr, ego_future, valid, goal_at, rows, policy, pal) if fr.camera else {}
    cam_tf = None
    other_tfs: list[tuple[str, tuple]] = []
    if fr.camera:
        T_ego_cam = log.mount.T_ego_cam
        cam_tf = (T_ego_cam.translation, T_ego_cam.as_quat())
        used = {fr.camera}
        for name in log.other_cameras:
            frames = log.frames_of(name)
            if not len(frames):
                continue
            ofr = _camera_frames(log, frames, log.camera_stream(name).image, fr.world, fr.ego, f"camera_{name}")
            if ofr.camera is None or ofr.camera in used:  # two cameras naming one frame: this one's own
                ofr.camera = f"camera_{name}"
            used.add(ofr.camera)
            oxy, ovalid = future_world(log.trajectory, ofr.t_ns)
            o_future = world_to_ego_xy(oxy, ofr.states["x"], ofr.states["y"], ofr.states["yaw"])
            o_goal = shown_at(rows["t_ns"], ofr.t_ns) if rows is not None else np.full(len(ofr.t_ns), -1)
            o_images = _image_streams(
                log, ofr, o_future, ovalid, o_goal, rows, policy, pal, camera=(log.camera_of(name), log.mount_of(name))
            )
            images.update({camera_topic(t, name): v for t, v in o_images.items()})
            T = log.mount_of(name).T_ego_cam
            other_tfs.append((ofr.camera, (T.translation, T.as_quat())))

    out: dict[str, list] = {t: [] for t in TOPICS}
    for i, t in enumerate(fr.t_ns.tolist()):
        if not ok[i]:
            continue
        tfs = [
            fm.frame_transform(t, fr.world, fr.ego, (st["x"][i], st["y"][i], st["z"][i]), quat_from_yaw(st["yaw"][i]))
        ]
        if cam_tf is not None and fr.camera:  # cam_tf is set exactly when there is a camera
            tfs.append(fm.frame_transform(t, fr.ego, fr.camera, *cam_tf))
        tfs += [fm.frame_transform(t, fr.ego, frame, *tf) for frame, tf in other_tfs]
        out["/mimic/tf"].append((t, fm.frame_transforms(tfs).SerializeToString()))
        pts = ego_future[i][valid[i]]
        if len(pts) >= 2:
            line = fm.line(_lift(pts, pal.lift_m), pal.truth, pal.line_m)
            out["/mimic/future"].append(
                (
                    t,
                    fm.scene_update(
                        [
                            fm.entity(
                                t,
                                fr.ego,
                                "future",
                                [line],
                                HOLD_S,
                                {"horizon_s": f"{(len(pts) - 1) * FUTURE_STEP_S:g}"},
                            )
                        ]
                    ).SerializeToString(),
                )
            )
    out.update(images)
    if rows is not None:
        _catalog_streams(out, log, rows, fr, pal)
    if policy is not None:
        _mode_scenes(out, log, policy, fr, pal)
    skip = _optional(rows, policy) | (set() if fr.camera else set(IMAGE_TOPICS))
    return {t: v for t, v in out.items() if v or t not in skip}


def _image_streams(
    log, fr: _Frames, ego_future, valid, goal_at, rows, policy, pal: CompanionPalette, camera=None
) -> dict:
    """The image annotation topics, one message per camera frame: the future (marks, goal, label) and the modes.
    ``camera``: (camera model, mount) of another camera than the selected one, whose frames ``fr`` are."""
    camera, mount = camera if camera is not None else (log.camera, log.mount)
    st = fr.states
    ok = st["valid"]
    uv, seen = project_ego_ground(camera, mount, ego_future)
    seen &= valid
    marks = np.array([int(round(m / FUTURE_STEP_S)) for m in FUTURE_MARKS_S])
    marks = marks[marks < uv.shape[1]]
    goal_uv, goal_seen = _goal_pixels(rows, goal_at, st, camera, mount)
    modes_uv = (
        _mode_pixels(_modes_world(log, policy), shown_at(policy["t_ns"], fr.t_ns), st, camera, mount)
        if policy is not None
        else None
    )
    future, modes = [], []
    for i, t in enumerate(fr.t_ns.tolist()):
        stamp_ns = int(fr.stamp_ns[i])
        points = [fm.polyline_2d(uv[i, a:b], pal.truth, pal.line_px) for a, b in true_runs(seen[i]) if b - a >= 2]
        circles = [fm.circle_2d(uv[i, k], pal.truth, pal.mark_px) for k in marks if seen[i, k]]
        texts = []
        g = int(goal_at[i])
        if g >= 0 and ok[i]:
            if goal_seen[i]:
                circles.append(fm.circle_2d(goal_uv[i], pal.goal, pal.mark_px * 1.5))
            texts.append(fm.text_2d(LABEL_AT_PX, _label_text(rows, g), pal.text, pal.text_background, pal.text_px))
        future.append((t, fm.image_annotations(stamp_ns, points, circles, texts).SerializeToString()))
        if modes_uv is not None and ok[i]:
            modes.append((t, _mode_annotations(modes_uv[i], pal, stamp_ns)))
    out = {"/mimic/image/future": future}
    if policy is not None:
        out["/mimic/image/modes"] = modes
    return out


def _optional(rows, policy) -> set[str]:
    """Topics not written at all without their input."""
    from mimic_core.foxglove.topics import CATALOG_TOPICS, PREDICTION_TOPICS

    return (set(CATALOG_TOPICS) if rows is None else set()) | (set(PREDICTION_TOPICS) if policy is None else set())


def _lift(xy: np.ndarray, z: float) -> np.ndarray:
    return np.column_stack([xy, np.full(len(xy), z)])


def _goal_pixels(rows, goal_at: np.ndarray, st, camera, mount) -> tuple[np.ndarray, np.ndarray]:
    """The goal in effect at each frame in the image: pixels (F, 2) and seen (F,) (False without a goal)."""
    F = len(goal_at)
    gx = np.full(F, np.nan)
    gy = np.full(F, np.nan)
    if rows is not None and "goal_x" in rows and "goal_y" in rows:
        have = goal_at >= 0
        gx[have] = np.asarray(rows["goal_x"], np.float64)[goal_at[have]]
        gy[have] = np.asarray(rows["goal_y"], np.float64)[goal_at[have]]
    known = np.isfinite(gx) & np.isfinite(gy) & st["valid"]
    ego = world_to_ego_xy(
        np.column_stack([np.where(known, gx, 0.0), np.where(known, gy, 0.0)])[:, None, :], st["x"], st["y"], st["yaw"]
    )
    uv, seen = project_ego_ground(camera, mount, ego)
    return uv[:, 0], seen[:, 0] & known


def _value(rows, col: str, j: int):
    if col not in rows:
        return None
    v = rows[col][j]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _label_text(rows, j: int) -> str:
    parts = [str(_value(rows, "behavior", j) or "?")]
    if _value(rows, "abnormal", j):
        parts.append(f"abnormal: {_value(rows, 'abnormal_kind', j) or '?'}")
    if _value(rows, "keep", j) is False:
        parts.append("dropped")
    return " | ".join(parts)


def _catalog_streams(out, log, rows, fr: _Frames, pal: CompanionPalette) -> None:
    """/mimic/curation (every row, JSON), /mimic/events (behaviour and abnormal changes), /mimic/goal."""
    t_rows = rows["t_ns"].astype(np.int64)
    st = log.trajectory.states_at(t_rows)
    prev_behavior, prev_abnormal = None, False
    for j, t in enumerate(t_rows.tolist()):
        record = {c: _value(rows, c, j) for c in CURATION_FIELDS if c in rows}
        out["/mimic/curation"].append((t, json.dumps(record, allow_nan=False).encode()))
        behavior, abnormal = _value(rows, "behavior", j), bool(_value(rows, "abnormal", j))
        if behavior != prev_behavior:
            out["/mimic/events"].append(
                (t, fm.log_line(t, "info", f"behavior: {behavior}", EVENTS_NAME).SerializeToString())
            )
        if abnormal != prev_abnormal:
            text = f"abnormal: {_value(rows, 'abnormal_kind', j) or '?'}" if abnormal else "abnormal segment ends"
            out["/mimic/events"].append(
                (t, fm.log_line(t, "warning" if abnormal else "info", text, EVENTS_NAME).SerializeToString())
            )
        prev_behavior, prev_abnormal = behavior, abnormal
        gx, gy = _value(rows, "goal_x", j), _value(rows, "goal_y", j)
        if not (st["valid"][j] and _finite(gx) and _finite(gy)):
            continue
        goal = world_to_ego_xy(np.array([[[gx, gy]]]), st["x"][j : j + 1], st["y"][j : j + 1], st["yaw"][j : j + 1])[
            0, 0
        ]
        d = GOAL_MARK_M
        diamond = goal + np.array([[d, 0.0], [0.0, d], [-d, 0.0], [0.0, -d]])
        lines = [
            fm.line(_lift(np.array([[0.0, 0.0], goal]), pal.lift_m), pal.goal, pal.line_m),
            fm.line(_lift(diamond, pal.lift_m), pal.goal, pal.line_m, loop=True),
        ]
        out["/mimic/goal"].append(
            (t, fm.scene_update([fm.entity(t, fr.ego, "goal", lines, HOLD_S)]).SerializeToString())
        )


def _modes_world(log, policy) -> list:
    """Per sample: (its M modes as world polylines (M, D, 2), densified from the robot on, their scores (M,)),
    or None where the sample has no pose or no mode."""
    st = log.trajectory.states_at(policy["t_ns"])
    out: list[tuple[np.ndarray, np.ndarray] | None] = []
    for s in range(len(policy["t_ns"])):
        slots = np.flatnonzero(policy["mask"][s])
        if not st["valid"][s] or not len(slots):
            out.append(None)
            continue
        paths = with_origin(policy["traj"][s, slots])
        world = np.stack([ego_to_world(densify(p), st["x"][s], st["y"][s], st["yaw"][s]) for p in paths])
        out.append((world, policy["score"][s, slots]))
    return out


def _ordered(scores, pal: CompanionPalette) -> list[tuple[int, tuple, bool]]:
    """(mode index, colour, is best) of a sample's modes, the best last (drawn on top)."""
    colors = pal.mode_colors(scores)
    order = best_last(scores)
    return [(k, colors[k], k == order[-1]) for k in order]


def _mode_pixels(modes_world: list, mode_at: np.ndarray, st, camera, mount) -> list:
    """Per frame: the modes of the sample in effect, seen from that frame's pose: (pixels (M, D, 2), seen (M, D),
    scores (M,)), or None (no sample in effect, or it has no modes). The frames of one sample in one projection."""
    out: list = [None] * len(mode_at)
    for s in np.unique(mode_at[mode_at >= 0]).tolist():
        if modes_world[s] is None:
            continue
        world, scores = modes_world[s]
        idx = np.flatnonzero(mode_at == s)
        M, D = world.shape[:2]
        flat = np.broadcast_to(world.reshape(1, M * D, 2), (len(idx), M * D, 2))
        ego = world_to_ego_xy(flat, st["x"][idx], st["y"][idx], st["yaw"][idx]).reshape(len(idx), M, D, 2)
        px, seen = project_ego_ground(camera, mount, ego)
        for n, i in enumerate(idx.tolist()):
            out[i] = (px[n], seen[n], scores)
    return out


def _mode_annotations(modes, pal: CompanionPalette, stamp_ns: int) -> bytes:
    """Image annotations of one frame's modes (:func:`_mode_pixels`); empty where none are in effect."""
    points = []
    if modes is not None:
        px, seen, scores = modes
        for k, rgba, best in _ordered(scores, pal):
            points += [
                fm.polyline_2d(px[k, a:b], rgba, pal.best_line_px if best else pal.line_px)
                for a, b in true_runs(seen[k])
                if b - a >= 2
            ]
    return fm.image_annotations(stamp_ns, points).SerializeToString()


def _mode_scenes(out, log, policy, fr: _Frames, pal: CompanionPalette) -> None:
    st = log.trajectory.states_at(policy["t_ns"])
    for s, t in enumerate(policy["t_ns"].tolist()):
        slots = np.flatnonzero(policy["mask"][s])
        if not st["valid"][s] or not len(slots):
            continue
        paths = with_origin(policy["traj"][s, slots])
        scores = policy["score"][s, slots]
        lines = [
            fm.line(_lift(paths[k], pal.lift_m * 1.5), rgba, pal.best_line_m if best else pal.line_m)
            for k, rgba, best in _ordered(scores, pal)
        ]
        meta = {f"mode {k}": f"{float(scores[k]):.4g}" for k in range(len(slots))}
        out["/mimic/modes"].append(
            (t, fm.scene_update([fm.entity(t, fr.ego, "modes", lines, HOLD_S, meta)]).SerializeToString())
        )
