"""Caches of a frozen backbone's outputs, so training skips the backbone.

With a frozen backbone (``cpu-small``: efficientnet-lite0 in eval mode) the
backbone's outputs for an image never change, and they are ~95 % of a training
step's time on a CPU. For each frame cache (:mod:`.frame_cache`) this stores,
beside it::

    <log stem>-<S>-feat-<key>.json        sidecar: the frame cache's images file, the key, shapes
    <log stem>-<S>-feat-<key>-g.npy       global outputs (N, Dg) float32, row i = frame cache row i
    <log stem>-<S>-feat-<key>-p.npy       patch grids (N, Dp, h, w) float32

``key`` is a digest of the backbone's architecture settings and weights, so
another backbone (or other weights) gets its own files; a rebuilt frame cache
(another images file) makes the features stale and they are recomputed. The
batch then carries ``backbone_global`` / ``backbone_patches`` instead of
``images`` (:meth:`mimic_core.model.MimicPolicy.forward`), which gives the
same outputs.

The two kinds of images that are not the recorded frames get caches of their own, so that
they train at the same speed:

- sensor augmentation relights a sample's history with one style drawn per item; the
  relighter is deterministic for a style, so each style's relit frames have one set of
  outputs (``<log stem>-<S>-feat-<key>-<style>-<digest>``, the digest over the style's
  parameters and the blend strengths), and a draw takes its style's rows;
- corrective samples' views are fixed once ``mimic expand`` wrote them
  (``expansion-<digest>-<S>-feat-<key>``, the digest over the expansion index and the
  dataset's corrective rows): global outputs (Nc, T_h, Dg) of every history view and the
  patch grid (Nc, Dp, h, w) of the current one (for a model with ``coarse_grid``, which reads
  every view's grid: (Nc, T_h, Dp, h, w), a cache of its own);
- online-correction frames (``online-<digest>-<S>-feat-<key>``): one row per drive step, as a frame
  cache's; a sample takes its history window's rows.

Runs trained at once on one cache folder (``mimic experiment`` trains two at a time) never compute one
cache twice at once: a build holds a lock beside its sidecar (``.<sidecar stem>.lock``, ``flock``), and
:func:`ensure_features` with ``wait=False`` leaves a cache another process is building to it, so two
runs that relight the same logs each compute half of the relit caches instead of all of them twice.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

try:
    import fcntl
except ImportError:  # not POSIX: no lock, every process builds what it needs
    fcntl = None  # type: ignore[assignment]

from mimic_core.train.errors import CacheError
from mimic_core.train.frame_cache import _publish, open_cache

if TYPE_CHECKING:
    from mimic_core.expansion.relight import Relighting
    from mimic_core.model.build import PolicyNet
    from mimic_core.train.data import PolicyDataset

FEATURE_VERSION = 1


def backbone_key(policy: PolicyNet) -> str:
    """12 hex digits over the backbone settings, the image size and the backbone's weights."""
    c = policy.config
    h = hashlib.sha256(
        json.dumps(
            {
                "v": FEATURE_VERSION,
                "backbone": c.backbone,
                "pretrained": c.pretrained,
                "image_size": c.image_size,
                "cnn": list(c.cnn_channels),
                "vit": c.to_dict()["vit"],
            },
            sort_keys=True,
        ).encode()
    )
    for name, t in sorted(policy.frame_encoder.backbone.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:12]


@dataclass
class FeatureCache:
    """glob (N, Dg) and patches (N, Dp, h, w) float32 memory maps, aligned with a frame cache's rows."""

    sidecar: Path
    glob: np.ndarray
    patches: np.ndarray


def _sidecar(frame_sidecar: Path, key: str, style: str | None = None, relight: dict | None = None) -> Path:
    if style is None:
        return frame_sidecar.with_name(f"{frame_sidecar.stem}-feat-{key}.json")
    digest = hashlib.sha256(json.dumps(relight, sort_keys=True).encode()).hexdigest()[:8]
    return frame_sidecar.with_name(f"{frame_sidecar.stem}-feat-{key}-{style.replace(':', '_')}-{digest}.json")


def open_features(sidecar: Path) -> FeatureCache:
    try:
        d = json.loads(sidecar.read_text())
        glob = np.load(sidecar.parent / d["glob"], mmap_mode="r")
        patches = np.load(sidecar.parent / d["patches"], mmap_mode="r")
    except (OSError, ValueError, KeyError) as e:
        raise CacheError(f"{sidecar}: feature cache unreadable ({type(e).__name__}: {e})") from None
    return FeatureCache(sidecar, glob, patches)


