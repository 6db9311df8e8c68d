"""Per-log cache of a frozen backbone's outputs for every cached frame, so training skips the backbone.

With a frozen backbone (``cpu-small``: efficientnet-lite0 in eval mode) the
backbone's outputs for a frame never change, and they are ~95 % of a training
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
same outputs. Images that change per draw (relighting, expanded views) cannot
use it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mimic_core.train.errors import CacheError
from mimic_core.train.frame_cache import _publish, open_cache

FEATURE_VERSION = 1


def backbone_key(policy) -> str:
    """12 hex digits over the backbone settings, the image size and the backbone's weights."""
    c = policy.config
    h = hashlib.sha256(json.dumps({"v": FEATURE_VERSION, "backbone": c.backbone, "pretrained": c.pretrained,
                                   "image_size": c.image_size, "cnn": list(c.cnn_channels),
                                   "vit": c.to_dict()["vit"]}, sort_keys=True).encode())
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


def _sidecar(frame_sidecar: Path, key: str) -> Path:
    return frame_sidecar.with_name(f"{frame_sidecar.stem}-feat-{key}.json")


def open_features(sidecar: Path) -> FeatureCache:
    try:
        d = json.loads(sidecar.read_text())
        glob = np.load(sidecar.parent / d["glob"], mmap_mode="r")
        patches = np.load(sidecar.parent / d["patches"], mmap_mode="r")
    except (OSError, ValueError, KeyError) as e:
        raise CacheError(f"{sidecar}: feature cache unreadable ({type(e).__name__}: {e})") from None
    return FeatureCache(sidecar, glob, patches)


def ensure_features(frame_sidecar: str | os.PathLike, policy, key: str | None = None, batch: int = 64,
                    progress: Callable[[int, int], None] | None = None) -> tuple[Path, bool]:
    """The feature cache of one frame cache for ``policy``'s frozen backbone: (its sidecar, built now)."""
    frame_sidecar = Path(frame_sidecar)
    frames = open_cache(frame_sidecar)
    images_name = json.loads(frame_sidecar.read_text())["images"]
    key = key or backbone_key(policy)
    side = _sidecar(frame_sidecar, key)
    try:
        d = json.loads(side.read_text())
        if d.get("version") == FEATURE_VERSION and d.get("images") == images_name and d.get("rows") == len(frames):
            open_features(side)
            return side, False
    except (OSError, ValueError, CacheError):
        pass
    (dg,), pshape = policy.backbone_feature_shapes
    folder = side.parent
    stem = side.stem
    tmps = []
    try:
        arrays = []
        for shape in ((len(frames), dg), (len(frames), *pshape)):
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".npy")
            os.close(fd)
            tmps.append(Path(tmp))
            arrays.append(np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float32, shape=shape))
        was_training = policy.training
        policy.eval()
        with torch.no_grad():
            for a in range(0, len(frames), batch):
                imgs = torch.from_numpy(np.ascontiguousarray(frames.images[a:a + batch].transpose(0, 3, 1, 2)))
                g, p = policy.backbone_features(imgs)
                arrays[0][a:a + len(imgs)] = g.cpu().numpy()
                arrays[1][a:a + len(imgs)] = p.cpu().numpy()
                if progress is not None:
                    progress(min(a + batch, len(frames)), len(frames))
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
            json.dump({"version": FEATURE_VERSION, "images": images_name, "rows": len(frames), "key": key,
                       "glob": names[0], "patches": names[1], "glob_shape": [dg], "patch_shape": list(pshape)}, f)
        _publish(tmp, side)
        tmps.clear()
    finally:
        for t in tmps:
            t.unlink(missing_ok=True)
    return side, True


__all__ = ["FeatureCache", "backbone_key", "ensure_features", "open_features"]
