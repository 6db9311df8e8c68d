"""A small fleet index written by hand in the layout of mimic_core.fleet.store (for the query, report, serve tests).

Three logs of 60 s at 10 frames per second, two of them with one file name in different folders (so a bare
name in an errors file is ambiguous). Frame numbers are the frame's index; tags are painted on known frames:

- ``crossing_street``: frames 100-149 of every log;
- ``pedestrian_close``: frames 120-130 and 400-420 (person_ahead_m 1.5 m, the closest 1.0 m at 125 and 410);
- ``waiting``: frames 300-349 (speed 0);
- ``night``: the whole of ``robotB/log_001.mcap`` (brightness 0.1; the others 0.6).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.fleet.schema import FRAME_SCHEMA, INDEX_FORMAT
from mimic_core.fleet.store import INDEX_JSON, part_path

KEYS = ("robotA/2026-05-01/log_000.mcap", "robotA/2026-05-02/log_000.mcap", "robotB/log_001.mcap")
FPS = 10
SECONDS = 60
T0_NS = 1_700_000_000_000_000_000
TAGS = ("crossing_street", "pedestrian_close", "waiting", "night")


def log_frames(
    key: str, index: int, root: str, *, t0_ns: int = T0_NS, n: int = SECONDS * FPS, t_ns: np.ndarray | None = None
) -> pl.DataFrame:
    """One log's frames: every FRAME_COLUMNS column (nulls where not measured) and the tags. ``t_ns``: the
    frames' times (a real log's), else ``n`` frames at FPS from ``t0_ns`` (plus ``index`` * 1000 s)."""
    if t_ns is not None:
        n = len(t_ns)
    i = np.arange(n)
    t = np.asarray(t_ns, np.int64) if t_ns is not None else t0_ns + index * 10**12 + i * (10**9 // FPS)
    speed = np.full(n, 1.2)
    speed[300:350] = 0.0  # (slices past a short log's end are empty)
    speed[500:520] = 0.8 + 0.05 * (i[500:520] - 500)
    yaw_rate = np.where((i >= 200) & (i < 230), 0.4, 0.0)
    yaw = np.cumsum(yaw_rate) / FPS
    x = np.cumsum(speed * np.cos(yaw)) / FPS
    y = np.cumsum(speed * np.sin(yaw)) / FPS
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    person = np.full(n, np.nan)
    close = ((i >= 120) & (i <= 130)) | ((i >= 400) & (i <= 420))
    person[close] = 1.5
    person[[k for k in (125, 410) if k < n]] = 1.0
    night = key.startswith("robotB")
    abnormal = (i >= 560) & (i < 580)
    cols = {
        "log": [key] * n,
        "log_root": [root] * n,
        "log_hash": [f"hash{index}"] * n,
        "t_ns": t,
        "frame": i,
        "x": x,
        "y": y,
        "yaw": yaw,
        "speed": speed,
        "yaw_rate": yaw_rate,
        "turn_rate": yaw_rate,
        "accel": np.gradient(speed) * FPS,
        "curvature": np.where(speed >= 0.2, yaw_rate / np.maximum(speed, 0.2), np.nan),
        "dist_m": dist,
        "gps_std_m": np.full(n, 0.8),
        "gps_jump_m": np.full(n, 0.1),
        "brightness": np.full(n, 0.1 if night else 0.6),
        "sky_brightness": np.full(n, 0.1 if night else 0.6),
        "behavior": ["waiting" if 300 <= k < 350 else "cruise" for k in i],
        "abnormal": abnormal,
        "abnormal_kind": ["spin" if a else None for a in abnormal],
        "scene": np.ones(n, bool),
        "person_ahead_m": person,
        "person_bearing_deg": np.where(close, 5.0, np.nan),
        "person_in_corridor": close,
        "people_within_5m": close.astype(np.int32),
        "crosswalk_under": (i >= 100) & (i < 150),
        "crosswalk_ahead_m": np.where((i >= 90) & (i < 100), 2.0, np.nan),
        "curb_ahead_m": np.full(n, np.nan),
        "obstacle_ahead_m": np.full(n, np.nan),
        "free_width_m": np.full(n, 2.5),
        "log_warnings": [[] for _ in range(n)],
    }
    df = pl.DataFrame(cols).with_columns(pl.col(pl.Float64).fill_nan(None))
    df = df.with_columns([pl.lit(None, dtype=t).alias(c) for c, t in FRAME_SCHEMA.items() if c not in cols])
    df = df.select(list(FRAME_SCHEMA)).cast(dict(FRAME_SCHEMA))  # type: ignore[arg-type]
    return df.with_columns(
        pl.Series("crossing_street", (i >= 100) & (i < 150)),
        pl.Series("pedestrian_close", close),
        pl.Series("waiting", speed < 0.1),
        pl.Series("night", np.full(n, night)),
    )


def write_fleet(fleet_dir: Path, parts: dict[str, pl.DataFrame]) -> Path:
    """Write ``parts`` (key -> frames) as a fleet index at ``fleet_dir``."""
    logs = {}
    for key, df in parts.items():
        p = part_path(fleet_dir, key)
        p.parent.mkdir(parents=True, exist_ok=True)
        df.write_parquet(p)
        logs[key] = {"rows": df.height, "root": df["log_root"][0], "hash": df["log_hash"][0]}
    (Path(fleet_dir) / INDEX_JSON).write_text(json.dumps({"format": INDEX_FORMAT, "logs": logs}))
    return Path(fleet_dir)


def small_fleet(fleet_dir: Path, root: str = "/nonexistent/logs") -> Path:
    """The module's three logs as a fleet index at ``fleet_dir``."""
    return write_fleet(fleet_dir, {k: log_frames(k, j, root) for j, k in enumerate(KEYS)})


