"""Shared by the eval and baseline CLI tests: a tiny hand-made PREDICTIONS/SAMPLES pair and a runner."""

from __future__ import annotations

import numpy as np

from mimic_core.eval.contract import write_predictions, write_samples
from mimic_viz.cli import main

STEPS = np.arange(1, 41, dtype=np.float64)


def _path(dy: float, steps: int = 40) -> list[list[float]]:
    """Straight ahead at 5 m/s, shifted sideways by dy: its error to the ground truth is |dy| everywhere."""
    return [[float(k), dy, 0.0] for k in STEPS[:steps]]


def make_files(tmp_path):
    """Two samples (regular, recovery), two final modes each and a QF mode; v, w for the baselines."""
    gt = np.stack([np.stack([STEPS, np.zeros(40), np.zeros(40)], -1)] * 2)
    samples = write_samples(
        tmp_path / "SAMPLES.parquet",
        {
            "sample_id": ["a", "b"],
            "log": ["x.mcap"] * 2,
            "t_ns": [0, 10**9],
            "frame": [0, 20],
            "split": ["test"] * 2,
            "subset": ["regular", "recovery"],
            "behavior": ["straight", "straight"],
            "gt": gt,
            "valid": np.ones((2, 40), bool),
            "v": [5.0, 5.0],
            "w": [0.0, 0.0],
            "goal_d": [100.0, 100.0],
            "goal_cos": [1.0, 1.0],
            "goal_sin": [0.0, 0.0],
        },
        {"catalog_hash": "c1"},
    )
    rows = []
    for sid, t, modes in (("a", 0, [(0.9, 0.2), (0.1, 3.0)]), ("b", 10**9, [(0.8, 2.0), (0.7, 0.5)])):
        for m, (score, dy) in enumerate(modes):
            rows.append(
                {
                    "sample_id": sid,
                    "log": "x.mcap",
                    "t_ns": t,
                    "head": "final",
                    "mode": m,
                    "anchor": -1,
                    "score": score,
                    "traj": _path(dy),
                }
            )
        rows.append(
            {
                "sample_id": sid,
                "log": "x.mcap",
                "t_ns": t,
                "head": "QF",
                "mode": 0,
                "anchor": -1,
                "score": 1.0,
                "traj": _path(0.4, 10),
            }
        )
    preds = write_predictions(tmp_path / "PREDICTIONS.parquet", rows, {"config_hash": "m1", "catalog_hash": "c1"})
    return preds, samples


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _one_error_line(err: str, path) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), err
    assert "Traceback" not in err
    return lines[0]
