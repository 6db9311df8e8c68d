"""A curation catalog (and ``mimic expand`` outputs) as a LeRobotDataset v3.0 folder (see docs/lerobot.md).

One episode per log: its frames lie on a grid of ``fps`` over the span of the log's catalog rows (the first
row's time, then every 1/fps s up to the last row), each the camera frame nearest its grid time, so that at
the default 5 fps (the catalog's and the policy's rate) the frames are the catalog's samples. Per frame:

- ``observation.images.<camera>``: the camera frame (video), resized to the dataset's size; the selected
  camera's first (``camera``: default the catalog's camera of the log, else the log's default one), then
  each of ``cameras``' others, each that camera's frame nearest the frame's ``t_ns`` (the selected camera's
  frame time); with other cameras, per other camera ``log_frame.<camera>`` (its frame's number in its
  stream) and ``camera_dt_ms.<camera>`` (its frame's time minus ``t_ns``, ms: beyond :func:`tolerance_ns`
  the nearest frame is still taken, so it repeats, and the export counts such frames);
- ``observation.state`` (5,): v m/s, w rad/s, x m, y m, yaw rad: the robot at the frame's time, world frame
  (yaw de-flipped and unwrapped, as the catalog's and the policy's);
- ``observation.goal`` (3,): the catalog's goal (d m, cos phi, sin phi) in the frame's ego frame;
- ``action`` (3 T,): the future trajectory, T waypoints every ``step_s`` (the policy's 0.2 s) in the frame's
  ego frame (x forward, y left, yaw wrapped), flattened as x1, y1, yaw1, x2, ...; ``action_valid`` (T,)
  is False where the trajectory ended before the waypoint (its values are then 0);
- ``behavior``, ``split``, ``keep``, ``weight``: the nearest catalog row's (within half its period; else
  null, the log's split, False, 0); the task is the behaviour's text (:data:`~.format.TASKS`);
- ``t_ns`` (the frame's log time), ``log_frame`` (its number in the log's camera stream), ``is_corrective``.

With ``expansions``, each ``ok`` corrective sample of a catalog row is an episode of its own
(``is_corrective`` True, ``source`` "corrective" in the episodes' metadata): its T_h re-rendered history
views, the shifted poses as the state (v and w from the log, w plus the perturbation's heading rate, as the
policy's dataset takes them), the future from each view along the shifted path (at the last view, the
sample's label) and the goal in each shifted frame; ``keep`` is True on its last frame, the sample itself.
Only the selected camera (the one the samples were rendered from, the catalog's) is re-rendered: the other
cameras show the log's frame nearest each view's time, unshifted (the episode's ``unshifted_cameras``).

Episodes are ordered by split (train, val, test: ``info.json``'s ``splits`` are episode ranges, a log's
split the one most of its rows have), within a split the logs by key, each followed by its corrective
samples.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from mimic_core.curation.catalog import catalog_cameras, catalog_log_roots
from mimic_core.curation.motion import estimate_motion
from mimic_core.errors import ConfigError
from mimic_core.expansion.dataset import load_sample
from mimic_core.io import open_log
from mimic_core.io.atomic import temp_path_for
from mimic_core.io.discover import resolve_log_keys
from mimic_core.lerobot import format as fmt
from mimic_core.lerobot.stats import Stats, aggregate, feature_stats, image_stats, to_json
from mimic_core.lerobot.video import encode_video, video_info
from mimic_core.train.data import LogData, camera_vector, read_catalog, to_ego

SPLITS = ("train", "val", "test")
#: the catalog's sample period: a frame takes the labels of the catalog row within half of it
CATALOG_PERIOD_NS = 200_000_000
ROBOT_TYPE = "sidewalk_robot"


@dataclass
class LeRobotExport:
    """What :func:`export_lerobot` wrote."""

    path: Path
    fps: int
    video_key: str
    width: int
    height: int
    episodes: int = 0
    corrective_episodes: int = 0
    frames: int = 0
    tasks: int = 0
    bytes: int = 0
    seconds: float = 0.0
    splits: dict[str, str] = field(default_factory=dict)
    #: every video feature, the selected camera's (``video_key``) first
    video_keys: list[str] = field(default_factory=list)
    #: per other camera, the frames whose nearest frame of that camera was more than the tolerance away
    far_frames: dict[str, int] = field(default_factory=dict)


def tolerance_ns(fps: int) -> int:
    """How far another camera's frame may be from a row's ``t_ns`` before it counts as far: half a period."""
    return int(round(0.5e9 / fps))


@dataclass
class _Episode:
    """One episode's per-frame arrays (n frames) and its metadata."""

    t_ns: np.ndarray  # (n,) int64
    log_frame: np.ndarray  # (n,) int64
    state: np.ndarray  # (n, 5) float32
    goal: np.ndarray  # (n, 3) float32
    action: np.ndarray  # (n, 3 T) float32
    action_valid: np.ndarray  # (n, T) bool
    behavior: list[str | None]
    split: list[str]
    keep: np.ndarray  # (n,) bool
    weight: np.ndarray  # (n,) float32
    #: per camera (the selected one first), its n frames, (H, W, 3) uint8, at the camera's size in the dataset
    images: dict[str, Callable[[], Iterator[np.ndarray]]]
    meta: dict
    #: per other camera, its (n,) frame numbers and (n,) frame time minus t_ns (ns)
    other_frames: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_ns)


