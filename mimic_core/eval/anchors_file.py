"""The policy's anchors file, read for the viewers: ``anchors.safetensors`` -> one array per horizon head.

The file holds float32 tensors ``I`` (K, 5, 3), ``S`` (K, 10, 3), ``M``
(K, 20, 3), ``L`` (K, 40, 3): anchor trajectories [x, y, psi] in the ego
frame, 5 Hz from 0.2 s, like PREDICTIONS' ``traj``; beside them int64
``<head>.count`` (K,), and metadata ``{"format": "mimic-anchors", "horizons":
"[5, 10, 20, 40]", "k": "64"}``. A training run keeps it at
``RUN_DIR/anchors.safetensors`` and in every checkpoint directory
(``RUN_DIR/checkpoints/<name>/``, the newest named by
``RUN_DIR/checkpoints/latest``); :func:`find_anchors` takes any of these.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mimic_core.errors import NO_SUCH_FILE, LogError
from mimic_core.eval.contract import HEAD_STEPS

ANCHORS_FILE = "anchors.safetensors"
#: the heads that have anchors, in horizon order
ANCHOR_HEADS: tuple[str, ...] = ("I", "S", "M", "L")
FORMAT = "mimic-anchors"


class AnchorsFileError(LogError):
    """An anchors file (or the folder meant to hold one) cannot be read; the message names it."""


def find_anchors(path: str | os.PathLike) -> Path:
    """The anchors file ``path`` names: the file itself, or ``anchors.safetensors`` in a checkpoint or run folder.

    A folder is searched in this order: ``DIR/anchors.safetensors``; the
    checkpoint named by ``DIR/checkpoints/latest``; the only checkpoint under
    ``DIR/checkpoints``.
    """
    p = Path(path)
    if p.is_file():
        return p
    if not p.exists():
        raise AnchorsFileError(p, NO_SUCH_FILE)
    direct = p / ANCHORS_FILE
    if direct.is_file():
        return direct
    ckpts = p / "checkpoints"
    latest = ckpts / "latest"
    if latest.is_file():
        named = ckpts / latest.read_text().strip() / ANCHORS_FILE
        if named.is_file():
            return named
    found = sorted(ckpts.glob(f"*/{ANCHORS_FILE}")) if ckpts.is_dir() else []
    if len(found) == 1:
        return found[0]
    raise AnchorsFileError(
        p,
        f"no {ANCHORS_FILE} here nor in a checkpoint below it"
        + (f" ({len(found)} checkpoints and no checkpoints/latest)" if found else ""),
    )


def read_anchors(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The anchors of each horizon head: {"I": (K, 5, 3), "S": (K, 10, 3), "M": (K, 20, 3), "L": (K, 40, 3)} float32.

    ``path``: the file, or a folder :func:`find_anchors` searches. Every head
    must be there, with the contract's steps, one K for all, finite values.
    """
    p = find_anchors(path)
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(p), framework="numpy") as f:
            meta = f.metadata() or {}
            names = set(f.keys())
            tensors = {h: f.get_tensor(h) for h in ANCHOR_HEADS if h in names}
    except (SafetensorError, OSError, ValueError) as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise AnchorsFileError(p, f"not a safetensors anchors file ({first})") from None
    if meta.get("format", FORMAT) != FORMAT:
        raise AnchorsFileError(p, f"metadata format is {meta['format']!r}, expected {FORMAT!r}")
    missing = [h for h in ANCHOR_HEADS if h not in tensors]
    if missing:
        raise AnchorsFileError(p, f"lacks head(s) {', '.join(missing)} (has {', '.join(sorted(names)) or 'nothing'})")
    ks = set()
    out = {}
    for h in ANCHOR_HEADS:
        a = tensors[h]
        if a.ndim != 3 or a.shape[1:] != (HEAD_STEPS[h], 3):
            raise AnchorsFileError(p, f"head {h} has shape {tuple(a.shape)}, expected (K, {HEAD_STEPS[h]}, 3)")
        if not np.isfinite(a).all():
            raise AnchorsFileError(p, f"head {h} has NaN or infinite values")
        ks.add(a.shape[0])
        out[h] = np.ascontiguousarray(a, np.float32)
    if len(ks) != 1:
        raise AnchorsFileError(p, f"the heads have different numbers of anchors {sorted(ks)}")
    if "horizons" in meta:
        try:
            horizons = [int(x) for x in json.loads(meta["horizons"])]
        except (ValueError, TypeError):
            raise AnchorsFileError(p, f"metadata horizons {meta['horizons']!r} is not a list of integers") from None
        if horizons != [HEAD_STEPS[h] for h in ANCHOR_HEADS]:
            raise AnchorsFileError(
                p, f"metadata horizons {horizons} differ from the heads' {[HEAD_STEPS[h] for h in ANCHOR_HEADS]}"
            )
    return out


__all__ = ["ANCHORS_FILE", "ANCHOR_HEADS", "AnchorsFileError", "find_anchors", "read_anchors"]
