"""A trained policy against the constant-velocity prediction on the same validation samples.

minADE_1s (and minFDE_1s) over the policy's final modes (top 6 after NMS)
and over the single constant-velocity mode (x = v t along the current
heading, y = 0, psi = w t, from the current frame's odometry v and w), on the
catalog's validation split (the effective split: time blocks on small
catalogs), plus L2 at 1 s of the policy's best-scoring mode. Also the run's
validation curve from its metrics.csv. One JSON object per line.

    python benchmarks/bench_policy_vs_cv.py RUN_DIR CATALOG [--split val] [--logs DIR] [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import time
import warnings
from pathlib import Path

import numpy as np


def emit(**d) -> None:
    print(json.dumps(d), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="run directory (its newest checkpoint) or a checkpoint")
    ap.add_argument("catalog", type=Path)
    ap.add_argument("--split", default="val")
    ap.add_argument("--logs", type=Path, action="append", help="where the catalog's logs are (default: its folder)")
    ap.add_argument("--cache-dir", type=Path, help="frame cache folder (default: cache/ beside the catalog)")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()

    import torch

    from mimic_core.model import load_checkpoint
    from mimic_core.train.data import DataConfig, PolicyDataset, collate
    from mimic_core.train.metrics import constant_velocity, min_ade, steps_for
    from mimic_core.train.predict import resolve_checkpoint

    warnings.simplefilter("ignore")
    torch.set_num_threads(args.threads)
    ckpt = resolve_checkpoint(args.run)
    policy, _anchors, extra = load_checkpoint(ckpt)
    cfg = policy.config
    ds = PolicyDataset(
        args.catalog,
        args.split,
        DataConfig.for_model(cfg.history, cfg.image_size, cfg.future_steps),
        logs=args.logs,
        cache_dir=args.cache_dir,
    )
    t = time.perf_counter()
    modes = []
    with torch.no_grad():
        for a in range(0, len(ds), args.batch_size):
            batch, _ = collate([ds[i] for i in range(a, min(a + args.batch_size, len(ds)))])
            m, _scores, _ = policy.final_modes(policy(batch, mask_tokens=False))
            modes.append(m.numpy())
    modes = np.concatenate(modes)
    gt, valid = ds.future, ds.valid
    cv = constant_velocity(ds.ego[:, -1], cfg.future_steps)
    s1 = steps_for(1.0)

    def fde(pred):
        d = np.linalg.norm(pred[:, :, s1 - 1, :2] - gt[:, None, s1 - 1, :2], axis=-1).min(1)
        return float(np.mean(d[valid[:, s1 - 1]]))

    ade_model, ade_cv = min_ade(modes, gt, valid), min_ade(cv, gt, valid)
    l2_best = np.linalg.norm(modes[:, 0, s1 - 1, :2] - gt[:, s1 - 1, :2], axis=-1)[valid[:, s1 - 1]]
    emit(
        figure="policy.setup",
        checkpoint=str(ckpt),
        step=extra.get("step"),
        split=args.split,
        samples=len(ds),
        split_scheme=ds.split_info.scheme,
        modes=int(modes.shape[1]),
        eval_s=round(time.perf_counter() - t, 1),
    )
    emit(
        figure="policy.minade_1s",
        value=round(float(np.nanmean(ade_model)), 4),
        unit="m",
        what=f"policy, min over {modes.shape[1]} final modes",
    )
    emit(
        figure="policy.minade_1s.reference",
        value=round(float(np.nanmean(ade_cv)), 4),
        unit="m",
        what="constant velocity (x = v t, psi = w t) on the same samples",
    )
    emit(figure="policy.minfde_1s", value=round(fde(modes), 4), unit="m")
    emit(figure="policy.minfde_1s.reference", value=round(fde(cv), 4), unit="m", what="constant velocity")
    emit(
        figure="policy.l2_1s_top1",
        value=round(float(l2_best.mean()), 4),
        unit="m",
        what="the first final mode (best after NMS)",
    )
    emit(figure="policy.minade_1s.ratio_to_cv", value=round(float(np.nanmean(ade_model) / np.nanmean(ade_cv)), 3))
    behaviours = np.array([m["behavior"] for m in ds.meta])
    for b in sorted(set(behaviours)):
        k = behaviours == b
        emit(
            figure="policy.minade_1s.by_behavior",
            behavior=str(b),
            samples=int(k.sum()),
            policy=round(float(np.nanmean(ade_model[k])), 4),
            cv=round(float(np.nanmean(ade_cv[k])), 4),
        )
    metrics = Path(args.run) / "metrics.csv"
    if metrics.is_file():
        with open(metrics) as f:
            curve = [
                (int(r["step"]), float(r["val_loss"]), float(r["val_minade_1s"]))
                for r in csv.DictReader(f)
                if r["val_loss"]
            ]
        emit(
            figure="policy.validation_curve",
            steps=[c[0] for c in curve],
            val_loss=[round(c[1], 4) for c in curve],
            val_minade_1s=[round(c[2], 4) for c in curve],
        )


if __name__ == "__main__":
    main()
