"""The policy's dataset: one entry point over a curation catalog and, optionally, ``mimic expand`` outputs.

A sample is one 5 Hz catalog row (``regular``) or one expanded corrective
sample (``recovery``: history views re-rendered from laterally shifted poses,
label = the shifted future that leads back to the recorded path). Its arrays,
with T_h history frames (oldest first, the last is the current frame) and
T future steps at 5 Hz (step k at t + 0.2 k s):

- ``images`` (T_h, 3, S, S) uint8 RGB, from the per-log frame cache
  (:mod:`.frame_cache`) or the expanded sample's views resized to S;
- ``frame_dt`` (T_h,) float32 s: each history frame's time minus the current
  frame's (<= 0, last = 0);
- ``ego`` (T_h, 4) float32: [v m/s, w rad/s, x m, y m] per history frame,
  x, y that frame's position in the current ego frame (last row x = y = 0);
- ``goal`` (3,) float32: (d m, cos phi, sin phi) in the current ego frame;
- ``camera`` (16,) float32: :func:`camera_vector`;
- ``future`` (T, 3) float32: waypoints (x m, y m, psi rad) in the current ego
  frame (x forward, y left; psi wrapped to [-pi, pi));
- ``valid`` (T,) bool: False where the trajectory has ended (or a time gap);
- ``weight`` () float32: the catalog's sample weight (loss weighting).

Poses are the log's trajectory with the curation's de-flipped heading
(:func:`mimic_core.curation.motion.estimate_motion`); ``v`` and ``w`` are its
velocities. The catalog stores no smoothed windows, so the future is the
recorded trajectory; ``DataConfig(smooth_future=True)`` applies the
curation's constant-speed smoothing (:func:`~mimic_core.curation.smoothing.smooth_window`)
to each (T_h + T) window first, and takes ``future_smoothed`` of expanded
samples.

Which rows: the catalog's ``keep`` rows of the asked split, with the split
chosen by :mod:`.splits` (whole logs, or time blocks within logs on small
catalogs). Corrective samples are the expansion index's ``ok`` rows whose
(log, t_ns) is such a row. Online-correction samples (``online=``: a ``mimic
collect-online`` folder, :mod:`.online`) are a policy's own closed-loop states
labelled by the privileged expert. Mixing is done by :class:`StepSampler`: each batch
has ``round(corrective_ratio * B)`` corrective samples and ``round(online_ratio * B)``
online ones. Sensor augmentation
(``relight=True``) relights a regular sample's history frames with one
random style (:mod:`mimic_core.expansion.relight`, foreground from the cache's
masks kept at ``alpha_f``) with probability ``relight_p``; expanded samples
carry the relit variants ``mimic expand --relight`` made.

A dataset item is ``dataset[index]`` or ``dataset[(index, aug_seed)]`` (the
augmentation's random draws come from ``aug_seed``, so batches are the same
whatever the number of loader workers); :func:`collate` stacks items into the
batch dict the model reads plus a list of per-sample metadata
(sample_id, log, t_ns, frame, split, subset, behavior).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import polars as pl
import torch
from torch.utils.data import Dataset, Sampler

from mimic_core.curation.catalog import catalog_cameras, catalog_log_roots, scan_catalog
from mimic_core.curation.motion import estimate_motion
from mimic_core.curation.smoothing import smooth_window
from mimic_core.curation.splits import SplitConfig, SplitInfo, assign_splits
from mimic_core.errors import ConfigError
from mimic_core.expansion.dataset import find_log_paths, load_sample
from mimic_core.expansion.relight import Relighting, get_style
from mimic_core.geometry import Camera, CameraMount, KannalaBrandtCamera, wrap_angle
from mimic_core.io import open_log
from mimic_core.io.trajectory import EgoTrajectory
from mimic_core.train.errors import DataError
from mimic_core.train.feature_cache import open_features
from mimic_core.train.frame_cache import default_cache_dir, ensure_cache, nearest_rows, open_cache
from mimic_core.train.online import OnlineSamples

#: relighting styles drawn by the sensor augmentation
AUGMENT_STYLES = ("night", "dusk", "overcast", "low_sun", "rain", "warm", "cool")
NEEDED_COLUMNS = ("log", "t_ns", "frame", "keep", "weight", "split", "behavior", "goal_d", "goal_cos", "goal_sin")


def camera_vector(calibration: Camera, mount: CameraMount) -> np.ndarray:
    """The camera vector c (16,) float32 the model reads.

    [fx/W, fy/H, cx/W, cy/H, k1, k2, k3, k4, x, y, z, yaw, pitch, roll, model, 0]:
    intrinsics normalised by the calibration's image size (so unchanged by a
    resize); distortion (Kannala-Brandt k1..k4; a pinhole's k1, k2, k3 and 0,
    its tangential p1, p2 left out); the camera centre relative to the robot
    centre in the ego frame (m); the mount's yaw, pitch, roll (rad); model 1
    for a fisheye (Kannala-Brandt), 0 for a pinhole; one zero of padding.
    """
    W, H = float(calibration.width), float(calibration.height)
    fisheye = isinstance(calibration, KannalaBrandtCamera)  # model "kannala_brandt"
    d = (
        [calibration.k1, calibration.k2, calibration.k3, calibration.k4]
        if isinstance(calibration, KannalaBrandtCamera)
        else [calibration.k1, calibration.k2, calibration.k3, 0.0]
    )
    return np.array(
        [
            calibration.fx / W,
            calibration.fy / H,
            calibration.cx / W,
            calibration.cy / H,
            *d,
            mount.x,
            mount.y,
            mount.z,
            mount.yaw,
            mount.pitch,
            mount.roll,
            1.0 if fisheye else 0.0,
            0.0,
        ],
        np.float32,
    )


@dataclass(frozen=True)
class DataConfig:
    """What a sample holds and how samples are drawn (see the module docstring).

    history: T_h; image_size: S (square); future: T; sample_hz: the step rate.
    """

    history: int = 16
    image_size: int = 256
    future: int = 40
    sample_hz: float = 5.0
    corrective_ratio: float = 0.0
    #: share of each batch drawn from online-correction samples (when the dataset has any)
    online_ratio: float = 0.0
    #: online samples: a yielding one weighs at most this many times another (:class:`OnlineSamples`)
    yield_weight_max: float = 5.0
    relight: bool = False
    relight_p: float = 0.5
    relight_styles: tuple[str, ...] = AUGMENT_STYLES
    smooth_future: bool = False
    #: ``catalog``: each sample weighs its catalog weight in the loss; ``uniform``: every sample 1
    sample_weights: str = "catalog"
    split: SplitConfig = field(default_factory=SplitConfig)

    def __post_init__(self) -> None:

        if not isinstance(self.history, int) or not 1 <= self.history <= 64:
            raise ConfigError(f"data config: history must be an integer in [1, 64], got {self.history!r}")
        if not isinstance(self.image_size, int) or not 8 <= self.image_size <= 1024:
            raise ConfigError(f"data config: image_size must be an integer in [8, 1024], got {self.image_size!r}")
        if not isinstance(self.future, int) or self.future < 1:
            raise ConfigError(f"data config: future must be an integer >= 1, got {self.future!r}")
        if not 0.0 <= self.corrective_ratio <= 1.0:
            raise ConfigError(f"data config: corrective_ratio must be in [0, 1], got {self.corrective_ratio!r}")
        if not 0.0 <= self.online_ratio <= 1.0 or self.corrective_ratio + self.online_ratio > 1.0:
            raise ConfigError(
                f"data config: online_ratio must be in [0, 1] and leave room for corrective_ratio, got "
                f"{self.online_ratio!r}"
            )
        if self.sample_weights not in ("catalog", "uniform"):
            raise ConfigError(f"data config: sample_weights must be catalog or uniform, got {self.sample_weights!r}")
        if not 0.0 <= self.relight_p <= 1.0:
            raise ConfigError(f"data config: relight_p must be in [0, 1], got {self.relight_p!r}")
        for s in self.relight_styles:
            get_style(s)
        if self.split.history_frames < self.history or self.split.future_frames < self.future:
            raise ConfigError(
                f"data config: the split gap ({self.split.history_frames} + {self.split.future_frames} "
                f"frames) must cover a window of history={self.history} + future={self.future}"
            )

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.sample_hz))

    @classmethod
    def for_model(cls, history: int, image_size: int, future: int = 40, **kw: Any) -> DataConfig:
        """A config for a model's T_h, S and T; the split gap covers the curation's window or the model's."""
        split = kw.pop("split", None) or SplitConfig(history_frames=max(16, history), future_frames=max(40, future))
        return cls(history=history, image_size=image_size, future=future, split=split, **kw)

    def to_dict(self) -> dict:

        d = asdict(self)
        d["relight_styles"] = list(self.relight_styles)
        d["split"]["fractions"] = list(self.split.fractions)
        return d