def _fresh(side: Path, meta: dict) -> bool:
    """Whether ``side`` holds features made from what ``meta`` describes (and its arrays open)."""
    meta = json.loads(json.dumps(meta))  # as the sidecar stores it (tuples become lists)
    try:
        d = json.loads(side.read_text())
        if d.get("version") == FEATURE_VERSION and all(d.get(k) == v for k, v in meta.items()):
            open_features(side)
            return True
    except (OSError, ValueError, CacheError):
        pass
    return False


@contextlib.contextmanager
def build_lock(side: Path, wait: bool = True) -> Iterator[bool]:
    """Hold the lock of the cache ``side`` while it is built (another process building it waits, or with
    ``wait=False`` is told so); yields whether this process holds it."""
    if fcntl is None:
        yield True
        return
    with open(side.with_name(f".{side.stem}.lock"), "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _reuse_or_build(side: Path, meta: dict, build: Callable[[], None], wait: bool = True) -> tuple[Path, bool | None]:
    """``(side, built now)``: the cache ``side`` reused when fresh, else built by ``build()`` under its
    :func:`build_lock`, so no two processes compute one cache at once (``built`` None: another process
    is building it and ``wait`` is False)."""
    if _fresh(side, meta):
        return side, False
    with build_lock(side, wait) as held:
        if not held:
            return side, None
        if _fresh(side, meta):  # built by another process while this one waited
            return side, False
        build()
    return side, True


def _build(
    side: Path,
    policy,
    n: int,
    images: Callable[[int, int], np.ndarray],
    views: int | None,
    meta: dict,
    batch: int,
    progress: Callable[[int, int], None] | None,
    view_patches: bool = False,
) -> None:
    """Compute and publish the features of ``n`` items; ``images(a, b)`` gives items a..b-1's images,
    (b - a, S, S, 3) uint8 (``views`` None) or (b - a, views, S, S, 3) (``views`` per item: global
    outputs of each, the patch grid of the last, or of each with ``view_patches``)."""
    (dg,), pshape = policy.backbone_feature_shapes
    gshape = (n, dg) if views is None else (n, views, dg)
    if views is not None and view_patches:
        pshape = (views, *pshape)
    folder, stem = side.parent, side.stem
    tmps = []
    try:
        arrays = []
        for shape in (gshape, (n, *pshape)):  # pshape: per item
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".npy")
            os.close(fd)
            tmps.append(Path(tmp))
            arrays.append(np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float32, shape=shape))
        was_training = policy.training
        policy.eval()
        per = 1 if views is None else views
        step = max(1, batch // per)
        with torch.no_grad():
            for a in range(0, n, step):
                b = min(a + step, n)
                imgs = np.asarray(images(a, b))
                flat = imgs.reshape(-1, *imgs.shape[-3:])
                g, p = policy.backbone_features(torch.from_numpy(np.ascontiguousarray(flat.transpose(0, 3, 1, 2))))
                g, p = g.cpu().numpy(), p.cpu().numpy()
                if views is None:
                    arrays[0][a:b], arrays[1][a:b] = g, p
                else:
                    arrays[0][a:b] = g.reshape(b - a, views, dg)
                    p = p.reshape(b - a, views, *p.shape[1:])
                    arrays[1][a:b] = p if view_patches else p[:, -1]
                if progress is not None:
                    progress(b, n)
        policy.train(was_training)
        for arr in arrays:
            arr.flush()
        names = (f"{stem}-g.npy", f"{stem}-p.npy")
        for tmp, name in zip(tmps, names):
            _publish(tmp, folder / name)
        tmps.clear()
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".json")
        tmps.append(Path(tmp))
        with os.fdopen(fd, "w") as f:
            json.dump(
                {
                    "version": FEATURE_VERSION,
                    **meta,
                    "glob": names[0],
                    "patches": names[1],
                    "glob_shape": list(gshape[1:]),
                    "patch_shape": list(pshape),
                },
                f,
            )
        _publish(tmp, side)
        tmps.clear()
    finally:
        for t in tmps:
            t.unlink(missing_ok=True)


def ensure_features(
    frame_sidecar: str | os.PathLike,
    policy: PolicyNet,
    key: str | None = None,
    batch: int = 64,
    progress: Callable[[int, int], None] | None = None,
    style: str | None = None,
    relighting: Relighting | None = None,
    wait: bool = True,
) -> tuple[Path, bool | None]:
    """The feature cache of one frame cache for ``policy``'s frozen backbone: (its sidecar, built now).

    style: the features of the frames relit with this style (foreground from the frame cache's
    masks) by ``relighting`` (a :class:`~mimic_core.expansion.relight.Relighting`, default settings
    if None), as the dataset's sensor augmentation relights them.
    wait: when another process is building this cache, wait for it (True) or return at once with
    ``built`` None (the cache not there yet).
    """
    frame_sidecar = Path(frame_sidecar)
    frames = open_cache(frame_sidecar)
    images_name = json.loads(frame_sidecar.read_text())["images"]
    key = key or backbone_key(policy)
    meta = {"images": images_name, "rows": len(frames), "key": key}
    relighter: Relighting | None = None  # with a style only
    if style is not None:
        from mimic_core.expansion.relight import Relighting

        relighter = relighting or Relighting()
        meta["relight"] = relighter.describe(style)
    side = _sidecar(frame_sidecar, key, style, meta.get("relight"))

    def images(a: int, b: int) -> np.ndarray:
        imgs = np.asarray(frames.images[a:b])
        if style is None or relighter is None:
            return imgs
        return relighter.frames(imgs, None if frames.fg is None else np.asarray(frames.fg[a:b]), style)

    return _reuse_or_build(
        side, meta, lambda: _build(side, policy, len(frames), images, None, meta, batch, progress), wait
    )


