"""``mimic view`` of a LeRobot dataset folder: one recording per episode, as a log gets one.

Read without LeRobot (:mod:`mimic_core.lerobot.read`): each camera's frames from its video (PyAV), as JPEGs:
the first video feature's on ``camera/image``, every other's on ``cameras/<camera>/image`` (``<camera>`` the
key without ``observation.images.``), each camera a 2-D view of its own; every dimension of ``observation.state`` as a
series (``series/state/<name>``); and, where the state is the toolkit's (v, w, x, y, yaw) and the action its
flattened future waypoints (``mimic export-lerobot``), the robot's pose and path in 3-D with each frame's
future drawn from the robot, as the log viewer draws the recorded future. The timeline is ``frame`` (the
episode's frame_index), with ``log_time`` too where the rows carry the log's ``t_ns``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import rerun as rr

from mimic_core.errors import ConfigError
from mimic_core.lerobot import format as fmt
from mimic_core.lerobot.read import LeRobotFolder
from mimic_viz import style
from mimic_viz.rerun import entities
from mimic_viz.rerun.recording import Output, RecordResult, recording_stream, serve_web
from mimic_viz.rerun.timeline import FRAME_TIMELINE, LOG_TIME_TIMELINE, use_log_clock

#: JPEG quality of the frames sent to Rerun (the logs store theirs at 92)
JPEG_QUALITY = 90
STATE_SERIES = "series/state"
#: the dataset's other cameras (beside the first video feature): ``cameras/<camera>/image``
OTHER_CAMERAS = "cameras"


def image_entity(index: int, key: str) -> str:
    """The entity of video feature ``key``, the ``index``-th of the dataset's."""
    return entities.IMAGE if index == 0 else f"{OTHER_CAMERAS}/{fmt.camera_of_key(key)}/image"


def _columns(rows) -> list:
    cols = [rr.TimeColumn(FRAME_TIMELINE, sequence=rows["frame_index"].to_numpy())]
    if "t_ns" in rows.columns:
        cols.append(rr.TimeColumn(LOG_TIME_TIMELINE, timestamp=rows["t_ns"].to_numpy().astype("datetime64[ns]")))
    return cols


def _jpeg(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("a frame did not encode as JPEG")
    return buf.tobytes()


def _vectors(rows, key: str) -> np.ndarray | None:
    if key not in rows.columns:
        return None
    return np.asarray(rows[key].to_list(), np.float64)


def record_episode(rec, folder: LeRobotFolder, index: int) -> RecordResult:
    """Log episode ``index`` of ``folder`` into ``rec``; returns what it holds."""
    use_log_clock(rec)
    rows = folder.rows(index)
    res = RecordResult(log=f"{folder.path.name} episode {index}")
    n = rows.height
    frame_of = dict(zip(rows["frame_index"].to_list(), range(n), strict=True))
    t_ns = rows["t_ns"].to_numpy() if "t_ns" in rows.columns else None
    for j, key in enumerate(folder.video_keys):
        path = image_entity(j, key)
        sent = 0
        for t, img in folder.images(index, key):
            k = int(round(t * folder.fps))
            if k not in frame_of:
                continue
            rec.set_time(FRAME_TIMELINE, sequence=k)
            if t_ns is not None:
                rec.set_time(LOG_TIME_TIMELINE, timestamp=np.datetime64(int(t_ns[frame_of[k]]), "ns"))
            rec.log(path, rr.EncodedImage(contents=_jpeg(img), media_type="image/jpeg"))
            sent += 1
        res.rows[key] = sent
    state = _vectors(rows, fmt.STATE_KEY)
    if state is not None:
        names = folder.features[fmt.STATE_KEY].get("names") or [str(i) for i in range(state.shape[1])]
        if isinstance(names, dict):  # LeRobot's older {"motors": [...]} form
            names = next(iter(names.values()))
        for d, name in enumerate(names[: state.shape[1]]):
            rec.send_columns(
                f"{STATE_SERIES}/{name}", indexes=_columns(rows), columns=rr.Scalars.columns(scalars=state[:, d])
            )
        res.rows["state"] = n
        if list(names) == list(fmt.STATE_NAMES):
            res.rows["pose"] = _log_pose(rec, rows, state)
            action = _vectors(rows, fmt.ACTION_KEY)
            anames = folder.features.get(fmt.ACTION_KEY, {}).get("names") or []
            if action is not None and len(anames) == action.shape[1] and anames[:3] == fmt.action_names(1, 0.2)[:3]:
                res.rows["future"] = _log_future(rec, rows, action)
            else:
                res.skipped["future"] = "the action is not the toolkit's future waypoints"
        else:
            res.skipped["pose"] = "observation.state is not (v, w, x, y, yaw)"
    else:
        res.skipped["state"] = "no observation.state"
    return res


def _log_pose(rec, rows, state: np.ndarray) -> int:
    x, y, yaw = state[:, 2], state[:, 3], state[:, 4]
    rec.log(
        entities.PATH_ODOMETRY,
        rr.LineStrips3D([np.column_stack([x, y, np.zeros_like(x)])], colors=[style.ODOMETRY.rgb], radii=[0.04]),
        static=True,
    )
    quat = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], -1)
    rec.send_columns(
        entities.EGO,
        indexes=_columns(rows),
        columns=rr.Transform3D.columns(translation=np.column_stack([x, y, np.zeros_like(x)]), quaternion=quat),
    )
    rec.log(
        entities.EGO_BODY,
        rr.Boxes3D(half_sizes=[[0.35, 0.25, 0.2]], centers=[[0, 0, 0.2]], colors=[style.EGO.rgb]),
        static=True,
    )
    rec.send_columns("series/motion/speed", indexes=_columns(rows), columns=rr.Scalars.columns(scalars=state[:, 0]))
    return len(x)


