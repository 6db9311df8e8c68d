"""Online-correction samples for training (``mimic train --online DIR``): :class:`OnlineSamples`.

A ``mimic collect-online`` folder (:mod:`mimic_core.eval.closed_loop.online`)
holds closed-loop drives of a policy, each step relabelled by the privileged
expert. A sample is one step: its history is the drive's own last T_h steps
within the step's segment (the first repeated while there are fewer, as the
streaming policy fills its history), its inputs are what the policy read (the
S x S image, the true ego state, the goal, the camera), and its label is the
expert's 8 s from that state. Items have the keys of every other dataset item
(:func:`mimic_core.train.data.make_item`), subset ``online`` and behaviour
``yield`` (the expert slows for someone within the label's first 2 s) or
``online``. With ``balance`` the ``yield`` samples together weigh as much in
the loss as the others together (inverse class frequency, as the catalog
balances behaviours), each at most ``YIELD_WEIGHT_MAX`` (or the run's ``yield_weight_max``) times an
``online`` one (weight 1); without, every sample weighs 1.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import polars as pl

from mimic_core.expansion.dataset import decode_images
from mimic_core.model.streaming import history_rows
from mimic_core.train.errors import DataError

ONLINE_FORMAT = "mimic.online/1"
#: a yielding sample weighs at most this many times another online sample
YIELD_WEIGHT_MAX = 5.0


class OnlineSamples:
    """The samples of one collect-online folder. Sample ``j`` is step ``j`` of the drives in index order
    (route, step), and its frame is frame ``j``: the drives' arrays are kept in memory with their frames
    as JPEG (~8 kB a step), decoded when asked for.

    ``history``: T_h; ``image_size``: S (images of another size are resized with area averaging);
    ``future``: T (the labels' first T steps); ``yield_weight_max``: with ``balance``, the most a yielding
    sample weighs against another online one."""

    def __init__(
        self,
        folders: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
        history: int,
        image_size: int,
        future: int,
        balance: bool = True,
        yield_weight_max: float = YIELD_WEIGHT_MAX,
    ):
        many = [folders] if isinstance(folders, (str, os.PathLike)) else list(folders)
        if not many:
            raise DataError("online samples: no collect-online folder given")
        self.folders = [Path(f) for f in many]
        self.docs = [_read_record(f) for f in self.folders]
        self.history, self.image_size, self.future = int(history), int(image_size), int(future)
        parts = []
        for i, f in enumerate(self.folders):
            idx = f / "index.parquet"
            try:
                part = pl.read_parquet(idx)
            except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
                raise DataError(f"{idx}: not a parquet index ({type(e).__name__})") from None
            parts.append(part.with_columns(pl.lit(i, pl.Int32).alias("folder")))
        self.index = pl.concat(parts).sort("folder", "route", "step")
        #: sample index of each folder's first sample, and the total last: folder i's are starts[i] .. starts[i + 1] - 1
        counts = np.bincount(self.index["folder"].to_numpy(), minlength=len(self.folders))
        self.folder_starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        paths = [str(self.folders[i] / p) for i, p in zip(self.index["folder"], self.index["path"])]
        self._drives: list[dict] = []
        self._drive_of = np.zeros(len(paths), np.int32)  # sample -> its drive
        self._first = np.zeros(len(paths), np.int64)  # sample -> the sample of its drive's step 0
        order: dict[str, int] = {}
        for j, (path, step) in enumerate(zip(paths, self.index["step"].to_list())):
            if path not in order:
                order[path] = len(self._drives)
                self._drives.append(self._load(path))
            self._drive_of[j] = order[path]
            self._first[j] = j - int(step)
        self.yielding = (
            self.index["yielding"].to_numpy().astype(bool)
            if "yielding" in self.index.columns
            else np.zeros(self.index.height, bool)
        )
        share = float(self.yielding.mean()) if len(self.yielding) else 0.0
        w_yield = min(float(yield_weight_max), (1.0 - share) / share) if balance and share > 0 else 1.0
        self.weights = np.where(self.yielding, w_yield, 1.0).astype(np.float32)
        for d in self._drives:
            if d["future"].shape[1] < self.future:
                raise DataError(f"{d['where']}: labels of {d['future'].shape[1]} steps, the model needs {self.future}")

    def _load(self, path: str) -> dict:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise DataError(f"{p}: not a collect-online drive ({type(e).__name__})") from None
        d["where"] = p
        return d

    def __len__(self) -> int:
        return self.index.height

    def _local(self, j: int) -> tuple[dict, int]:
        return self._drives[int(self._drive_of[j])], int(j - self._first[j])

    def window_rows(self, j: int) -> np.ndarray:
        """The T_h frames (sample indices, oldest first) of sample ``j``'s history: its segment's last
        T_h steps, the segment's first repeated while there are fewer."""
        d, k = self._local(j)
        seg = d["segment"]
        first = k
        while first > 0 and seg[first - 1] == seg[k] and k - first + 1 < self.history:
            first -= 1
        steps = np.concatenate([np.full(self.history - (k - first + 1), first), np.arange(first, k + 1)])
        return self._first[j] + steps

    def folder_of(self, j: int) -> int:
        """The folder (index into ``folders``) sample ``j`` comes from."""
        return int(np.searchsorted(self.folder_starts, j, "right") - 1)

    def frame_images(self, a: int, b: int) -> np.ndarray:
        """Frames ``a .. b - 1`` as the policy read them, resized to S: (b - a, S, S, 3) uint8 RGB."""
        out = []
        for j in range(a, b):
            d, k = self._local(j)
            offs = d["images_jpeg_offsets"]
            im = decode_images(d["images_jpeg"], offs[k : k + 2], where=d["where"])[0]
            if im.shape[0] != self.image_size or im.shape[1] != self.image_size:
                im = cv2.resize(im, (self.image_size, self.image_size), interpolation=cv2.INTER_AREA)
            out.append(im)
        return np.stack(out) if out else np.zeros((0, self.image_size, self.image_size, 3), np.uint8)

    def views(self, j: int) -> np.ndarray:
        """Sample ``j``'s T_h history images, (T_h, S, S, 3) uint8 RGB."""
        rows = self.window_rows(j)
        frames = {int(r): self.frame_images(int(r), int(r) + 1)[0] for r in np.unique(rows)}
        return np.stack([frames[int(r)] for r in rows])

    def arrays(self, j: int) -> dict:
        """Sample ``j``'s item arrays without the view: frame_dt, ego, goal, camera, future, valid, weight."""
        d, k = self._local(j)
        steps = self.window_rows(j) - self._first[j]
        frame_dt, ego = history_rows([int(t) for t in d["t_ns"][steps]], list(d["ego"][steps]))
        return {
            "frame_dt": frame_dt,
            "ego": ego,
            "goal": d["goal"][k],
            "camera": d["camera"],
            "future": d["future"][k, : self.future],
            "valid": np.ones(self.future, bool),
            "weight": self.weights[j],
        }

    def meta(self, j: int) -> dict:
        r = self.index.row(j, named=True)
        return {
            "sample_id": r["id"],
            "log": f"online/{self.folders[int(r['folder'])].name}/route_{int(r['route']):03d}",
            "t_ns": int(r["t_ns"]),
            "frame": int(r["step"]),
            "split": "train",
            "subset": "online",
            "behavior": "yield" if self.yielding[j] else "online",
        }

    def describe(self) -> dict:
        return {
            "folders": [str(f) for f in self.folders],
            "samples": len(self),
            "yielding": int(self.yielding.sum()),
            "yield_weight": float(self.weights[self.yielding].max()) if self.yielding.any() else None,
            "routes": int(self.index.select("folder", "route").unique().height),
            "collected_with": [d.get("checkpoint") for d in self.docs],
            "settings": [d.get("settings") for d in self.docs],
            "privileged": True,
        }


def _read_record(folder: Path) -> dict:
    doc_path = folder / "collect.json"
    try:
        doc = json.loads(doc_path.read_text())
    except OSError:
        raise DataError(f"{doc_path}: no collect-online record (run mimic collect-online first)") from None
    except json.JSONDecodeError as e:
        raise DataError(f"{doc_path}: not JSON ({e.msg})") from None
    if doc.get("format") != ONLINE_FORMAT:
        raise DataError(f"{doc_path}: format {doc.get('format')!r}, expected {ONLINE_FORMAT}")
    return doc


__all__ = ["ONLINE_FORMAT", "OnlineSamples"]
