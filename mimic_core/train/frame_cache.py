"""Per-log cache of resized 5 Hz camera frames, memory-mapped, so training never decodes a JPEG.

One cache per (log, image size) in a cache folder (by default ``cache/``
beside the catalog)::

    <log stem>-<S>.json              sidecar: version, log name, log content hash, size, frames, t_ns, files
    <log stem>-<S>-<digest>.npy      images (N, S, S, 3) uint8 RGB, row i = camera frame frames[i]
    <log stem>-<S>-<digest>-fg.npy   foreground masks (N, S, S) uint8 (255 = foreground), when the
                                     log has semantic or depth images (what relighting keeps unlit)

The frames are the log's 5 Hz sample grid (the curation's
:func:`~mimic_core.curation.samples.sample_grid`), plus any frames a caller
asks for (e.g. every frame of a catalog's rows). A cache is reused while its
sidecar's log hash (:func:`mimic_core.io.hashing.content_hash`), size and
version match and it holds every frame asked for; otherwise it is rebuilt.
The arrays are written to temporary files and renamed, then the sidecar
(which names them by a digest of their content description) is renamed into
place: an interrupted build leaves the previous cache, or none, never a
half-written one. Images are resized with area averaging (cv2.INTER_AREA) to
S x S, the aspect ratio not kept (the model's square input; the camera vector
normalises intrinsics by the image size, so it is unchanged by the resize).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import MimicError
from mimic_core.io import open_log
from mimic_core.io.discover import key_slug
from mimic_core.io.hashing import content_hash
from mimic_core.train.errors import CacheError

if TYPE_CHECKING:
    from mimic_core.io.log import Log

CACHE_VERSION = 1
#: foreground: nearer than this (m) in the depth image, as the expansion's relighting
NEAR_M = 4.0


@dataclass
class FrameCache:
    """An open cache. images (N, S, S, 3) uint8 and fg (N, S, S) uint8 or None are memory maps."""

    sidecar: Path
    log: str
    log_hash: str
    size: int
    frames: np.ndarray  # (N,) int64 camera frame indices, increasing
    t_ns: np.ndarray  # (N,) int64 their timestamps
    images: np.ndarray
    fg: np.ndarray | None

    def __len__(self) -> int:
        return len(self.frames)

    def rows_at(self, t_ns: np.ndarray) -> np.ndarray:
        """Row of the cached frame nearest to each time (any shape) -> int64 of that shape."""
        return nearest_rows(self.t_ns, t_ns)

    def rows_of(self, frames: np.ndarray) -> np.ndarray:
        """Rows of these camera frames (M,) -> (M,) int64; raises if one is not cached."""
        f = np.asarray(frames, np.int64)
        j = np.clip(np.searchsorted(self.frames, f), 0, len(self.frames) - 1)
        missing = self.frames[j] != f
        if missing.any():
            raise CacheError(f"{self.sidecar}: frame {int(f[missing][0])} is not in the cache")
        return j


def nearest_rows(table: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Index of the time in the sorted ``table`` (N,) nearest to each of ``t_ns`` (any shape)."""
    t = np.asarray(t_ns, np.int64)
    j = np.clip(np.searchsorted(table, t), 0, len(table) - 1)
    jm = np.clip(j - 1, 0, len(table) - 1)
    return np.where(np.abs(table[jm] - t) <= np.abs(table[j] - t), jm, j)


def sidecar_path(cache_dir: str | os.PathLike, log_name: str, size: int, camera: str | None = None) -> Path:
    """The sidecar of the log keyed ``log_name`` (a key or a file name) at ``size``; ``camera``: of that camera's
    frames (None: the log's default camera; a named one's cache files are named after it too)."""
    return Path(cache_dir) / f"{_slug(log_name, camera)}-{int(size)}.json"


def _slug(key: str, camera: str | None) -> str:
    return key_slug(key) if camera is None else f"{key_slug(key)}@{key_slug(camera)}"


def default_cache_dir(catalog: str | os.PathLike) -> Path:
    """``cache/`` beside the catalog."""
    return Path(catalog).resolve().parent / "cache"


def grid_frames(log: Log, hz: float = 5.0) -> np.ndarray:
    """The log's camera frames on the curation's ``hz`` sample grid (S,) int64."""
    from mimic_core.curation.samples import sample_grid

    traj = log.trajectory
    fidx, _ = sample_grid(log.frames.t_ns, traj.t_ns, traj.segment, hz)
    return np.asarray(fidx, np.int64)


