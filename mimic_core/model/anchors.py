"""Trajectory anchors: K-means cluster centres of training futures, one set per horizon.

Each head (I, S, M, L at T/8, T/4, T/2, T steps) has ``k`` anchors of its own
length. The clustering runs on the flattened (x, y) waypoints of the futures
that are valid over that whole horizon; an anchor's yaw is the circular mean of
its members' yaws. Anchors are sorted by the bearing of their endpoint, then its
distance, so the order is stable and reads left-to-right in a viewer.

Stored as safetensors: one ``(K, T_i, 3)`` float32 tensor per head (``I``,
``S``, ``M``, ``L``) plus ``<head>.count`` (K,) int64, the number of training
futures in each cluster; the metadata holds the horizons.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import torch

from ..errors import MimicError, ShapeError, check_shape
from ..io.atomic import atomic_write
from .config import HEAD_NAMES


class AnchorError(MimicError):
    """Anchors cannot be computed or read as asked; the message names the file or the problem."""


class Anchors(Mapping):
    """Head name -> ``(K, T_i, 3)`` float32 tensor of anchor trajectories (x, y, psi; ego frame).

    ``counts``: head name -> ``(K,)`` int64, training futures per cluster (zeros when unknown).
    """

    def __init__(self, trajs: Mapping[str, torch.Tensor], counts: Mapping[str, torch.Tensor] | None = None):
        if list(trajs) != list(HEAD_NAMES):
            raise AnchorError(f"anchors: expected heads {list(HEAD_NAMES)}, got {list(trajs)}")
        ks = set()
        prev = 0
        self._trajs: dict[str, torch.Tensor] = {}
        for name, t in trajs.items():
            t = torch.as_tensor(t, dtype=torch.float32).contiguous()
            if t.ndim != 3 or t.shape[-1] != 3 or t.shape[1] <= prev:
                raise ShapeError(f"anchors {name}: expected (K, T_i, 3) with increasing T_i, got {tuple(t.shape)}")
            prev = t.shape[1]
            ks.add(t.shape[0])
            self._trajs[name] = t
        if len(ks) != 1:
            raise AnchorError(f"anchors: every head needs the same K, got {sorted(ks)}")
        self.k = ks.pop()
        self.counts: dict[str, torch.Tensor] = {}
        for name in HEAD_NAMES:
            c = None if counts is None else counts.get(name)
            self.counts[name] = (
                torch.zeros(self.k, dtype=torch.int64)
                if c is None
                else torch.as_tensor(c, dtype=torch.int64).reshape(self.k)
            )

    def __getitem__(self, name: str) -> torch.Tensor:
        return self._trajs[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._trajs)

    def __len__(self) -> int:
        return len(self._trajs)

    @property
    def horizons(self) -> tuple[int, ...]:
        return tuple(int(t.shape[1]) for t in self._trajs.values())

    def __repr__(self) -> str:
        return f"Anchors(k={self.k}, horizons={self.horizons})"

    def save(self, path: str | Path) -> None:
        """Write ``path`` atomically (safetensors)."""
        from safetensors.torch import save_file

        path = Path(path)
        tensors = {name: t.contiguous() for name, t in self._trajs.items()}
        tensors.update({f"{name}.count": c.contiguous() for name, c in self.counts.items()})
        meta = {"format": "mimic-anchors", "horizons": json.dumps(list(self.horizons)), "k": str(self.k)}
        with atomic_write(path) as tmp:
            save_file(tensors, tmp, metadata=meta)

    @classmethod
    def load(cls, path: str | Path) -> Anchors:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        path = Path(path)
        if not path.is_file():
            raise AnchorError(f"{path}: no such anchors file")
        try:
            tensors = load_file(str(path))
        except (SafetensorError, OSError, ValueError) as e:
            raise AnchorError(f"{path}: not a safetensors anchors file ({str(e).splitlines()[0]})") from None
        missing = [h for h in HEAD_NAMES if h not in tensors]
        if missing:
            raise AnchorError(f"{path}: anchors file lacks head(s) {', '.join(missing)}")
        try:
            return cls({h: tensors[h] for h in HEAD_NAMES}, {h: tensors.get(f"{h}.count") for h in HEAD_NAMES})
        except (AnchorError, ShapeError) as e:
            raise AnchorError(f"{path}: {e}") from None

    def matches(self, k: int, horizons: tuple[int, ...]) -> bool:
        return self.k == k and self.horizons == tuple(horizons)


def _sort_key(endpoints: np.ndarray) -> np.ndarray:
    """Order of anchors by endpoint bearing (left to right = decreasing bearing), then distance."""
    bearing = np.round(np.arctan2(endpoints[:, 1], endpoints[:, 0]), 6)
    dist = np.round(np.hypot(endpoints[:, 0], endpoints[:, 1]), 6)
    return np.lexsort((dist, -bearing))


def cluster_horizon(futures: np.ndarray, k: int, seed: int = 0, n_init: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """K-means over ``futures (N, T_i, 3)`` -> centres ``(k, T_i, 3)`` float32 and counts ``(k,)``.

    Clusters on flattened x, y; each centre's yaw is the circular mean of its members' yaws.
    """
    from sklearn.cluster import KMeans
    from sklearn.exceptions import ConvergenceWarning

    n, steps, _ = futures.shape
    xy = futures[:, :, :2].reshape(n, steps * 2).astype(np.float64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        km = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(xy)
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):
            warnings.warn(f"anchors: K-means over {n} futures of {steps} steps: {w.message}", stacklevel=3)
    labels = km.labels_
    centres = np.zeros((k, steps, 3), np.float64)
    centres[:, :, :2] = km.cluster_centers_.reshape(k, steps, 2)
    counts = np.bincount(labels, minlength=k)
    psi = futures[:, :, 2].astype(np.float64)
    for j in range(k):
        members = psi[labels == j]
        if len(members):
            centres[j, :, 2] = np.arctan2(np.sin(members).mean(0), np.cos(members).mean(0))
    order = _sort_key(centres[:, -1, :2])
    return centres[order].astype(np.float32), counts[order].astype(np.int64)


def compute_anchors(
    futures: np.ndarray,
    valid: np.ndarray,
    k: int = 64,
    seed: int = 0,
    horizons: tuple[int, ...] = (5, 10, 20, 40),
    n_init: int = 10,
) -> Anchors:
    """K-means anchors per horizon from training futures.

    ``futures``: (N, T, 3) float32 waypoints (x, y, psi) in the ego frame, 5 Hz;
    ``valid``: (N, T) bool. A sample counts for a horizon only if it is valid over
    all of that horizon's steps. Raises :class:`AnchorError` if fewer than ``k``
    samples qualify for some horizon.
    """
    futures = np.asarray(futures)
    valid = np.asarray(valid)
    check_shape("futures", futures, (None, None, 3), "f")
    check_shape("valid", valid, (futures.shape[0], futures.shape[1]))
    if valid.dtype != np.bool_:
        raise ShapeError(f"valid: expected dtype bool, got {valid.dtype}")
    if futures.shape[1] < horizons[-1]:
        raise ShapeError(f"futures: {futures.shape[1]} steps, fewer than the longest horizon {horizons[-1]}")
    if not np.isfinite(futures[valid]).all():
        raise AnchorError("anchors: futures hold non-finite values at valid steps")
    trajs, counts = {}, {}
    for name, steps in zip(HEAD_NAMES, horizons):
        keep = valid[:, :steps].all(axis=1)
        n = int(keep.sum())
        if n < k:
            raise AnchorError(f"anchors: only {n} futures are valid over {steps} steps, need at least k={k}")
        c, cnt = cluster_horizon(futures[keep, :steps], k, seed=seed, n_init=n_init)
        trajs[name] = torch.from_numpy(c)
        counts[name] = torch.from_numpy(cnt)
    return Anchors(trajs, counts)