@dataclass
class LogData:
    """What the dataset keeps of one log: its trajectory, frame times, camera vector and cache."""

    name: str
    path: Path
    traj: EgoTrajectory
    motion_t_s: np.ndarray
    motion_yaw: np.ndarray
    frame_t_ns: np.ndarray
    camera: np.ndarray
    sidecar: Path | None  # None: opened without images (futures only)
    #: the log's camera the samples use (the catalog's ``camera``; None: the log's default one)
    camera_name: str | None = None

    def states(self, t_ns: np.ndarray) -> dict[str, np.ndarray]:
        """x, y, yaw (de-flipped), v, w, valid at times (any shape)."""
        t = np.asarray(t_ns, np.int64)
        st = self.traj.states_at(t.ravel())
        yaw = np.interp((t.ravel() - self.traj.t_ns[0]) / 1e9, self.motion_t_s, self.motion_yaw)
        out = {
            "x": st["x"],
            "y": st["y"],
            "yaw": yaw,
            "v": np.where(np.isfinite(st["v"]), st["v"], 0.0),
            "w": np.where(np.isfinite(st["w"]), st["w"], 0.0),
            "valid": st["valid"],
        }
        return {k: v.reshape(t.shape) for k, v in out.items()}


def to_ego(
    x: np.ndarray | float,
    y: np.ndarray | float,
    yaw: np.ndarray | float,
    x0: np.ndarray | float,
    y0: np.ndarray | float,
    yaw0: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World (x, y, yaw) (..., K) into the ego frames of (x0, y0, yaw0) (..., 1): (ex, ey, epsi) wrapped."""
    c, s = np.cos(yaw0), np.sin(yaw0)
    dx, dy = x - x0, y - y0
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw - yaw0)


def open_log_data(
    path: Path,
    size: int,
    cache_dir: Path | None,
    frames: Iterable[int] | None,
    hz: float,
    progress: Callable[[int, int], None] | None = None,
    key: str | None = None,
    camera: str | None = None,
) -> LogData:
    """Read what the dataset needs of one log and make sure its frame cache is built (not if cache_dir is None).

    key: the log's key in the catalog (default its file name); camera: the log's camera (the catalog's
    ``camera``; None: its default one)."""
    key = key or path.name
    sidecar = None
    if cache_dir is not None:
        sidecar = ensure_cache(path, size, cache_dir, frames=frames, hz=hz, progress=progress, key=key, camera=camera)[
            0
        ].sidecar
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # recovered damage was reported when the log was curated
        with open_log(path, camera=camera) as log:
            traj = log.trajectory
            motion = estimate_motion(traj)
            cam = camera_vector(log.camera, log.mount)
            frame_t = log.frames.t_ns.copy()
    return LogData(key, path, traj, motion.t_s, motion.yaw, frame_t, cam, sidecar, camera)


def catalog_hash(path: str | os.PathLike) -> str:
    """sha256 (first 16 hex digits) of the catalog file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()[:16]


def read_catalog(catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame) -> pl.DataFrame:
    """A catalog (path, DataFrame or LazyFrame) with the columns the dataset needs, checked."""
    lf = catalog.lazy() if isinstance(catalog, (pl.DataFrame, pl.LazyFrame)) else scan_catalog(catalog)
    names = lf.collect_schema().names()
    missing = [c for c in NEEDED_COLUMNS if c not in names]
    if missing:
        where = catalog if isinstance(catalog, (str, os.PathLike)) else "catalog"
        raise DataError(f"{where}: not a curation catalog (no column {missing[0]!r})")
    return lf.sort("log", "t_ns").collect()


class PolicyDataset(Dataset):
    """Samples of one split of a catalog (+ expansions); a torch map-style dataset (see the module docstring).

    catalog: path or DataFrame; split: train, val or test; logs: folders or
    files where the catalog's logs are (default: the catalog's folder);
    cache_dir: where frame caches live (default: ``cache/`` beside the
    catalog); expansions: a ``mimic expand`` output folder; rows: a
    function that narrows the selected catalog rows (e.g. ``lambda df: df.head(8)``);
    keep_only: False also takes rows curation did not keep (their futures
    may run past the log's end: see ``valid``); with_images: False builds no
    frame cache and serves no items (the futures, ego states and metadata
    only, e.g. for anchors).
    """

    def __init__(
        self,
        catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame,
        split: str = "train",
        cfg: DataConfig | None = None,
        *,
        logs: Iterable[str | os.PathLike] | None = None,
        cache_dir: str | os.PathLike | None = None,
        expansions: str | os.PathLike | None = None,
        online: str | os.PathLike | Iterable[str | os.PathLike] | None = None,
        keep_only: bool = True,
        rows: Callable[[pl.DataFrame], pl.DataFrame] | None = None,
        with_images: bool = True,
        progress: Callable[[str, int, int], None] | None = None,
    ):
        self.cfg = cfg or DataConfig()
        self.split = split
        if split not in ("train", "val", "test"):
            raise DataError(f"split must be train, val or test, got {split!r}")
        catalog_path = catalog if isinstance(catalog, (str, os.PathLike)) else None
        if catalog_path is not None and cache_dir is None:
            cache_dir = default_cache_dir(catalog_path)
        if cache_dir is None:
            raise DataError("a catalog given as a DataFrame needs cache_dir")
        if logs is None:
            if catalog_path is None:
                raise DataError("a catalog given as a DataFrame needs logs (where its logs are)")
            logs = catalog_log_roots(catalog_path)
        self.cache_dir = Path(cache_dir)
        df = read_catalog(catalog)
        full, self.split_info = assign_splits(df, self.cfg.split)
        self.catalog_hash = catalog_hash(catalog_path) if catalog_path is not None else None
        sel = full.filter(pl.col("split") == split)
        if keep_only:
            sel = sel.filter(pl.col("keep"))
        if rows is not None:
            sel = rows(sel)
        roots = [Path(r) for r in logs]
        names = sel["log"].unique().sort().to_list()
        paths = find_log_paths(names, roots)
        missing = [n for n in names if n not in paths]
        if missing:
            raise DataError(f"{missing[0]}: log of the catalog not found under {', '.join(map(str, roots))}")
        # corrective samples of the selected rows
        self.corrective = self._corrective_rows(expansions, sel) if expansions is not None else None
        self.expansions = Path(expansions) if expansions is not None else None
        if self.corrective is not None:
            names = sorted(set(names) | set(self.corrective["log"].unique().to_list()))
        # every frame of a needed log's catalog rows goes into its cache (history frames are rows too)
        self.logs: dict[str, LogData] = {}
        cameras = catalog_cameras(full)
        for name in names:
            frames = full.filter(pl.col("log") == name)["frame"].to_numpy()
            cb = None if progress is None else (lambda d, t, name=name: progress(name, d, t))
            self.logs[name] = open_log_data(
                paths[name],
                self.cfg.image_size,
                self.cache_dir if with_images else None,
                frames,
                self.cfg.sample_hz,
                cb,
                key=name,
                camera=cameras.get(name),
            )
        self.with_images = with_images
        self._log_names = list(self.logs)
        #: the selected catalog rows (one per regular sample, in sample order)
        self.selected = sel
        self._build_regular(sel)
        c = self.cfg
        self.online = (
            OnlineSamples(
                online,
                c.history,
                c.image_size,
                c.future,
                balance=c.sample_weights == "catalog",
                yield_weight_max=c.yield_weight_max,
            )
            if online is not None
            else None
        )
        self._online_features: list[Path] | None = None
        self._caches: dict = {}
        self._features: dict[int, Path] | None = None
        self._history_patches = False  # feature items carry every history frame's patch grid
        self._relit_features: dict[str, dict[int, Path]] = {}
        self._corrective_features: Path | None = None
        self._feature_maps: dict = {}
        self._relighter = None

    def attach_expansions(self, expansions: str | os.PathLike) -> None:
        """Take a ``mimic expand`` folder's samples of this dataset's rows as its corrective samples (as
        ``expansions=`` at construction does, without reopening the logs); they must be of its logs."""
        rows = self._corrective_rows(expansions, self.selected)
        foreign = sorted(set(rows["log"].unique().to_list()) - set(self.logs))
        if foreign:
            raise DataError(f"{expansions}: samples of {foreign[0]}, which this dataset does not hold")
        self.corrective, self.expansions = rows, Path(expansions)
        self._corrective_features = None
        self._feature_maps.pop("corrective", None)

    # -- construction ---------------------------------------------------------------
    def _corrective_rows(self, expansions, sel: pl.DataFrame) -> pl.DataFrame:
        idx_path = Path(expansions) / "index.parquet"
        if not idx_path.is_file():
            raise DataError(f"{idx_path}: no expansion index (run mimic expand first)")
        try:
            idx = pl.read_parquet(idx_path)
        except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
            raise DataError(f"{idx_path}: not a parquet index ({type(e).__name__})") from None
        ok = idx.filter(pl.col("status") == "ok").drop("split", "behavior", "weight", strict=False)
        keys = sel.select("log", "t_ns", "split", "behavior", "weight")
        return ok.join(keys, on=["log", "t_ns"], how="inner").sort("log", "t_ns", "alpha", "style")

    def _build_regular(self, sel: pl.DataFrame) -> None:
        c = self.cfg
        n = sel.height
        Th, T, p = c.history, c.future, c.period_ns
        self.n_regular = n
        self.log_of = np.zeros(n, np.int32)
        self.rows = np.zeros((n, Th), np.int64)
        self.frame_dt = np.zeros((n, Th), np.float32)
        self.ego = np.zeros((n, Th, 4), np.float32)
        self.future = np.zeros((n, T, 3), np.float32)
        self.valid = np.zeros((n, T), bool)
        self.goal = (
            np.stack([sel["goal_d"].to_numpy(), sel["goal_cos"].to_numpy(), sel["goal_sin"].to_numpy()], 1).astype(
                np.float32
            )
            if n
            else np.zeros((0, 3), np.float32)
        )
        bad_goal = ~np.isfinite(self.goal).all(1)
        self.goal[bad_goal] = (0.0, 1.0, 0.0)
        self.weight = (
            sel["weight"].fill_null(0.0).to_numpy().astype(np.float32)
            if c.sample_weights == "catalog"
            else np.ones(n, np.float32)
        )
        self.meta = [
            {
                "sample_id": f"{Path(r['log']).stem}_{int(r['t_ns'])}",
                "log": r["log"],
                "t_ns": int(r["t_ns"]),
                "frame": int(r["frame"]),
                "split": r["split"],
                "subset": "regular",
                "behavior": r["behavior"],
            }
            for r in sel.select("log", "t_ns", "frame", "split", "behavior").iter_rows(named=True)
        ]
        logs = sel["log"].to_numpy()
        t_all = sel["t_ns"].to_numpy().astype(np.int64)

        for li, name in enumerate(self._log_names):
            i = np.flatnonzero(logs == name)
            if not len(i):
                continue
            ld = self.logs[name]
            # history frames: the cached frames nearest the 5 Hz grid (without images: any frame)
            table = open_cache(ld.sidecar).t_ns if ld.sidecar is not None else ld.frame_t_ns
            self.log_of[i] = li
            t_now = t_all[i]
            grid = t_now[:, None] + np.arange(-(Th - 1), 1, dtype=np.int64) * p
            rows = nearest_rows(table, grid)
            rows[:, -1] = nearest_rows(table, t_now)
            t_fr = table[rows]
            self.rows[i] = rows
            self.frame_dt[i] = (t_fr - t_fr[:, -1:]) / 1e9
            now = ld.states(t_now)
            x0, y0, yaw0 = now["x"][:, None], now["y"][:, None], now["yaw"][:, None]
            h = ld.states(t_fr)
            hx, hy, _ = to_ego(h["x"], h["y"], h["yaw"], x0, y0, yaw0)
            self.ego[i] = np.stack([h["v"], h["w"], hx, hy], -1)
            self.ego[i, -1, 2:] = 0.0
            t_fut = t_now[:, None] + np.arange(1, T + 1, dtype=np.int64) * p
            f = ld.states(t_fut)
            if c.smooth_future:
                fut = self._smoothed_future(ld, t_now)
            else:
                fut = np.stack(to_ego(f["x"], f["y"], f["yaw"], x0, y0, yaw0), -1)
            self.future[i] = fut
            self.valid[i] = f["valid"]

    def _smoothed_future(self, ld: LogData, t_now: np.ndarray) -> np.ndarray:

        c = self.cfg
        ks = np.arange(-(c.history - 1), c.future + 1, dtype=np.int64)
        out = np.zeros((len(t_now), c.future, 3))
        for j, t in enumerate(t_now):
            w = ld.states(t + ks * c.period_ns)
            sm = smooth_window(w["x"], w["y"], w["yaw"])
            cur = sm[c.history - 1]
            out[j] = np.stack(to_ego(sm[c.history :, 0], sm[c.history :, 1], sm[c.history :, 2], *cur), -1)
        return out

    # -- access -------------------------------------------------------------------
    @property
    def n_corrective(self) -> int:
        return 0 if self.corrective is None else self.corrective.height

    @property
    def n_online(self) -> int:
        return 0 if self.online is None else len(self.online)

    def __len__(self) -> int:
        return self.n_regular + self.n_corrective + self.n_online

    def __getstate__(self):
        d = self.__dict__.copy()
        d["_caches"] = {}  # memory maps are reopened in each worker, not pickled as arrays
        d["_feature_maps"] = {}
        d["_relighter"] = None
        return d

    def _cache(self, li: int):

        if not self.with_images:
            raise DataError("this dataset was opened with_images=False: it serves futures only")
        c = self._caches.get(li)
        if c is None:
            c = self._caches[li] = open_cache(self.logs[self._log_names[li]].sidecar)
        return c

    def __getitem__(self, key):
        index, aug_seed = key if isinstance(key, tuple) else (key, None)
        index = int(index)
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range ({len(self)} samples)")
        if index < self.n_regular:
            return self._regular(index, aug_seed)
        if index < self.n_regular + self.n_corrective:
            return self._corrective(index - self.n_regular)
        return self._online(index - self.n_regular - self.n_corrective)

    def attach_features(
        self,
        sidecars: dict[str, Path],
        relit: dict[str, dict[str, Path]] | None = None,
        corrective: Path | None = None,
        online: list[Path] | None = None,
        history_patches: bool = False,
    ) -> None:
        """Serve a frozen backbone's cached outputs instead of images (:mod:`.feature_cache`).

        sidecars: per log name, the features of its cached frames; relit: per relighting style, the same
        for the frames relit with it (needed with ``relight``: a draw then takes its style's features);
        corrective: the features of this dataset's corrective samples' views (needed with expansions).
        online: the same for its online-correction samples, one per collect-online folder in the dataset's
        order (needed with ``online``).
        Items then carry ``backbone_global`` (T_h, Dg) and ``backbone_patches`` (Dp, h, w) of the current
        frame in place of ``images`` (``history_patches``: (T_h, Dp, h, w) of every history frame, for a
        model with ``coarse_grid``), and the model gives the outputs it would give on the images.
        """
        if self.cfg.relight:
            missing = [st for st in self.cfg.relight_styles if st not in (relit or {})]
            if missing:
                raise DataError(
                    f"cached backbone features with relighting need every style's; {missing[0]!r} is missing"
                )
        if self.n_corrective and corrective is None:
            raise DataError("cached backbone features with expansions need the corrective samples' features")
        if self.n_online and online is None:
            raise DataError("cached backbone features with online samples need the online samples' features")
        self._history_patches = history_patches
        self._features = {self._log_names.index(name): Path(p) for name, p in sidecars.items()}
        self._relit_features = {
            st: {self._log_names.index(name): Path(p) for name, p in by_log.items()}
            for st, by_log in (relit or {}).items()
        }
        self._corrective_features = None if corrective is None else Path(corrective)
        if self._corrective_features is not None:
            views = open_features(self._corrective_features).patches.ndim == 5  # (Nc, T_h, Dp, h, w)
            if views != history_patches:
                raise DataError(
                    f"{self._corrective_features}: corrective features with "
                    f"{'every' if views else 'the current'} view's patch grid, the model reads "
                    f"{'every history frame' if history_patches else 'the current frame'}'s"
                )
        self._online_features = None if online is None else [Path(p) for p in online]
        feats, folders = self._online_features, (self.online.folders if self.online is not None else None)
        if feats is not None and folders is not None and len(feats) != len(folders):
            raise DataError(f"online features: {len(feats)} caches for {len(folders)} collect-online folders")
        self._feature_maps = {}

    def _feature_map(self, li: int, style: str | None):

        f = self._feature_maps.get((li, style))
        if f is None:
            side = self._features[li] if style is None else self._relit_features[style][li]
            f = self._feature_maps[(li, style)] = open_features(side)
        return f

    def _feature_view(self, f, rows: np.ndarray) -> dict:
        """A history window's cached backbone outputs (rows of one feature cache, oldest first)."""
        patches = f.patches[rows] if self._history_patches else f.patches[rows[-1]]
        return {"backbone_global": f.glob[rows], "backbone_patches": patches}

    def _regular(self, i: int, aug_seed: int | None) -> dict:
        style = self._draw_style(aug_seed) if self.cfg.relight and aug_seed is not None else None
        li = int(self.log_of[i])
        rows = self.rows[i]
        if self._features is not None:
            f = self._feature_map(li, style)
            view = self._feature_view(f, rows)
        else:
            cache = self._cache(li)
            images = np.asarray(cache.images[rows])  # (T_h, S, S, 3)
            if style is not None:
                images = self._relighting().frames(
                    images, None if cache.fg is None else np.asarray(cache.fg[rows]), style
                )
            view = {"images": images.transpose(0, 3, 1, 2)}
        return make_item(
            {
                "frame_dt": self.frame_dt[i],
                "ego": self.ego[i],
                "goal": self.goal[i],
                "camera": self.logs[self._log_names[li]].camera,
                "future": self.future[i],
                "valid": self.valid[i],
                "weight": self.weight[i],
                **view,
            },
            self.meta[i],
        )

    def _draw_style(self, seed: int) -> str | None:
        """The sensor augmentation's draw for one item: a relighting style, or None (left as recorded)."""
        rng = np.random.default_rng(seed)
        if rng.random() >= self.cfg.relight_p:
            return None
        return self.cfg.relight_styles[int(rng.integers(len(self.cfg.relight_styles)))]

    def _relighting(self):
        if self._relighter is None:
            self._relighter = Relighting()
        return self._relighter

    def _corrective(self, j: int) -> dict:
        r = self.corrective.row(j, named=True)
        path = self.expansions / r["path"]
        meta = {
            "sample_id": r["id"],
            "log": r["log"],
            "t_ns": int(r["t_ns"]),
            "frame": int(r["frame"]),
            "split": r["split"],
            "subset": "recovery",
            "behavior": r["behavior"],
        }
        weight = float(r["weight"] or 0.0) if self.cfg.sample_weights == "catalog" else 1.0
        if self._corrective_features is None:
            return self.corrective_item(load_sample(path), meta, weight, where=path)

        f = self._feature_maps.get("corrective")
        if f is None:
            f = self._feature_maps["corrective"] = open_features(self._corrective_features)
        return self.corrective_item(
            load_sample(path, views=False),
            meta,
            weight,
            where=path,
            view={"backbone_global": f.glob[j], "backbone_patches": f.patches[j]},
        )

    def _online(self, j: int) -> dict:
        assert self.online is not None  # only indices past the corrective ones reach here
        if self._online_features is None:
            view = {"images": self.online.views(j).transpose(0, 3, 1, 2)}
        else:
            i = self.online.folder_of(j)
            f = self._feature_maps.get(("online", i))
            if f is None:
                f = self._feature_maps[("online", i)] = open_features(self._online_features[i])
            rows = self.online.window_rows(j) - self.online.folder_starts[i]  # a drive is in one folder
            view = self._feature_view(f, rows)
        return make_item({**self.online.arrays(j), **view}, self.online.meta(j))

    def corrective_views(self, j: int) -> np.ndarray:
        """Corrective sample ``j``'s last T_h views as the model reads them, (T_h, S, S, 3) uint8."""
        path = self.expansions / self.corrective.row(j, named=True)["path"]
        return self._views(load_sample(path), path)

    def _views(self, s: dict, where: object) -> np.ndarray:
        c = self.cfg
        th = s["images"].shape[0]
        if th < c.history:
            raise DataError(f"{where}: {th} history frames, the model needs {c.history}")
        imgs = s["images"][th - c.history :]
        if imgs.shape[1] != c.image_size or imgs.shape[2] != c.image_size:
            imgs = np.stack([cv2.resize(im, (c.image_size, c.image_size), interpolation=cv2.INTER_AREA) for im in imgs])
        return imgs

    def corrective_item(
        self,
        s: dict,
        meta: dict,
        weight: float,
        where: object = "expanded sample",
        images: bool = True,
        view: dict | None = None,
    ) -> dict:
        """An item from an expanded sample's arrays (see :mod:`mimic_core.expansion.dataset`, SAMPLE_KEYS).

        The last T_h views, resized to S (left out with ``images=False``, or replaced by ``view``: e.g. a
        frozen backbone's cached outputs); ego x, y from the shifted history, v and w from the log at the
        history frames (w plus the perturbation's heading rate); the label is the shifted future.
        """
        c = self.cfg
        images = images and view is None
        th = s["images"].shape[0] if images else int(s["n_views"])
        if th < c.history:
            raise DataError(f"{where}: {th} history frames, the model needs {c.history}")
        ld = self.logs[meta["log"]]
        frames = s["frames"][th - c.history :]
        t_fr = ld.frame_t_ns[np.clip(frames, 0, len(ld.frame_t_ns) - 1)]
        st = ld.states(t_fr)
        dyaw = np.gradient(np.unwrap(s["yaw_offset"]), 1.0 / c.sample_hz)[:th][th - c.history :]
        hist = s["history"][th - c.history :]
        ego = np.stack([st["v"], st["w"] + dyaw, hist[:, 0], hist[:, 1]], -1)
        ego[-1, 2:] = 0.0
        fut = s["future_smoothed"] if c.smooth_future else s["future"]
        if fut.shape[0] < c.future:
            raise DataError(f"{where}: {fut.shape[0]} future steps, the model needs {c.future}")
        if images:
            view = {"images": self._views(s, where).transpose(0, 3, 1, 2)}
        return make_item(
            {
                "frame_dt": (t_fr - t_fr[-1]) / 1e9,
                "ego": ego,
                "goal": s["goal"],
                "camera": ld.camera,
                "future": fut[: c.future],
                "valid": np.ones(c.future, bool),
                "weight": weight,
                **(view or {}),
            },
            meta,
        )

    # -- whole-split arrays -----------------------------------------------------------
    def regular_futures(self) -> tuple[np.ndarray, np.ndarray]:
        """The regular samples' futures (N, T, 3) float32 and valid masks (N, T) (e.g. for anchors)."""
        return self.future.copy(), self.valid.copy()

    def describe(self) -> dict:
        """Counts and the split scheme, for run metadata."""
        return {
            "split": self.split,
            "regular": self.n_regular,
            "corrective": self.n_corrective,
            **({"online": self.online.describe()} if self.online is not None else {}),
            "logs": len(self.logs),
            "split_info": self.split_info.to_dict(),
            "catalog_hash": self.catalog_hash,
            "data_config": self.cfg.to_dict(),
        }


#: batch keys and their dtypes: every item carries each of them, but for the view keys
#: (``images`` or, with cached backbone outputs, the two ``backbone_*`` keys; see VIEW_KEYS).
#: An item is built by :func:`make_item` only, so a new batch key is an entry here (and its value
#: where items are made: make_item refuses an item without it).
BATCH_DTYPES = {
    "images": np.uint8,
    "backbone_global": np.float32,
    "backbone_patches": np.float32,
    "frame_dt": np.float32,
    "ego": np.float32,
    "goal": np.float32,
    "camera": np.float32,
    "future": np.float32,
    "valid": bool,
    "weight": np.float32,
}
#: the alternative views of the history an item carries (at most one of them)
VIEW_KEYS = (("images",), ("backbone_global", "backbone_patches"))


def make_item(arrays: dict, meta: dict) -> dict:
    """A dataset item: ``arrays`` (the BATCH_DTYPES keys, at most one VIEW_KEYS group of the view keys)
    as contiguous arrays of their dtypes (``weight`` a numpy scalar), plus ``meta``."""
    view_keys = {k for group in VIEW_KEYS for k in group}
    unknown = set(arrays) - set(BATCH_DTYPES)
    if unknown:
        raise KeyError(f"item keys not in BATCH_DTYPES: {sorted(unknown)}")
    missing = [k for k in BATCH_DTYPES if k not in view_keys and k not in arrays]
    if missing:
        raise KeyError(f"item without {missing}")
    views = [g for g in VIEW_KEYS if any(k in arrays for k in g)]
    if len(views) > 1 or (views and not all(k in arrays for k in views[0])):
        raise KeyError(f"an item carries one whole view of {VIEW_KEYS}, got {sorted(set(arrays) & view_keys)}")
    item = {}
    for k, dt in BATCH_DTYPES.items():
        if k in arrays:
            v = arrays[k]
            item[k] = np.dtype(dt).type(v) if np.ndim(v) == 0 else np.ascontiguousarray(v, dtype=dt)
    item["meta"] = meta
    return item


def collate(items: list[dict]) -> tuple[dict[str, torch.Tensor], list[dict]]:
    """Items -> (batch dict of torch tensors as the model reads them, list of metadata dicts)."""
    batch = {
        k: torch.from_numpy(np.stack([it[k] for it in items]).astype(dt, copy=False))
        for k, dt in BATCH_DTYPES.items()
        if k in items[0]
    }
    return batch, [it["meta"] for it in items]


class StepSampler(Sampler):
    """Batches of (index, aug_seed) for steps ``start_step, start_step + 1, ...`` (a torch batch sampler).

    Step s's batch depends only on (seed, s): ``round(corrective_ratio * B)``
    corrective samples (when there are any), ``round(online_ratio * B)``
    online-correction samples (when there are any) and the rest regular, each drawn
    uniformly without replacement within the batch (with replacement if the
    pool is smaller than the batch). Resuming at step s gives the batches an
    uninterrupted run would have had.
    """

    def __init__(
        self,
        n_regular: int,
        n_corrective: int,
        batch_size: int,
        *,
        corrective_ratio: float = 0.0,
        seed: int = 0,
        start_step: int = 0,
        steps: int | None = None,
        n_online: int = 0,
        online_ratio: float = 0.0,
    ):
        if n_regular + n_corrective <= 0:
            raise DataError("no samples to draw batches from (the split has no kept rows)")
        self.n_regular, self.n_corrective, self.n_online = n_regular, n_corrective, int(n_online)
        self.online_ratio = float(online_ratio)
        self.batch_size, self.ratio, self.seed = int(batch_size), float(corrective_ratio), int(seed)
        self.start_step, self.steps = int(start_step), steps

    def batch(self, step: int) -> list[tuple[int, int]]:
        rng = np.random.default_rng([self.seed, int(step), 0x5A3])
        B = self.batch_size
        n_corr = int(round(self.ratio * B)) if self.n_corrective else 0
        if not self.n_regular:
            n_corr = B
        n_onl = min(int(round(self.online_ratio * B)), B - n_corr) if self.n_online and self.n_regular else 0
        n_reg = B - n_corr - n_onl
        reg = rng.choice(self.n_regular, n_reg, replace=self.n_regular < n_reg) if n_reg else np.zeros(0, int)
        cor = (
            self.n_regular + rng.choice(self.n_corrective, n_corr, replace=self.n_corrective < n_corr)
            if n_corr
            else np.zeros(0, int)
        )
        parts = [reg, cor]
        if n_onl:  # drawn after the others, so a run without online samples keeps its batches
            first = self.n_regular + self.n_corrective
            parts.append(first + rng.choice(self.n_online, n_onl, replace=self.n_online < n_onl))
        idx = np.concatenate(parts)
        idx = idx[rng.permutation(len(idx))]
        seeds = rng.integers(0, 2**62, len(idx))
        return [(int(i), int(s)) for i, s in zip(idx, seeds)]

    def __iter__(self):
        step = self.start_step
        while self.steps is None or step < self.start_step + self.steps:
            yield self.batch(step)
            step += 1

    def __len__(self) -> int:
        if self.steps is None:
            raise TypeError("an endless StepSampler has no length")
        return self.steps


__all__ = [
    "AUGMENT_STYLES",
    "BATCH_DTYPES",
    "DataConfig",
    "LogData",
    "PolicyDataset",
    "SplitInfo",
    "StepSampler",
    "camera_vector",
    "catalog_hash",
    "collate",
    "make_item",
    "read_catalog",
    "to_ego",
]