def ensure_corrective_features(
    dataset: PolicyDataset,
    policy: PolicyNet,
    key: str | None = None,
    batch: int = 64,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Path, bool]:
    """The features of a :class:`~mimic_core.train.data.PolicyDataset`'s corrective samples' views (as
    the dataset gives them: the last T_h, resized to S), in its cache folder: (the sidecar, built now).
    A policy with ``coarse_grid`` gets every view's patch grid, the others the current view's."""
    from mimic_core.train.data import catalog_hash

    if dataset.corrective is None or dataset.expansions is None:
        raise CacheError("corrective features: the dataset has no expansions")
    key = key or backbone_key(policy)
    rows = dataset.corrective["path"].to_list()
    index = dataset.expansions / "index.parquet"
    c = dataset.cfg
    meta = {
        "index": catalog_hash(index),
        "samples": hashlib.sha256("\n".join(rows).encode()).hexdigest()[:16],
        "rows": len(rows),
        "key": key,
        "history": c.history,
        "image_size": c.image_size,
    }
    view_patches = policy.config.coarse_grid > 0
    if view_patches:  # only then, so the caches written before keep their names
        meta["view_patches"] = "all"

    def views(a: int, b: int) -> np.ndarray:
        return np.stack([dataset.corrective_views(j) for j in range(a, b)])

    return _dataset_features(
        dataset, "expansion", meta, policy, len(rows), views, c.history, batch, progress, view_patches
    )


def ensure_online_features(
    dataset: PolicyDataset,
    policy: PolicyNet,
    key: str | None = None,
    batch: int = 64,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[Path], bool]:
    """The features of a dataset's online-correction frames (:mod:`.online`: one per sample; a sample's
    history takes its window's rows), one cache per collect-online folder in the dataset's cache folder
    (``online-<digest>-<S>-feat-<key>``, the digest over that folder's index), so a DAgger round computes
    only its own new drives': (the sidecars in folder order, whether any was built now)."""
    from mimic_core.train.data import catalog_hash

    online = dataset.online
    if online is None:
        raise CacheError("online features: the dataset has no online samples")
    key = key or backbone_key(policy)
    c = dataset.cfg
    sides, built = [], False
    for i, folder in enumerate(online.folders):
        a, b = int(online.folder_starts[i]), int(online.folder_starts[i + 1])
        meta = {
            "index": [catalog_hash(folder / "index.parquet")],
            "rows": b - a,
            "key": key,
            "history": c.history,
            "image_size": c.image_size,
        }

        def images(x: int, y: int, a: int = a) -> np.ndarray:
            return online.frame_images(a + x, a + y)

        side, new = _dataset_features(dataset, "online", meta, policy, b - a, images, None, batch, progress)
        sides.append(side)
        built = built or new
    return sides, built


def _dataset_features(
    dataset: PolicyDataset,
    prefix: str,
    meta: dict,
    policy: PolicyNet,
    n: int,
    images: Callable[[int, int], np.ndarray],
    views: int | None,
    batch: int,
    progress: Callable[[int, int], None] | None,
    view_patches: bool = False,
) -> tuple[Path, bool]:
    """The features of ``n`` items a dataset makes (not a log's frames) in its cache folder, named
    ``<prefix>-<digest of meta>-<S>-feat-<key>``: reused when fresh, else built (:func:`_build`)."""
    digest = hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:12]
    dataset.cache_dir.mkdir(parents=True, exist_ok=True)
    side = dataset.cache_dir / f"{prefix}-{digest}-{dataset.cfg.image_size}-feat-{meta['key']}.json"
    side, built = _reuse_or_build(
        side, meta, lambda: _build(side, policy, n, images, views, meta, batch, progress, view_patches)
    )
    return side, bool(built)  # waited for: never None


__all__ = [
    "FeatureCache",
    "backbone_key",
    "ensure_corrective_features",
    "ensure_features",
    "ensure_online_features",
    "open_features",
]