def _log_future(rec, rows, action: np.ndarray) -> int:
    """Each frame's future, drawn from the robot (the waypoints are in its ego frame, so under EGO)."""
    n = len(action)
    way = action.reshape(n, -1, 3)
    valid = (
        np.asarray(rows[fmt.ACTION_VALID_KEY].to_list(), bool)
        if fmt.ACTION_VALID_KEY in rows.columns
        else np.ones(way.shape[:2], bool)
    )
    strips = []
    for i in range(n):
        k = len(valid[i]) if valid[i].all() else int(np.argmin(valid[i]))  # the waypoints up to the first gap
        pts = np.vstack([[0.0, 0.0], way[i, :k, :2]])
        strips.append(np.column_stack([pts, np.full(len(pts), 0.03)]))
    rec.send_columns(
        f"{entities.EGO}/future",
        indexes=_columns(rows),
        columns=rr.LineStrips3D.columns(strips=strips, colors=np.tile(style.TRUTH.rgb, (n, 1)), radii=np.full(n, 0.06)),
    )
    return n


def _blueprint(folder: LeRobotFolder):
    import rerun.blueprint as rrb

    keys = folder.video_keys
    cams = [
        rrb.Spatial2DView(name=fmt.camera_of_key(k), origin=entities.CAMERA if j == 0 else image_entity(j, k))
        for j, k in enumerate(keys)
    ] or [rrb.Spatial2DView(name="camera", origin=entities.CAMERA)]
    views = [cams[0] if len(cams) == 1 else rrb.Grid(*cams)]
    views.append(rrb.Spatial3DView(name="world", origin=entities.WORLD))
    views.append(rrb.TimeSeriesView(name="series", origin=entities.SERIES))
    return rrb.Blueprint(rrb.Horizontal(*views))


def view_dataset(path: Path, output: Output, episodes: list[int] | None = None, progress=None) -> list[RecordResult]:
    """``mimic view DATASET``: one recording per episode (``episodes``: those; default every one)."""
    folder = LeRobotFolder(path)
    wanted = episodes if episodes is not None else folder.episodes["episode_index"].to_list()
    for e in wanted:
        folder.episode(e)  # a missing episode is one line before anything is written
    targets: list[Path] = []
    if output.save is not None:
        if len(wanted) == 1 and output.save.suffix == ".rrd":
            targets = [output.save]
        elif output.save.suffix == ".rrd":
            raise ConfigError(f"{output.save}: {len(wanted)} episodes give several recordings; --save a folder instead")
        else:
            output.save.mkdir(parents=True, exist_ok=True)
            targets = [output.save / f"episode_{e:06d}.rrd" for e in wanted]
    elif output.serve_web:
        tmp = Path(tempfile.mkdtemp(prefix="mimic_view_"))
        targets = [tmp / f"episode_{e:06d}.rrd" for e in wanted]
    bp = _blueprint(folder)
    results = []
    for i, e in enumerate(wanted):
        with recording_stream(f"{path.name}_episode_{e:06d}", targets[i] if targets else None, bp, output.spawn) as rec:
            res = record_episode(rec, folder, e)
            res.seconds = folder.episode(e)["length"] / folder.fps
        if targets:
            res.path = targets[i]
        results.append(res)
        if progress:
            progress(res)
    if output.serve_web:
        serve_web(targets, bind=output.bind, web_port=output.web_port)
    return results