def _read_sidecar(path: Path) -> dict | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) and d.get("version") == CACHE_VERSION else None


def open_cache(sidecar: str | os.PathLike) -> FrameCache:
    """Open a cache by its sidecar (memory-mapped, read-only)."""
    sidecar = Path(sidecar)
    d = _read_sidecar(sidecar)
    if d is None:
        raise CacheError(f"{sidecar}: not a frame cache sidecar (version {CACHE_VERSION})")
    try:
        images = np.load(sidecar.parent / d["images"], mmap_mode="r")
        fg = np.load(sidecar.parent / d["fg"], mmap_mode="r") if d.get("fg") else None
    except (OSError, ValueError) as e:
        raise CacheError(f"{sidecar}: cache data unreadable ({type(e).__name__}: {e})") from None
    frames = np.asarray(d["frames"], np.int64)
    s = int(d["size"])
    if images.shape != (len(frames), s, s, 3) or images.dtype != np.uint8:
        raise CacheError(
            f"{sidecar}: images are {images.shape} {images.dtype}, expected ({len(frames)}, {s}, {s}, 3) uint8"
        )
    return FrameCache(sidecar, d["log"], d["log_hash"], s, frames, np.asarray(d["t_ns"], np.int64), images, fg)


def _usable(d: dict | None, sidecar: Path, log_hash: str, size: int, want: np.ndarray) -> bool:
    if d is None or d.get("log_hash") != log_hash or int(d.get("size", -1)) != size:
        return False
    if not (sidecar.parent / d.get("images", "")).is_file():
        return False
    if d.get("fg") and not (sidecar.parent / d["fg"]).is_file():
        return False
    return bool(np.isin(want, np.asarray(d.get("frames", []), np.int64)).all())


def ensure_cache(
    log_path: str | os.PathLike,
    size: int,
    cache_dir: str | os.PathLike,
    *,
    frames: Iterable[int] | None = None,
    hz: float = 5.0,
    log_hash: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    key: str | None = None,
    camera: str | None = None,
) -> tuple[FrameCache, bool]:
    """The cache of one log at ``size`` x ``size``, built if missing or stale: (cache, built now).

    frames: camera frames it must hold besides the ``hz`` grid (e.g. a
    catalog's rows). progress(done, total) while building. key: the log's key in its catalog (default its
    file name), which names its cache files, so that same-named logs of a fleet keep caches of their own.
    camera: the log's camera whose frames are cached (see ``Log.cameras``; None: its default one).
    """
    log_path = Path(log_path)
    size = int(size)
    if not 8 <= size <= 4096:
        raise CacheError(f"{log_path}: cache size must be in [8, 4096] pixels, got {size}")
    want = np.unique(np.asarray(list(frames) if frames is not None else [], np.int64))
    log_hash = log_hash or content_hash(log_path)
    key = key or log_path.name
    sidecar = sidecar_path(cache_dir, key, size, camera)
    if _usable(_read_sidecar(sidecar), sidecar, log_hash, size, want):
        return open_cache(sidecar), False
    build_cache(
        log_path, size, cache_dir, frames=want, hz=hz, log_hash=log_hash, progress=progress, key=key, camera=camera
    )
    return open_cache(sidecar), True


def _resize(img: np.ndarray, size: int, nearest: bool = False) -> np.ndarray:
    import cv2

    if img.shape[0] == size and img.shape[1] == size:
        return img
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA)


