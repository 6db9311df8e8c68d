"""Small PREDICTIONS/SAMPLES pairs for the eval tests, written through the contract's writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mimic_core.eval.contract import GT_STEPS, HEAD_STEPS, write_predictions, write_samples

#: the ground truth of every hand-made sample: straight ahead at 5 m/s (1 m per 0.2 s step)
GT = np.stack(
    [np.arange(1, GT_STEPS + 1, dtype=np.float32), np.zeros(GT_STEPS, np.float32), np.zeros(GT_STEPS, np.float32)],
    axis=-1,
)


def offset_traj(dy, steps: int = GT_STEPS) -> np.ndarray:
    """GT shifted sideways by ``dy`` (a number, or an array over steps): its error is |dy| at every step."""
    t = GT[:steps].copy()
    dy = np.asarray(dy, np.float32)
    t[:, 1] = dy[:steps] if dy.ndim else dy
    return t


def write_pair(tmp: Path, specs: list[dict], name: str = "") -> tuple[Path, Path]:
    """Write SAMPLES/PREDICTIONS from specs; return (predictions, samples) paths.

    A spec: ``id``, ``behavior``, ``subset``, ``valid`` (steps with valid gt,
    from the start; default 40), ``modes``: list of (score, dy) for the final
    head, and optionally ``heads``: {head: [(score, dy), ...]}.
    """
    n = len(specs)
    valid = np.zeros((n, GT_STEPS), bool)
    gt = np.repeat(GT[None], n, axis=0)
    for i, s in enumerate(specs):
        valid[i, : s.get("valid", GT_STEPS)] = True
        gt[i, ~valid[i]] = np.nan
    samples = write_samples(
        tmp / f"SAMPLES{name}.parquet",
        {
            "sample_id": [s["id"] for s in specs],
            "log": ["hand.mcap"] * n,
            "t_ns": [i * 200_000_000 for i in range(n)],
            "frame": [4 * i for i in range(n)],
            "split": ["test"] * n,
            "subset": [s.get("subset", "regular") for s in specs],
            "behavior": [s["behavior"] for s in specs],
            "gt": gt,
            "valid": valid,
        },
        {"catalog_hash": "hand"},
    )
    rows = []
    for i, s in enumerate(specs):
        heads = {"final": s["modes"], **s.get("heads", {})}
        for head, modes in heads.items():
            for m, (score, dy) in enumerate(modes):
                rows.append(
                    {
                        "sample_id": s["id"],
                        "log": "hand.mcap",
                        "t_ns": i * 200_000_000,
                        "head": head,
                        "mode": m,
                        "anchor": -1 if head in ("QF", "final") else m,
                        "score": score,
                        "traj": offset_traj(dy, HEAD_STEPS[head]),
                    }
                )
    preds = write_predictions(tmp / f"PREDICTIONS{name}.parquet", rows, {"config_hash": "hand", "catalog_hash": "hand"})
    return preds, samples
