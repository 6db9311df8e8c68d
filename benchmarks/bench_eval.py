"""Evaluation benchmark: open-loop metrics of 100k samples x 6 modes, vectorised against a plain-Python loop.

Synthetic data: ground truths on random arcs (some with the ground truth
invalid from a random step on), six modes each (the truth plus noise of
varying size, scores on a coarse grid so that ties occur), five behaviour
classes, two subsets. Figures:

- ``eval.metrics``: :func:`mimic_core.eval.metrics.evaluate`'s work (all
  per-sample errors and the regular/recovery/all summaries, mAP included) on
  the dense arrays; reference: :mod:`mimic_core.eval.reference`, a plain-Python
  loop over the same data (as Python lists, converted before timing), run on
  ``--reference-samples`` samples and extrapolated linearly to all of them.
- ``eval.read_and_metrics``: what ``mimic eval`` does: reading and checking
  both parquet files (written once by the contract's writers, not timed) and
  the metrics.

The vectorised and the reference numbers of the reference's samples are
asserted equal (to 1e-9) before anything is printed, and the numbers read
back from the files equal those of the arrays.

Usage: python benchmarks/bench_eval.py [--samples 100000] [--modes 6] [--reference-samples 10000]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
from _common import figure, timer

CLASSES = np.array(["straight", "turn_left", "turn_right", "stopped", "reversing"], dtype=object)


def synthetic(n: int, k: int, seed: int = 0):
    """Dense inputs: gt (n, 40, 3), valid (n, 40), traj (n, k, 40, 3) float32, score (n, k), behavior, subset."""
    rng = np.random.default_rng(seed)
    t = 0.2 * np.arange(1, 41)
    v = rng.uniform(0.0, 2.0, n)[:, None]
    w = rng.normal(0.0, 0.3, n)[:, None]
    theta = w * t
    gt = np.stack(
        [v * t * np.sinc(theta / np.pi), 0.5 * v * w * t * t * np.sinc(theta / (2 * np.pi)) ** 2, theta], axis=-1
    ).astype(np.float32)
    valid = np.ones((n, 40), bool)
    cut = rng.random(n) < 0.1  # a tenth of the samples lose their ground truth from a random step on
    first_bad = rng.integers(0, 40, n)
    valid[cut] = np.arange(40)[None, :] < first_bad[cut, None]
    gt[~valid] = np.nan
    sigma = rng.uniform(0.05, 2.0, (n, k, 1, 1)).astype(np.float32)
    traj = np.nan_to_num(gt)[:, None] + sigma * rng.standard_normal((n, k, 40, 3)).astype(np.float32)
    score = (rng.integers(0, 64, (n, k)) / 64).astype(np.float32)
    behavior = CLASSES[rng.integers(0, len(CLASSES), n)]
    subset = np.where(rng.random(n) < 0.5, "regular", "recovery").astype(object)
    return gt, valid, traj, score, behavior, subset


def vectorised(traj, score, gt, valid, behavior, subset) -> dict:
    from mimic_core.eval.contract import HeadModes
    from mimic_core.eval.metrics import sample_errors, summarize

    n, k = score.shape
    modes = HeadModes(
        "final",
        traj,
        score,
        np.ones((n, k), bool),
        np.tile(np.arange(k, dtype=np.int32), (n, 1)),
        np.full((n, k), -1, np.int32),
    )
    e = sample_errors(modes, gt, valid)
    out = {name: summarize(e, behavior, subset == name) for name in ("regular", "recovery")}
    out["all"] = summarize(e, behavior)
    return out


def as_lists(traj, score, gt, valid, behavior):
    return [
        {
            "modes": [(float(score[i, j]), traj[i, j].tolist()) for j in range(score.shape[1])],
            "gt": gt[i].tolist(),
            "valid": valid[i].tolist(),
            "behavior": str(behavior[i]),
        }
        for i in range(len(gt))
    ]


def loop(samples: list[dict], subset) -> dict:
    from mimic_core.eval import reference

    out = {
        name: reference.evaluate([s for s, sub in zip(samples, subset) if sub == name])
        for name in ("regular", "recovery")
    }
    out["all"] = reference.evaluate(samples)
    return out


def _same(a: dict, b: dict) -> bool:
    for subset in a:
        if set(a[subset]) != set(b[subset]):
            return False
        for k, x in a[subset].items():
            y = b[subset][k]
            if not (math.isnan(x) and math.isnan(y)) and abs(x - y) > 1e-9 * max(1.0, abs(y)):
                return False
    return True


def write_files(tmp: Path, traj, score, gt, valid, behavior, subset) -> tuple[Path, Path]:
    from mimic_core.eval.contract import prediction_rows, write_predictions, write_samples

    n = len(gt)
    ids = np.array([f"s{i:06d}" for i in range(n)], dtype=object)
    logs = np.array([f"log_{i // 1000:03d}.mcap" for i in range(n)], dtype=object)
    t_ns = (np.arange(n) % 1000) * 200_000_000
    samples = write_samples(
        tmp / "SAMPLES.parquet",
        {
            "sample_id": ids,
            "log": logs,
            "t_ns": t_ns,
            "frame": (np.arange(n) % 1000) * 4,
            "split": ["test"] * n,
            "subset": subset,
            "behavior": behavior,
            "gt": gt,
            "valid": valid,
        },
        {"catalog_hash": "bench"},
    )
    preds = write_predictions(
        tmp / "PREDICTIONS.parquet",
        prediction_rows("final", ids, logs, t_ns, traj, score),
        {"config_hash": "bench", "catalog_hash": "bench"},
    )
    return preds, samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--modes", type=int, default=6)
    ap.add_argument("--reference-samples", type=int, default=10_000)
    args = ap.parse_args()
    from mimic_core.eval.contract import read_eval_inputs
    from mimic_core.eval.metrics import evaluate

    n, m = args.samples, min(args.reference_samples, args.samples)
    gt, valid, traj, score, behavior, subset = synthetic(n, args.modes)

    # the same numbers on the reference's samples, before any timing is reported
    part = slice(0, m)
    want = loop(as_lists(traj[part], score[part], gt[part], valid[part], behavior[part]), subset[part])
    got = vectorised(traj[part], score[part], gt[part], valid[part], behavior[part], subset[part])
    assert _same(got, want), (got, want)

    t0 = timer()
    full = vectorised(traj, score, gt, valid, behavior, subset)
    vec_s = timer() - t0

    lists = as_lists(traj[part], score[part], gt[part], valid[part], behavior[part])
    t0 = timer()
    loop(lists, subset[part])
    ref_s = (timer() - t0) * n / m
    del lists

    size = f"{n} samples x {args.modes} modes"
    figure("eval.metrics", vec_s, "s", what=f"vectorised numpy, {size}; goal < 5 s", goal_met=vec_s < 5.0)
    figure(
        "eval.metrics.reference",
        ref_s,
        "s",
        what=f"plain-Python loop (mimic_core.eval.reference) over {m} of the samples, extrapolated linearly "
        f"to {n}; inputs as Python lists, converted before timing",
    )
    figure("eval.metrics.speedup", ref_s / vec_s, "x", what="reference time / vectorised time")

    with tempfile.TemporaryDirectory(prefix="bench_eval_") as tmp:
        preds_path, samples_path = write_files(Path(tmp), traj, score, gt, valid, behavior, subset)
        del traj
        t0 = timer()
        s, p = read_eval_inputs(preds_path, samples_path, heads=["final"], max_modes=6)
        read_s = timer() - t0
        res = evaluate(s, p)
        total_s = timer() - t0
        mb = preds_path.stat().st_size / 1e6
    assert _same({k: v["final"] for k, v in res.items()}, full)  # the files carry the arrays exactly
    figure(
        "eval.read_and_metrics",
        total_s,
        "s",
        what=f"mimic eval's work: read + check PREDICTIONS ({mb:.0f} MB) and SAMPLES, then the metrics; {size}; "
        f"goal < 5 s",
        read_s=round(read_s, 3),
        goal_met=total_s < 5.0,
    )


if __name__ == "__main__":
    main()