def _fg_mask(log, k: int, size: int) -> np.ndarray:
    from mimic_core.expansion.relight import foreground_mask

    sem = log.frames.semantic(k) if log.role_channel("semantic") is not None else None
    dep = log.frames.depth(k) if log.role_channel("depth") is not None else None
    sem = None if sem is None else _resize(np.ascontiguousarray(sem), size, nearest=True)
    dep = None if dep is None else _resize(np.ascontiguousarray(dep, np.float32), size, nearest=True)
    m = foreground_mask((size, size), sem, dep, NEAR_M, feather_px=2.0 * size / 256.0)
    return np.clip(m * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _publish(tmp: Path | str, final: Path) -> None:
    """Rename a finished temporary file into place with ordinary permissions (mkstemp makes it 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, final)


def _tmp_npy(folder: Path) -> Path:
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".npy")
    os.close(fd)
    return Path(tmp)


def _write_arrays(
    log_path: Path, size: int, cache_dir: Path, frames, hz: float, tmps: list[Path], progress, camera=None
):
    """Decode, resize and write the frames into temporary .npy files (appended to ``tmps``).

    Returns (camera frames (N,), their t_ns (N,), whether a foreground array was written).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the log's recovered damage is reported by whoever curated it
        with open_log(log_path, camera=camera) as log:
            if not log.has_camera:
                raise CacheError(f"{log_path}: has no camera image topic; nothing to cache")
            n_frames = len(log.frames)
            extra = np.asarray(list(frames) if frames is not None else [], np.int64)
            bad = extra[(extra < 0) | (extra >= n_frames)]
            if bad.size:
                raise CacheError(f"{log_path}: frame {int(bad[0])} out of range (the log has {n_frames} frames)")
            idx = np.union1d(grid_frames(log, hz), extra).astype(np.int64)
            has_fg = log.role_channel("semantic") is not None or log.role_channel("depth") is not None
            tmps.append(_tmp_npy(cache_dir))
            images = np.lib.format.open_memmap(tmps[-1], mode="w+", dtype=np.uint8, shape=(len(idx), size, size, 3))
            fg = None
            if has_fg:
                tmps.append(_tmp_npy(cache_dir))
                fg = np.lib.format.open_memmap(tmps[-1], mode="w+", dtype=np.uint8, shape=(len(idx), size, size))
            for i, k in enumerate(idx):
                images[i] = _resize(log.frames.image(int(k)), size)
                if fg is not None:
                    fg[i] = _fg_mask(log, int(k), size)
                if progress is not None:
                    progress(i + 1, len(idx))
            images.flush()
            if fg is not None:
                fg.flush()
            return idx, log.frames.t_ns[idx].astype(np.int64), has_fg


def build_cache(
    log_path: str | os.PathLike,
    size: int,
    cache_dir: str | os.PathLike,
    *,
    frames: Iterable[int] | None = None,
    hz: float = 5.0,
    log_hash: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    key: str | None = None,
    camera: str | None = None,
) -> Path:
    """(Re)build one log's cache (see the module docstring); returns the sidecar path (key, camera: as for
    :func:`ensure_cache`)."""
    log_path = Path(log_path)
    key = key or log_path.name
    slug = _slug(key, camera)
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    log_hash = log_hash or content_hash(log_path)
    tmps: list[Path] = []
    try:
        try:
            idx, t_ns, has_fg = _write_arrays(log_path, size, cache_dir, frames, hz, tmps, progress, camera)
        except (MimicError, OSError):
            raise
        except Exception as e:  # noqa: BLE001 - e.g. a frame that does not decode: this log's cache, named
            first = str(e).splitlines()[0] if str(e) else ""
            raise CacheError(f"{log_path}: cache build failed ({type(e).__name__}: {first})") from None
        desc = json.dumps({"hash": log_hash, "size": size, "frames": idx.tolist(), "v": CACHE_VERSION})
        stem = f"{slug}-{size}-{hashlib.sha256(desc.encode()).hexdigest()[:12]}"
        img_name, fg_name = f"{stem}.npy", (f"{stem}-fg.npy" if has_fg else None)
        _publish(tmps[0], cache_dir / img_name)
        if has_fg:
            _publish(tmps[1], cache_dir / fg_name)
        tmps.clear()
        sidecar = sidecar_path(cache_dir, key, size, camera)
        meta = {
            "version": CACHE_VERSION,
            "log": key,
            "log_hash": log_hash,
            "size": size,
            "images": img_name,
            "fg": fg_name,
            "resize": "cv2.INTER_AREA",
            "hz": hz,
            "frames": idx.tolist(),
            "t_ns": t_ns.tolist(),
            **({"camera": camera} if camera is not None else {}),
        }
        fd, tmp = tempfile.mkstemp(dir=cache_dir, prefix=".tmp-", suffix=".json")
        tmps.append(Path(tmp))
        with os.fdopen(fd, "w") as f:
            json.dump(meta, f)
        _publish(tmp, sidecar)
        tmps.clear()
    finally:
        for t in tmps:
            t.unlink(missing_ok=True)
    # arrays of earlier builds of this log and size are no longer named by the sidecar
    for old in cache_dir.glob(f"{slug}-{size}-*.npy"):
        if old.name not in (img_name, fg_name):
            old.unlink(missing_ok=True)
    return sidecar


__all__ = [
    "CACHE_VERSION",
    "FrameCache",
    "build_cache",
    "default_cache_dir",
    "ensure_cache",
    "grid_frames",
    "nearest_rows",
    "open_cache",
    "sidecar_path",
]
