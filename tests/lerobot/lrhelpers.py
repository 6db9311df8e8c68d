"""What an export should hold, from the catalog, the policy's own dataset and the log, for the tests here."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import polars as pl

#: mean absolute difference (0..255) allowed between a decoded video frame and the log's frame (H.264 at
#: crf 18 against the log's JPEG: about 2 to 4 at 64x36, where every pixel is detail; the frame before or
#: after differs by far more, which the tests check too)
IMAGE_TOLERANCE = 6.0


def data_rows(root: Path) -> pl.DataFrame:
    """Every frame row of an export, in ``index`` order."""
    return pl.concat([pl.read_parquet(p) for p in sorted((root / "data").glob("*/*.parquet"))]).sort("index")


def episodes(root: Path) -> pl.DataFrame:
    return pl.concat([pl.read_parquet(p) for p in sorted((root / "meta/episodes").glob("*/*.parquet"))])


def policy_futures(catalog: Path) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """t_ns -> (future (40, 3), valid (40,), goal (3,)) of every catalog row, from the policy's own dataset."""
    from mimic_core.train.data import PolicyDataset

    out = {}
    for split in ("train", "val", "test"):
        ds = PolicyDataset(catalog, split, keep_only=False, with_images=False)
        for m, f, v, g in zip(ds.meta, ds.future, ds.valid, ds.goal, strict=True):
            out[m["t_ns"]] = (f, v, g)
    return out


def log_images(log_path: Path, frames: np.ndarray) -> np.ndarray:
    """The log's camera frames, decoded: (n, H, W, 3) uint8."""
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(log_path) as log:
            return np.stack([log.frames.image(int(k)) for k in frames])


def resized(images: np.ndarray, width: int, height: int) -> np.ndarray:
    import cv2

    return np.stack([cv2.resize(im, (width, height), interpolation=cv2.INTER_AREA) for im in images])


def mean_abs_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per frame mean absolute difference of two (n, H, W, 3) uint8 stacks."""
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).reshape(len(a), -1).mean(1)