def errors_table(*, bare_names: bool = False) -> pl.DataFrame:
    """A per-sample errors table (every 4th frame of every log) whose minADE_1s is 2.5 m inside
    ``pedestrian_close``, 1.2 m inside ``crossing_street`` otherwise, 0.3 m elsewhere. ``bare_names``: the
    logs by file name only (an older file)."""
    from mimic_core.eval.metrics import PER_SAMPLE_COLUMNS

    rows = []
    for j, key in enumerate(KEYS):
        df = log_frames(key, j, "/r")
        for r in df.filter(pl.col("frame") % 4 == 0).iter_rows(named=True):
            err = 2.5 if r["pedestrian_close"] else 1.2 if r["crossing_street"] else 0.3
            rows.append(
                {
                    "sample_id": f"{j}:{r['frame']}",
                    "log": key.rsplit("/", 1)[-1] if bare_names else key,
                    "t_ns": r["t_ns"] + 3_000_000,  # a sample a few ms off its frame
                    "frame": r["frame"],
                    "minADE_1s": err,
                    "minFDE_1s": 2 * err,
                    "tp_1s": err < 1.0,
                }
            )
    df = pl.DataFrame(rows)
    for c in PER_SAMPLE_COLUMNS:
        if c not in df.columns:
            df = df.with_columns(pl.lit(None).alias(c))
    return df.select(PER_SAMPLE_COLUMNS)


def fleet_over_logs(fleet_dir: Path, root: Path, keys: list[str]) -> Path:
    """A fleet index of the real logs ``root/<key>``: their camera frames' times, the tags painted on the
    module's frame numbers (a stand-in for ``mimic index`` where only the logs' times matter)."""
    from mimic_core.io import open_log

    parts = {}
    for j, key in enumerate(keys):
        with open_log(root / key) as log:
            t = np.asarray(log.frames.t_ns, np.int64)
        parts[key] = log_frames(key, j, str(root.resolve()), t_ns=t)
    return write_fleet(fleet_dir, parts)


#: the drives of :func:`closed_loop_fleet`: (route index, scene images); seed 0's short routes with people,
#: goal-line: route 1 reaches its goal past people (one seen walking across ahead), route 3 hits a crossing
#: pedestrian; route 0 is saved as before depth and semantics were (no scene images)
CLOSED_LOOP_ROUTES = ((0, False), (1, True), (3, True))


def closed_loop_fleet(d: Path) -> tuple[Path, Path, dict]:
    """Real closed-loop drives (goal-line, seed 0, short routes with pedestrians, 64x36) saved as logs under
    ``d/logs`` and indexed by :func:`~mimic_core.fleet.index.build_index` into ``d/fleet``. Returns (the index,
    the logs folder, log key -> the drive's RouteResult)."""
    from mimic_core.eval.closed_loop import make_policy, make_route, run_route
    from mimic_core.eval.closed_loop.logs import RouteLog
    from mimic_core.eval.closed_loop.pedestrians import add_pedestrians
    from mimic_core.eval.closed_loop.runner import RobotCamera
    from mimic_core.fleet.index import build_index

    camera = RobotCamera((64, 36))
    results = {}
    for i, scene_images in CLOSED_LOOP_ROUTES:
        route = make_route(0, i, "short")
        add_pedestrians(route, 0)
        key = f"route_{i:03d}.mcap"
        log = RouteLog(d / "logs" / key, scene_images=scene_images)
        results[key] = run_route(make_policy("goal-line"), route, camera=camera, log=log)
    build_index(d / "logs", d / "fleet")
    return d / "fleet", d / "logs", results