def export_lerobot(
    catalog: str | os.PathLike,
    out: str | os.PathLike,
    *,
    expansions: str | os.PathLike | None = None,
    fps: int = 5,
    camera: str | None = None,
    cameras: str | Sequence[str] | None = None,
    size: tuple[int, int] | None = None,
    future: int = 40,
    step_s: float = 0.2,
    logs: Iterable[str | os.PathLike] | None = None,
    roles: dict[str, str] | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> LeRobotExport:
    """Write ``catalog``'s samples as a LeRobotDataset folder ``out`` (which must not exist, or be empty).

    expansions: a ``mimic expand`` folder whose ``ok`` samples of the catalog's rows become corrective
    episodes (needs ``fps`` 5, their rate); fps: frames per second; camera: the log's camera that is the
    first video feature (``observation.images.<camera>``; default the catalog's camera of each log, else the
    log's default camera, whose name is ``front`` where its topic names none); cameras: ``"all"`` (every
    camera of the first log) or camera names, each another video feature beside the selected one (default:
    none); size: (width, height) of every camera's frames (default: each camera's own in the first log, each
    side rounded down to even); future, step_s: the action's waypoints; logs: where the catalog's logs are
    (default: where they were curated from, then the catalog's folder); roles: topic role overrides;
    progress(done, total, name) after each episode.
    A camera a log lacks is a ConfigError naming the log and its cameras. The folder appears complete or not
    at all (it is written beside ``out`` and renamed).
    """
    t0 = time.monotonic()
    catalog, out = Path(catalog), Path(out)
    wanted = _check_args(out, fps, camera, cameras, size, future, step_s, expansions)
    df = read_catalog(catalog)
    names = df["log"].unique().sort().to_list()
    roots = [Path(r) for r in logs] if logs else catalog_log_roots(catalog)
    paths = resolve_log_keys(names, roots)
    missing = [n for n in names if n not in paths]
    if missing:
        raise ConfigError(f"{catalog}: log {missing[0]} not found under {', '.join(map(str, roots))} (give --logs)")
    curated = catalog_cameras(df)
    corrective = _corrective_index(Path(expansions), df) if expansions is not None else None
    split_of = {
        r["log"]: r["split"] for r in df.group_by("log").agg(pl.col("split").mode().first()).iter_rows(named=True)
    }
    order = sorted(names, key=lambda n: (_split_rank(split_of[n]), split_of[n], n))
    samples_of: dict[str, list[dict]] = {}
    for r in corrective.iter_rows(named=True) if corrective is not None else ():
        samples_of.setdefault(r["log"], []).append(r)
    plan: list[tuple[str, str, str | dict]] = []  # (split, kind, what): each log, then its corrective samples
    for n in order:
        plan.append((split_of[n], "log", n))
        plan += [(split_of[n], "corrective", r) for r in samples_of.get(n, [])]

    tmp = temp_path_for(out)
    tmp.mkdir(parents=True)
    try:
        w: _Writer | None = None
        sizes: dict[str, tuple[int, int]] = {}
        first: _Log | None = None
        opened: dict[str, _Log] = {}
        for i, (sp, kind, what) in enumerate(plan):
            row = what if isinstance(what, dict) else {"log": what}
            name = str(row["log"])
            if name not in opened:  # a log's corrective samples follow it: keep one log open at a time
                lg = _open_log(paths[name], name, roles, camera or curated.get(name), wanted)
                if first is None:
                    first = lg
                    sizes = {c: (size[0], size[1]) if size else s for c, s in lg.sizes.items()}
                    w = _Writer(tmp, fps, lg.cameras, future, step_s)
                else:
                    _same_cameras(first, lg)
                if samples_of.get(name) and camera is not None:
                    shown = curated.get(name) or _default_camera(lg.path, roles)
                    if shown != camera:
                        raise ConfigError(
                            f"{lg.path}: its corrective samples show camera {shown}, not --camera {camera} "
                            "(export them with that camera, or without --expansions)"
                        )
                opened = {name: lg}
            lg = opened[name]
            assert w is not None
            if kind == "log":
                ep = _log_episode(lg, df.filter(pl.col("log") == name), fps, sizes, future, step_s, sp)
            else:
                assert expansions is not None
                ep = _corrective_episode(lg, row, Path(expansions), sizes, future, step_s, fps, sp)
            w.add(ep, sizes)
            if progress is not None:
                progress(i + 1, len(plan), name if kind == "log" else str(row["id"]))
        if w is None or not w.episodes:
            raise ConfigError(f"{catalog}: no catalog rows to export")
        res = w.finish(catalog, expansions)
        if out.exists():
            out.rmdir()  # checked empty above
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    res.path = out
    res.seconds = time.monotonic() - t0
    return res


# -- inputs ----------------------------------------------------------------------------------------------


def _check_args(
    out: Path, fps: int, camera: str | None, cameras, size, future: int, step_s: float, expansions
) -> list[str] | None:
    """The arguments checked; returns the other cameras asked for (None: all of them)."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"{out}: exists and is not an empty folder; give a new folder for the dataset")
    if not isinstance(fps, int) or not 1 <= fps <= 60:
        raise ConfigError(f"--fps {fps}: give a whole number of frames per second in [1, 60]")
    if camera is not None and not _camera_name_ok(camera):
        raise ConfigError(f"--camera {camera!r}: a camera name is letters, digits, _ and - (it names a feature)")
    wanted: list[str] | None
    if cameras is None:
        wanted = []
    elif isinstance(cameras, str) and cameras.strip() == "all":
        wanted = None
    else:
        wanted = [c.strip() for c in (cameras.split(",") if isinstance(cameras, str) else cameras)]
        bad = next((c for c in wanted if not _camera_name_ok(c)), None)
        if bad is not None or not wanted:
            raise ConfigError(
                f"--cameras {bad if bad is not None else ''!r}: give all, or camera names (letters, digits, _ "
                "and -) separated by commas"
            )
    if size is not None and (len(size) != 2 or min(size) < 2 or size[0] % 2 or size[1] % 2):
        raise ConfigError(f"--size {size[0]}x{size[1]}: width and height must be even numbers >= 2 (H.264 in 4:2:0)")
    if future < 1 or step_s <= 0:
        raise ConfigError(f"future {future} x {step_s} s: give at least one waypoint a positive step apart")
    if expansions is not None and fps != 5:
        raise ConfigError(f"--fps {fps}: corrective samples are 5 Hz windows; export them with --fps 5")
    return wanted


def _camera_name_ok(name: str) -> bool:
    return bool(name) and all(c.isalnum() or c in "_-" for c in name)


def _split_rank(split: str) -> int:
    return SPLITS.index(split) if split in SPLITS else len(SPLITS)


def _corrective_index(expansions: Path, df: pl.DataFrame) -> pl.DataFrame:
    idx_path = expansions / "index.parquet"
    if not idx_path.is_file():
        raise ConfigError(f"{idx_path}: no expansion index (run mimic expand first)")
    try:
        idx = pl.read_parquet(idx_path)
    except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
        raise ConfigError(f"{idx_path}: not a parquet index ({type(e).__name__})") from None
    if "status" not in idx.columns or "path" not in idx.columns:
        raise ConfigError(f"{idx_path}: not an expansion index (no status or path column)")
    ok = idx.filter(pl.col("status") == "ok").drop("split", "behavior", "weight", strict=False)
    keys = df.select("log", "t_ns", "split", "behavior", "weight", "goal_x", "goal_y")
    return ok.join(keys, on=["log", "t_ns"], how="inner").sort("log", "t_ns", "alpha", "style")


@dataclass
class _Log:
    """A log's trajectory and frame times (as the policy's dataset keeps them), its roles and cameras."""

    data: LogData
    roles: dict[str, str] | None
    #: the cameras exported (their feature names), the selected one first
    cameras: list[str]
    #: per camera, its (width, height), each rounded down to even
    sizes: dict[str, tuple[int, int]]
    #: the camera to open the log with (None: its default one)
    selected: str | None = None
    #: per other camera, its frames' times
    other_t_ns: dict[str, np.ndarray] = field(default_factory=dict)
    #: every camera of the log, for messages
    have: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.data.name

    @property
    def path(self) -> Path:
        return self.data.path


def _even(img: np.ndarray) -> tuple[int, int]:
    return int(img.shape[1]) // 2 * 2, int(img.shape[0]) // 2 * 2


def _open_log(path: Path, key: str, roles: dict[str, str] | None, camera: str | None, wanted: list[str] | None) -> _Log:
    """The log with camera ``camera`` selected (None: its default) and the other cameras ``wanted`` (None:
    all); a ConfigError naming the log and its cameras where it lacks one."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # recovered damage was reported when the log was curated
        with open_log(path, roles=roles, camera=camera) as log:
            traj = log.trajectory
            motion = estimate_motion(traj)
            frame_t = log.frames.t_ns.copy()  # NoCameraError (naming the log) without a camera
            main = log.camera_name or fmt.DEFAULT_CAMERA
            sizes = {main: _even(log.frames.image(0))}
            others = [c for c in (log.other_cameras if wanted is None else wanted) if c != main]
            other_t = {}
            for c in dict.fromkeys(others):
                fr = log.frames_of(c)  # a ConfigError naming the log and its cameras where it has none of c
                if not len(fr):
                    raise ConfigError(f"{path}: camera {c} has no frames")
                other_t[c] = fr.t_ns.copy()
                sizes[c] = _even(fr.image(0))
            cam = camera_vector(log.camera, log.mount)
            have = [c.name for c in log.cameras]
    data = LogData(key, path, traj, motion.t_s, motion.yaw, frame_t, cam, None, camera)
    return _Log(data, roles, [main, *other_t], sizes, camera, other_t, have)


