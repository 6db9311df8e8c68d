"""Open-loop predictions of a trained policy over a catalog split (``mimic predict``).

Two parquet files, PREDICTIONS (``out``) and SAMPLES.parquet beside it, in the
contract that evaluation and the viewers read: their columns, dtypes and
rules are :mod:`mimic_core.eval.contract`'s (and ``docs/eval.md``'s), and
they are built and written by its :func:`~mimic_core.eval.contract.prediction_rows`,
:func:`~mimic_core.eval.contract.sample_rows` and writers. What this module puts in them:

- PREDICTIONS: only the last decoder layer's outputs (the layer inference
  uses). Heads ``I``, ``S``, ``M``, ``L`` (horizons T/8, T/4, T/2, T): every
  anchor's mode, ``mode`` its rank within the head by score (0 = best),
  ``anchor`` the anchor it refines, ``score`` the sigmoid probability; ``QF``
  (query-free, T/4): one mode 0 of score 1.0 (it has no score); ``final``: the
  top modes after NMS over head L, ``mode`` the NMS order (the modes that
  survive suppression by score, then the best suppressed ones if fewer than 6
  survive). A regression baseline (config ``architecture`` ``vint`` or
  ``citywalker``) writes only ``final``: one mode of score 1. One sample's
  rows are together, its heads in that order.
- SAMPLES: ``sample_id`` is ``<log stem>_<t_ns>`` (regular) or the expansion
  id ``<log stem>_<t_ns>_a+0.50_sin_none`` (recovery); ``split`` the effective
  split; ``subset`` ``regular``, or ``recovery``: the observations perturbed
  (history re-rendered from laterally shifted poses), the label the shifted
  future; ``valid`` False where the log has ended; and the optional columns
  ``v``, ``w`` (the current frame's speed and yaw rate) and ``goal_d``,
  ``goal_cos``, ``goal_sin`` (the goal in the ego frame), which the analytic
  baselines read.

File-level key-value metadata of both files: ``config_hash`` (the
checkpoint's model config hash), ``catalog_hash`` (sha256 of the catalog file,
16 hex digits), ``checkpoint``, ``split``, ``split_scheme``, ``catalog`` and
``log_dirs`` (the catalog's absolute path and a JSON list of the folders its
logs were found in: where ``mimic failures`` looks for them). Read it with
:func:`mimic_core.eval.contract.read_metadata`.

``recovery=True`` adds, for every test sample whose window can be perturbed
(the expansion's skip rules: parked, sharp turn, ...), the sample with a
lateral shift of +alpha / -alpha metres (alternating) applied through
:func:`mimic_core.expansion.dataset.expand_window` - the paper's CoS-Recovery
analogue; the regular samples stay in the files too.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import polars as pl
import torch

from mimic_core.eval.contract import (
    PREDICTIONS_SCHEMA,
    SAMPLES_OPTIONAL_SCHEMA,
    SAMPLES_SCHEMA,
    prediction_rows,
    provenance_metadata,
    sample_rows,
    write_predictions,
    write_samples,
)
from mimic_core.train.errors import TrainError

if TYPE_CHECKING:
    from mimic_core.train.data import PolicyDataset


def resolve_checkpoint(source: str | os.PathLike) -> Path:
    """A run directory (its newest checkpoint) or a checkpoint directory (holding config.json)."""
    from mimic_core.train.loop import latest_checkpoint

    p = Path(source)
    if (p / "config.json").is_file():
        return p
    latest = latest_checkpoint(p)
    if latest is not None:
        return latest
    if not p.exists():
        raise TrainError(f"{p}: no such run directory or checkpoint")
    raise TrainError(f"{p}: neither a checkpoint (no config.json) nor a run directory with a checkpoint")


class _Rows:
    """Accumulates prediction and sample frames batch by batch, built by the contract's
    :func:`~mimic_core.eval.contract.prediction_rows` and :func:`~mimic_core.eval.contract.sample_rows`."""

    def __init__(self, heads: dict[str, int]):
        self.heads = heads
        self.pred: list[pl.DataFrame] = []
        self.samples: list[pl.DataFrame] = []

    def add(self, policy, batch: dict[str, torch.Tensor], meta: list[dict]) -> None:

        out = policy(batch, mask_tokens=False)
        modes, mode_scores, _ = policy.final_modes(out)
        last = getattr(out, "last", None)  # None for a regression baseline: its one mode is all it has
        n = len(meta)
        ids, logs, t_ns = ([m[c] for m in meta] for c in ("sample_id", "log", "t_ns"))
        heads = []  # (rows, modes per sample) per head, each head's rows sample by sample
        if last is not None:
            for h in self.heads:
                scores, trajs = torch.sigmoid(last.scores[h]).cpu().numpy(), last.trajs[h].cpu().numpy()
                order = np.argsort(-scores, axis=1, kind="stable")  # mode = rank by score, anchor = the slot
                ranked = np.take_along_axis(trajs, order[:, :, None, None], 1)
                heads.append(
                    (
                        prediction_rows(h, ids, logs, t_ns, ranked, np.take_along_axis(scores, order, 1), anchor=order),
                        order.shape[1],
                    )
                )
            heads.append((prediction_rows("QF", ids, logs, t_ns, last.qf.cpu().numpy()[:, None], np.ones((n, 1))), 1))
        modes = modes.cpu().numpy()
        heads.append((prediction_rows("final", ids, logs, t_ns, modes, mode_scores.cpu().numpy()), modes.shape[1]))
        # one sample's rows together (its heads in order), as the file has always had them
        sample = np.concatenate([np.repeat(np.arange(n), k) for _, k in heads])
        self.pred.append(
            pl.concat([f for f, _ in heads])
            .with_columns(pl.Series("_sample", sample))
            .sort("_sample", maintain_order=True)
            .drop("_sample")
        )
        ego, goal = batch["ego"].cpu().numpy(), batch["goal"].cpu().numpy()
        self.samples.append(
            sample_rows(
                {
                    **{c: [m[c] for m in meta] for c in SAMPLES_SCHEMA.names() if c not in ("gt", "valid")},
                    "gt": batch["future"].cpu().numpy(),
                    "valid": batch["valid"].cpu().numpy(),
                    # the current frame's speed and yaw rate and the goal, for the analytic baselines
                    "v": ego[:, -1, 0],
                    "w": ego[:, -1, 1],
                    "goal_d": goal[:, 0],
                    "goal_cos": goal[:, 1],
                    "goal_sin": goal[:, 2],
                }
            )
        )

    def frames(self) -> tuple[pl.DataFrame, pl.DataFrame]:

        return (
            pl.concat(self.pred) if self.pred else pl.DataFrame(schema=PREDICTIONS_SCHEMA),
            pl.concat(self.samples)
            if self.samples
            else pl.DataFrame(schema={**SAMPLES_SCHEMA, **SAMPLES_OPTIONAL_SCHEMA}),
        )


#: bump when the re-rendering or the choice of recovery samples changes: cached recovery sets are then remade
RECOVERY_VERSION = 5  # 5: a shifted camera stands on the ground under its shifted position (curbs)


def recovery_items(
    ds: PolicyDataset, alpha: float, progress: Callable[[int], None] | None = None, arrays_out: list | None = None
) -> Iterable[dict]:
    """The dataset's regular samples with a lateral perturbation of +alpha / -alpha (alternating), items
    as :meth:`PolicyDataset.corrective_item` gives; windows the expansion skips are left out.
    ``arrays_out``: a list that receives each (expansion index row, sample arrays) made."""
    from mimic_core.expansion.dataset import ExpandConfig, expand_window
    from mimic_core.expansion.synth import SynthConfig, WindowSynth
    from mimic_core.io import open_log

    size = (ds.cfg.image_size, ds.cfg.image_size)
    rows = ds.selected.with_row_index("_i")
    for (name,), grp in rows.group_by("log", maintain_order=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_log(ds.logs[name].path, camera=ds.logs[name].camera_name) as log:
                synth = WindowSynth(log, SynthConfig(size=size))
                for row in grp.iter_rows(named=True):
                    a = alpha if row["_i"] % 2 == 0 else -alpha
                    made = expand_window(
                        synth, row, ExpandConfig(alphas=(a,), styles=("none",), synth=SynthConfig(size=size))
                    )
                    if progress is not None:
                        progress(1)
                    for idx, arrays in made:
                        if idx["status"] != "ok":
                            continue
                        if arrays_out is not None:
                            arrays_out.append((idx, arrays))
                        meta = {
                            "sample_id": idx["id"],
                            "log": name,
                            "t_ns": int(row["t_ns"]),
                            "frame": int(row["frame"]),
                            "split": row["split"],
                            "subset": "recovery",
                            "behavior": row["behavior"],
                        }
                        yield ds.corrective_item(arrays, meta, float(row["weight"] or 0.0), where=idx["id"])


def ensure_recovery_set(
    ds: PolicyDataset, alpha: float, root: Path, progress: Callable[[int], None] | None = None
) -> tuple[Path, bool]:
    """:func:`recovery_items`' samples written once, as a ``mimic expand`` folder (raw views, so the items
    read back are the ones made), under ``root/recovery-<digest>``: (the folder, made now).

    The digest covers the catalog, the split, alpha, the model's T_h and S and :data:`RECOVERY_VERSION`,
    so every policy scored on the same data reads the same recovery samples and none re-renders them.
    """
    from mimic_core.expansion.dataset import write_index, write_sample
    from mimic_core.io.atomic import atomic_write_text

    c = ds.cfg
    key = {
        "version": RECOVERY_VERSION,
        "catalog": ds.catalog_hash,
        "split": ds.split,
        "alpha": float(alpha),
        "history": c.history,
        "image_size": c.image_size,
        "future": c.future,
        "samples": hashlib.sha256("\n".join(m["sample_id"] for m in ds.meta).encode()).hexdigest()[:16],
    }
    folder = Path(root) / f"recovery-{hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]}"
    done = folder / "recovery.json"
    try:
        if json.loads(done.read_text()) == key and (folder / "index.parquet").is_file():
            return folder, False
    except (OSError, ValueError):
        pass
    tmp = folder.with_name(f".tmp-{folder.name}-{os.getpid()}")  # built aside, then moved in whole
    shutil.rmtree(tmp, ignore_errors=True)
    rows, made = [], []
    try:
        for _ in recovery_items(ds, alpha, progress, arrays_out=made):
            for idx, arrays in made:
                rel = Path("samples") / Path(idx["log"]).stem / f"{idx['id']}.npz"
                write_sample(tmp / rel, arrays, None)
                rows.append({**idx, "path": str(rel)})
            made.clear()
        tmp.mkdir(parents=True, exist_ok=True)
        write_index(tmp, rows)
        atomic_write_text(tmp / "recovery.json", json.dumps(key, sort_keys=True) + "\n")
        shutil.rmtree(folder, ignore_errors=True)
        os.replace(tmp, folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return folder, True


def _batches(items: Iterable[dict], batch_size: int):
    from mimic_core.train.data import collate

    buf = []
    for it in items:
        buf.append(it)
        if len(buf) == batch_size:
            yield collate(buf)
            buf = []
    if buf:
        yield collate(buf)


@dataclass
class PredictResult:
    predictions: Path
    samples: Path
    n_samples: int
    n_recovery: int
    rows: int
    checkpoint: Path


def predict(
    source: str | os.PathLike,
    catalog: str | os.PathLike,
    out: str | os.PathLike,
    *,
    split: str = "test",
    recovery: bool = False,
    alpha: float = 0.5,
    logs: Iterable[str | os.PathLike] | None = None,
    cache_dir: str | os.PathLike | None = None,
    batch_size: int = 32,
    device: str = "cpu",
    cached_features: bool = True,
    progress: Callable[[str, int, int], None] | None = None,
) -> PredictResult:
    """Write PREDICTIONS (``out``) and SAMPLES (beside it) for one split; see the module docstring.

    The recovery samples are made once and kept in the cache folder (:func:`ensure_recovery_set`);
    with a frozen backbone and ``cached_features`` the model reads its cached outputs
    (:mod:`.feature_cache`), which gives the same predictions. progress(stage, done, total) with
    stage ``regular`` or ``recovery``.
    """
    from mimic_core.model import load_checkpoint
    from mimic_core.train.data import DataConfig, PolicyDataset, catalog_hash

    out = Path(out)
    if out.suffix != ".parquet":
        raise TrainError(f"{out}: the predictions file must end in .parquet")
    if not 0 < abs(alpha) <= 5:
        raise TrainError(f"--alpha must be in (0, 5] metres, got {alpha!r}")
    ckpt = resolve_checkpoint(source)
    policy, _anchors, _extra = load_checkpoint(ckpt, map_location=device)
    cfg = policy.config
    data_cfg = DataConfig.for_model(cfg.history, cfg.image_size, cfg.future_steps)
    ds = PolicyDataset(catalog, split, data_cfg, logs=logs, cache_dir=cache_dir)
    if recovery:  # the recovery samples, made once per data and model shape, become the dataset's corrective rows
        seen = [0]

        def tick(n):
            seen[0] += n
            if progress is not None:
                progress("recovery", seen[0], ds.n_regular)

        ds.attach_expansions(ensure_recovery_set(ds, alpha, ds.cache_dir, tick)[0])
    if cached_features and getattr(cfg, "freeze_backbone", False):
        from mimic_core.train.loop import attach_backbone_features

        attach_backbone_features(policy, [ds])
    rows = _Rows(cfg.head_steps)
    dev = torch.device(device)
    done = 0
    with torch.no_grad():
        for batch, meta in _batches((ds[i] for i in range(ds.n_regular)), batch_size):
            rows.add(policy, {k: v.to(dev) for k, v in batch.items()}, meta)
            done += len(meta)
            if progress is not None:
                progress("regular", done, ds.n_regular)
        n_rec = ds.n_corrective
        for batch, meta in _batches((ds[ds.n_regular + j] for j in range(n_rec)), batch_size):
            rows.add(policy, {k: v.to(dev) for k, v in batch.items()}, meta)
    pred, samples = rows.frames()
    meta = {
        "config_hash": cfg.config_hash(),
        "catalog_hash": catalog_hash(catalog),
        "checkpoint": str(ckpt),
        "split": split,
        "split_scheme": ds.split_info.scheme,
        **provenance_metadata(catalog, [ld.path for ld in ds.logs.values()]),
    }
    samples_path = out.with_name("SAMPLES.parquet")
    if samples_path == out:
        raise TrainError(
            f"{out}: the predictions file cannot be named SAMPLES.parquet (SAMPLES.parquet goes beside it)"
        )
    write_samples(samples_path, samples, meta)
    write_predictions(out, pred, meta)
    return PredictResult(out, samples_path, samples.height, n_rec, pred.height, ckpt)


__all__ = [
    "RECOVERY_VERSION",
    "PredictResult",
    "ensure_recovery_set",
    "predict",
    "recovery_items",
    "resolve_checkpoint",
]