def _default_camera(path: Path, roles: dict[str, str] | None) -> str:
    """The name of the log's default camera (its samples' camera where the catalog names none)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(path, roles=roles) as log:
            return log.camera_name or fmt.DEFAULT_CAMERA


def _same_cameras(first: _Log, lg: _Log) -> None:
    """Every log exports the first log's cameras (the selected one the same; the others in any order)."""
    if lg.cameras[0] != first.cameras[0] or set(lg.cameras) != set(first.cameras):
        have = ", ".join(lg.have) or "none"
        raise ConfigError(
            f"{lg.path}: exports cameras {', '.join(lg.cameras)} where {first.path.name} exports "
            f"{', '.join(first.cameras)} (cameras: {have}); give --camera and --cameras NAME,NAME that every log has"
        )


def _resize(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if (img.shape[1], img.shape[0]) == tuple(size):
        return img
    return cv2.resize(img, tuple(size), interpolation=cv2.INTER_AREA)


def _nearest(sorted_t: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the value of ``sorted_t`` nearest each ``t``."""
    j = np.clip(np.searchsorted(sorted_t, t), 1, max(1, len(sorted_t) - 1))
    if len(sorted_t) == 1:
        return np.zeros(len(t), np.int64)
    left = sorted_t[j - 1]
    return np.where(np.abs(t - left) <= np.abs(sorted_t[j] - t), j - 1, j).astype(np.int64)


# -- episodes --------------------------------------------------------------------------------------------


def _futures(ld: LogData, t_ns: np.ndarray, now: dict, future: int, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    steps = np.round(np.arange(1, future + 1) * step_s * 1e9).astype(np.int64)
    f = ld.states(t_ns[:, None] + steps[None, :])
    ex, ey, epsi = to_ego(f["x"], f["y"], f["yaw"], now["x"][:, None], now["y"][:, None], now["yaw"][:, None])
    valid = f["valid"] & np.isfinite(ex) & np.isfinite(ey) & np.isfinite(epsi)
    act = np.stack([ex, ey, epsi], -1)
    act[~valid] = 0.0
    return act.reshape(len(t_ns), -1).astype(np.float32), valid


def _camera_images(
    lg: _Log, name: str, frames: np.ndarray, size: tuple[int, int]
) -> Callable[[], Iterator[np.ndarray]]:
    """Camera ``name``'s frames ``frames`` of the log, resized, as the writer reads them (the log opened then)."""

    def images() -> Iterator[np.ndarray]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # recovered damage was reported when the log was curated
            with open_log(lg.path, roles=lg.roles, camera=lg.selected) as log:
                fr = log.frames if name == lg.cameras[0] else log.frames_of(name)
                for k in frames:
                    yield _resize(fr.image(int(k)), size)

    return images


def _other_frames(lg: _Log, t_ns: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per other camera, its frame nearest each time and that frame's time minus it."""
    out = {}
    for c, t in lg.other_t_ns.items():
        k = _nearest(t, t_ns)
        out[c] = (k, t[k].astype(np.int64) - t_ns)
    return out


def _log_episode(
    lg: _Log,
    rows: pl.DataFrame,
    fps: int,
    sizes: dict[str, tuple[int, int]],
    future: int,
    step_s: float,
    split: str,
) -> _Episode:
    ld = lg.data
    t_rows = rows["t_ns"].to_numpy().astype(np.int64)
    period = 1e9 / fps
    n = int(math.floor((t_rows[-1] - t_rows[0]) / period + 1e-6)) + 1
    grid = t_rows[0] + np.round(np.arange(n) * period).astype(np.int64)
    frames = _nearest(ld.frame_t_ns, grid)
    t_fr = ld.frame_t_ns[frames].astype(np.int64)
    now = ld.states(t_fr)
    state = np.nan_to_num(np.stack([now["v"], now["w"], now["x"], now["y"], now["yaw"]], -1)).astype(np.float32)
    action, valid = _futures(ld, t_fr, now, future, step_s)
    j = _nearest(t_rows, t_fr)
    near = np.abs(t_rows[j] - t_fr) <= CATALOG_PERIOD_NS // 2
    goal = np.stack([rows[c].to_numpy() for c in ("goal_d", "goal_cos", "goal_sin")], 1).astype(np.float64)[j]
    goal[~(near & np.isfinite(goal).all(1))] = (0.0, 1.0, 0.0)
    beh = rows["behavior"].to_list()
    sp = rows["split"].to_list()
    keep = rows["keep"].fill_null(False).to_numpy().astype(bool)[j] & near
    weight = np.where(near, rows["weight"].fill_null(0.0).to_numpy()[j], 0.0).astype(np.float32)
    others = _other_frames(lg, t_fr)
    images = {lg.cameras[0]: _camera_images(lg, lg.cameras[0], frames, sizes[lg.cameras[0]])}
    images.update({c: _camera_images(lg, c, k, sizes[c]) for c, (k, _dt) in others.items()})

    return _Episode(
        t_ns=t_fr,
        log_frame=frames,
        state=state,
        goal=goal.astype(np.float32),
        action=action,
        action_valid=valid,
        behavior=[beh[k] if ok else None for k, ok in zip(j, near, strict=True)],
        split=[sp[k] if ok else split for k, ok in zip(j, near, strict=True)],
        keep=keep,
        weight=weight,
        images=images,
        meta={"log": ld.name, "source": "log", "is_corrective": False, "split": split, "sample_id": None},
        other_frames=others,
    )


def _goal_in(gx, gy, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(d, cos phi, sin phi) of the world goal in each ego frame (x, y, yaw); (0, 1, 0) without a goal."""
    n = len(x)
    if gx is None or gy is None or not (math.isfinite(gx) and math.isfinite(gy)):
        return np.tile(np.array([0.0, 1.0, 0.0], np.float32), (n, 1))
    ex, ey, _ = to_ego(np.full(n, gx), np.full(n, gy), np.zeros(n), x, y, yaw)
    d = np.hypot(ex, ey)
    phi = np.arctan2(ey, ex)
    far = d > 1e-6
    return np.stack([d, np.where(far, np.cos(phi), 1.0), np.where(far, np.sin(phi), 0.0)], 1).astype(np.float32)


def _corrective_episode(
    lg: _Log,
    row: dict,
    expansions: Path,
    sizes: dict[str, tuple[int, int]],
    future: int,
    step_s: float,
    fps: int,
    split: str,
) -> _Episode:
    ld = lg.data
    path = expansions / row["path"]
    if not path.is_file():
        raise ConfigError(f"{path}: corrective sample {row['id']} of the index is missing")
    s = load_sample(path)
    th = int(s["images"].shape[0])
    poses = np.asarray(s["poses"], np.float64)  # (M, 3) shifted world x, y, yaw at 5 Hz
    m = len(poses)
    t_fr = np.asarray(s["t_ns"][:th], np.int64)
    st = ld.states(t_fr)
    dyaw = np.gradient(np.unwrap(np.asarray(s["yaw_offset"], np.float64)), 1.0 / fps)[:th]
    hx, hy, hyaw = poses[:th, 0], poses[:th, 1], poses[:th, 2]
    state = np.stack([st["v"], st["w"] + dyaw, hx, hy, hyaw], -1)
    per = max(1, int(round(step_s * fps)))  # pose rows per waypoint
    idx = np.arange(th)[:, None] + per * np.arange(1, future + 1)[None, :]
    valid = idx < m
    p = poses[np.minimum(idx, m - 1)]
    ex, ey, epsi = to_ego(p[..., 0], p[..., 1], p[..., 2], hx[:, None], hy[:, None], hyaw[:, None])
    act = np.stack([ex, ey, epsi], -1)
    act[~valid] = 0.0
    keep = np.zeros(th, bool)
    keep[-1] = True
    views = s["images"]
    main = lg.cameras[0]

    def rendered() -> Iterator[np.ndarray]:
        for v in views:
            yield _resize(v, sizes[main])

    # the other cameras are not re-rendered: the log's frame nearest each view's time, unshifted
    others = _other_frames(lg, t_fr)
    images = {main: rendered}
    images.update({c: _camera_images(lg, c, k, sizes[c]) for c, (k, _dt) in others.items()})

    return _Episode(
        t_ns=t_fr,
        log_frame=np.asarray(s["frames"][:th], np.int64),
        state=np.nan_to_num(state).astype(np.float32),
        goal=_goal_in(row.get("goal_x"), row.get("goal_y"), hx, hy, hyaw),
        action=act.reshape(th, -1).astype(np.float32),
        action_valid=valid,
        behavior=[row["behavior"]] * th,
        split=[row["split"]] * th,
        keep=keep,
        weight=np.where(keep, float(row["weight"] or 0.0), 0.0).astype(np.float32),
        images=images,
        meta={
            "log": row["log"],
            "source": "corrective",
            "is_corrective": True,
            "split": split,  # its log's, whose episode it follows
            "sample_id": row["id"],
            "sample_t_ns": int(row["t_ns"]),
            "alpha_used": row.get("alpha_used"),
            "style": row.get("style"),
        },
        other_frames=others,
    )


# -- the writer ------------------------------------------------------------------------------------------


def _features(cameras: list[str], sizes: dict[str, tuple[int, int]], future: int, step_s: float) -> dict:
    videos = {
        fmt.video_key(c): {
            "dtype": "video",
            "shape": [sizes[c][1], sizes[c][0], 3],
            "names": ["height", "width", "channels"],
            "info": None,
        }
        for c in cameras
    }
    return {
        **videos,
        fmt.STATE_KEY: {"dtype": "float32", "shape": [len(fmt.STATE_NAMES)], "names": list(fmt.STATE_NAMES)},
        fmt.GOAL_KEY: {"dtype": "float32", "shape": [len(fmt.GOAL_NAMES)], "names": list(fmt.GOAL_NAMES)},
        fmt.ACTION_KEY: {"dtype": "float32", "shape": [3 * future], "names": fmt.action_names(future, step_s)},
        fmt.ACTION_VALID_KEY: {
            "dtype": "bool",
            "shape": [future],
            "names": [f"valid@+{k * step_s:g}s" for k in range(1, future + 1)],
        },
        "is_corrective": {"dtype": "bool", "shape": [1], "names": None},
        "behavior": {"dtype": "string", "shape": [1], "names": None},
        "split": {"dtype": "string", "shape": [1], "names": None},
        "keep": {"dtype": "bool", "shape": [1], "names": None},
        "weight": {"dtype": "float32", "shape": [1], "names": None},
        "t_ns": {"dtype": "int64", "shape": [1], "names": None},
        "log_frame": {"dtype": "int64", "shape": [1], "names": None},
        **{fmt.LOG_FRAME_PREFIX + c: {"dtype": "int64", "shape": [1], "names": None} for c in cameras[1:]},
        **{fmt.CAMERA_DT_PREFIX + c: {"dtype": "float32", "shape": [1], "names": None} for c in cameras[1:]},
        **{k: dict(v) for k, v in fmt.DEFAULT_FEATURES.items()},
    }


def _arrow_type(ft: dict) -> pa.DataType:
    base = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}[ft["dtype"]]
    return base if list(ft["shape"]) == [1] else pa.list_(base, int(ft["shape"][0]))


class _Writer:
    """Appends episodes to the dataset folder: data rows, a video per episode and camera, the episodes' rows
    and stats."""

    def __init__(self, root: Path, fps: int, cameras: list[str], future: int, step_s: float) -> None:
        self.root, self.fps, self.cameras, self.future, self.step_s = root, fps, cameras, future, step_s
        self.keys = [fmt.video_key(c) for c in cameras]
        self.features: dict | None = None
        self.schema: pa.Schema | None = None
        self.episodes: list[dict] = []
        self.stats: list[dict[str, Stats]] = []
        self.tasks: dict[str, int] = {}
        self.frames = 0
        self.data_file = (0, 0)
        self.data_writer: pq.ParquetWriter | None = None
        self.data_bytes = 0
        self.sizes: dict[str, tuple[int, int]] = {}
        self.far = dict.fromkeys(cameras[1:], 0)

    def _task(self, behavior: str | None) -> int:
        text = fmt.TASKS.get(behavior or "", fmt.DEFAULT_TASK)
        return self.tasks.setdefault(text, len(self.tasks))

    def add(self, ep: _Episode, sizes: dict[str, tuple[int, int]]) -> None:
        if self.features is None:
            self.sizes = dict(sizes)
            self.features = _features(self.cameras, sizes, self.future, self.step_s)
            self.schema = pa.schema([(k, _arrow_type(ft)) for k, ft in self.features.items() if ft["dtype"] != "video"])
        e, n = len(self.episodes), len(ep)
        task = np.array([self._task(b) for b in ep.behavior], np.int64)
        cols = {
            fmt.STATE_KEY: ep.state,
            fmt.GOAL_KEY: ep.goal,
            fmt.ACTION_KEY: ep.action,
            fmt.ACTION_VALID_KEY: ep.action_valid,
            "is_corrective": np.full(n, bool(ep.meta["is_corrective"])),
            "behavior": ep.behavior,
            "split": ep.split,
            "keep": ep.keep,
            "weight": ep.weight,
            "t_ns": ep.t_ns,
            "log_frame": ep.log_frame,
            "timestamp": (np.arange(n) / self.fps).astype(np.float32),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, e, np.int64),
            "index": self.frames + np.arange(n, dtype=np.int64),
            "task_index": task,
        }
        far_ns = tolerance_ns(self.fps)
        for c in self.cameras[1:]:
            fr, dt = ep.other_frames[c]
            cols[fmt.LOG_FRAME_PREFIX + c] = np.asarray(fr, np.int64)
            cols[fmt.CAMERA_DT_PREFIX + c] = (np.asarray(dt, np.float64) / 1e6).astype(np.float32)
            self.far[c] += int((np.abs(dt) > far_ns).sum())
        assert self.schema is not None
        arrays = []
        for f in self.schema:
            v = cols[f.name]
            if pa.types.is_fixed_size_list(f.type):
                a = np.ascontiguousarray(v)
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1]))
            else:
                arrays.append(pa.array(v, type=f.type))
        table = pa.Table.from_arrays(arrays, schema=self.schema)
        chunk, file = self._data_file(table.nbytes)
        assert self.data_writer is not None
        self.data_writer.write_table(table)
        self.data_bytes += table.nbytes

        # the videos: one file per episode and camera
        vchunk, vfile = divmod(e, fmt.CHUNKS_SIZE)
        st: dict[str, Stats] = {}
        for cam, key in zip(self.cameras, self.keys, strict=True):
            st[key] = self._video(ep, cam, key, vchunk, vfile)
        for k, ft in self.features.items():
            if ft["dtype"] in ("video", "string"):
                continue
            st[k] = feature_stats(np.asarray(cols[k], np.float64))
        self.stats.append(st)
        tasks = sorted(set(task.tolist()))
        names = {i: t for t, i in self.tasks.items()}
        row = {
            "episode_index": e,
            "tasks": [names[i] for i in tasks],
            "length": n,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "dataset_from_index": self.frames,
            "dataset_to_index": self.frames + n,
        }
        for key in self.keys:
            row[f"videos/{key}/chunk_index"] = vchunk
            row[f"videos/{key}/file_index"] = vfile
            row[f"videos/{key}/from_timestamp"] = 0.0
            row[f"videos/{key}/to_timestamp"] = n / self.fps
        row |= {
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "log": ep.meta["log"],
            "source": ep.meta["source"],
            "is_corrective": ep.meta["is_corrective"],
            "split": ep.meta["split"],
            "sample_id": ep.meta.get("sample_id"),
            "sample_t_ns": ep.meta.get("sample_t_ns"),
            "alpha_used": ep.meta.get("alpha_used"),
            "style": ep.meta.get("style"),
            "start_ns": int(ep.t_ns[0]),
            "end_ns": int(ep.t_ns[-1]),
        }
        if len(self.cameras) > 1:  # the cameras whose frames are the log's, not re-rendered along the shift
            row["unshifted_cameras"] = list(self.cameras[1:]) if ep.meta["is_corrective"] else []
        for k, s in st.items():
            for name, v in s.items():
                row[f"stats/{k}/{name}"] = np.asarray(v).tolist()
        self.episodes.append(row)
        self.frames += n

    def _video(self, ep: _Episode, camera: str, key: str, vchunk: int, vfile: int) -> Stats:
        """Encode the episode's frames of one camera; returns their image stats."""
        n = len(ep)
        vpath = self.root / fmt.VIDEO_PATH.format(video_key=key, chunk_index=vchunk, file_index=vfile)
        vpath.parent.mkdir(parents=True, exist_ok=True)
        pick = set(np.unique(np.round(np.linspace(0, n - 1, min(n, 100))).astype(int)).tolist())
        sampled: list[np.ndarray] = []

        def frames() -> Iterator[np.ndarray]:
            for i, img in enumerate(ep.images[camera]()):
                if i in pick:
                    sampled.append(img[::2, ::2] if max(img.shape[:2]) > 320 else img)
                yield img

        wrote = encode_video(vpath, frames(), self.fps, *self.sizes[camera])
        if wrote != n:
            raise ConfigError(f"{ep.meta['log']}: {wrote} frames of camera {camera} for {n} rows")
        st = image_stats(np.stack(sampled))
        st["count"] = np.array([n], np.int64)
        return st

    def _data_file(self, nbytes: int) -> tuple[int, int]:
        if self.data_writer is not None and self.data_bytes + nbytes > fmt.DATA_FILES_SIZE_MB * 1024 * 1024:
            self.data_writer.close()
            self.data_writer = None
            c, f = self.data_file
            self.data_file = (c + 1, 0) if f == fmt.CHUNKS_SIZE - 1 else (c, f + 1)
            self.data_bytes = 0
        if self.data_writer is None:
            c, f = self.data_file
            path = self.root / fmt.DATA_PATH.format(chunk_index=c, file_index=f)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.data_writer = pq.ParquetWriter(path, self.schema, compression="snappy")
        return self.data_file

    def finish(self, catalog: Path, expansions) -> LeRobotExport:
        assert self.features is not None and self.data_writer is not None
        self.data_writer.close()
        root = self.root
        for key in self.keys:
            first_video = root / fmt.VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            self.features[key]["info"] = video_info(first_video)
        # episodes
        ep_path = root / fmt.EPISODES_PATH.format(chunk_index=0, file_index=0)
        ep_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), ep_path, compression="snappy")
        # tasks: a pandas frame indexed by the task text, as LeRobot's load_tasks (pandas.read_parquet) reads it
        texts = sorted(self.tasks, key=self.tasks.__getitem__)
        tasks = pa.table({"task_index": pa.array([self.tasks[t] for t in texts], pa.int64()), "task": texts})
        tasks = tasks.replace_schema_metadata({b"pandas": json.dumps(_pandas_meta()).encode()})
        pq.write_table(tasks, root / fmt.TASKS_PATH)
        # stats
        stats = {k: to_json(aggregate([s[k] for s in self.stats])) for k in self.stats[0]}
        (root / fmt.STATS_PATH).write_text(json.dumps(stats, indent=4))
        splits: dict[str, str] = {}
        for e, row in enumerate(self.episodes):
            sp = row["split"]
            lo = int(splits[sp].split(":")[0]) if sp in splits else e
            splits[sp] = f"{lo}:{e + 1}"
        n_corr = sum(1 for r in self.episodes if r["is_corrective"])
        info = {
            "codebase_version": fmt.CODEBASE_VERSION,
            "robot_type": ROBOT_TYPE,
            "total_episodes": len(self.episodes),
            "total_frames": self.frames,
            "total_tasks": len(self.tasks),
            "chunks_size": fmt.CHUNKS_SIZE,
            "data_files_size_in_mb": fmt.DATA_FILES_SIZE_MB,
            "video_files_size_in_mb": fmt.VIDEO_FILES_SIZE_MB,
            "fps": self.fps,
            "splits": splits,
            "data_path": fmt.DATA_PATH,
            "video_path": fmt.VIDEO_PATH,
            "features": self.features,
            "mimic": {
                "catalog": str(catalog),
                "expansions": None if expansions is None else str(expansions),
                "corrective_episodes": n_corr,
                "action": f"{self.future} waypoints (x m, y m, yaw rad) every {self.step_s:g} s in the frame's "
                "ego frame (x forward, y left), flattened x1, y1, yaw1, x2, ...",
                "state": "v m/s, w rad/s, x m, y m, yaw rad (world frame, yaw unwrapped)",
                "goal": "d m, cos phi, sin phi of the catalog's goal in the frame's ego frame",
            },
        }
        if len(self.cameras) > 1:
            mimic = info["mimic"]
            assert isinstance(mimic, dict)
            mimic["cameras"] = {
                "selected": self.cameras[0],
                "others": self.cameras[1:],
                "frames": "each other camera's frame nearest the row's t_ns (the selected camera's frame time); "
                f"camera_dt_ms.<camera> says how far it is, beyond {tolerance_ns(self.fps) / 1e6:g} ms its "
                "nearest frame is repeated",
                "far_frames": dict(self.far),
                "corrective": "only the selected camera is re-rendered; the others show the log's frames",
            }
        (root / fmt.INFO_PATH).write_text(json.dumps(info, indent=4))
        size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
        w, h = self.sizes[self.cameras[0]]
        return LeRobotExport(
            root,
            self.fps,
            self.keys[0],
            w,
            h,
            episodes=len(self.episodes),
            corrective_episodes=n_corr,
            frames=self.frames,
            tasks=len(self.tasks),
            bytes=size,
            splits=splits,
            video_keys=list(self.keys),
            far_frames=dict(self.far),
        )


def _pandas_meta() -> dict:
    """The ``pandas`` schema metadata that makes ``pandas.read_parquet`` index the tasks by their text."""
    return {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": None}
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "mimic-toolkit"},
        "pandas_version": "2.3.3",
    }
