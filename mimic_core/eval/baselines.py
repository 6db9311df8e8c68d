"""Analytic baselines: constant velocity and a straight line to the goal, through the PREDICTIONS contract.

Both predict one trajectory per sample, (N, 40, 3) [x, y, psi] at 5 Hz from
0.2 s in the ego frame at t_ns, from the optional SAMPLES columns (``v``,
``w``; ``goal_d``, ``goal_cos``, ``goal_sin``). As PREDICTIONS they are the
``final`` head with one mode of score 1.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.eval.contract import (
    GT_STEPS,
    STEP_S,
    ContractError,
    Samples,
    copied_provenance,
    prediction_rows,
    read_samples,
    write_predictions,
)

#: baseline name -> the optional SAMPLES columns it needs
BASELINE_INPUTS = {"cv": ("v", "w"), "goal-line": ("v", "goal_d", "goal_cos", "goal_sin")}
BASELINES = tuple(BASELINE_INPUTS)


def _times(steps: int, dt: float) -> np.ndarray:
    return dt * np.arange(1, steps + 1, dtype=np.float64)


def constant_velocity(v: np.ndarray, w: np.ndarray, steps: int = GT_STEPS, dt: float = STEP_S) -> np.ndarray:
    """The unicycle arc at constant speed and yaw rate from the current pose.

    ``v``: (N,) signed forward speed, m/s; ``w``: (N,) yaw rate, rad/s.
    Returns (N, steps, 3): x = v sin(w t) / w, y = v (1 - cos(w t)) / w,
    psi = w t at t = dt, 2 dt, ...; written through sinc so that w -> 0 is the
    straight line x = v t, y = 0 without a special case.
    """
    v = np.asarray(v, np.float64)[:, None]
    w = np.asarray(w, np.float64)[:, None]
    t = _times(steps, dt)[None, :]
    wt = w * t
    x = v * t * np.sinc(wt / np.pi)  # np.sinc(u) = sin(pi u) / (pi u)
    y = 0.5 * v * w * t * t * np.sinc(wt / (2 * np.pi)) ** 2  # (1 - cos a) / w = 2 sin^2(a / 2) / w
    return np.stack([x, y, wt], axis=-1)


def goal_line(
    v: np.ndarray,
    goal_d: np.ndarray,
    goal_cos: np.ndarray,
    goal_sin: np.ndarray,
    steps: int = GT_STEPS,
    dt: float = STEP_S,
) -> np.ndarray:
    """A straight line towards the goal at the recorded speed, stopping at the goal.

    ``v``: (N,) m/s (its magnitude is the speed); ``goal_d``: (N,) m;
    ``goal_cos``, ``goal_sin``: (N,) the goal's bearing phi in the ego frame.
    Returns (N, steps, 3): s = min(|v| t, goal_d) along phi, psi = phi.
    """
    v = np.abs(np.asarray(v, np.float64))[:, None]
    d = np.maximum(np.asarray(goal_d, np.float64), 0.0)[:, None]
    phi = np.arctan2(np.asarray(goal_sin, np.float64), np.asarray(goal_cos, np.float64))[:, None]
    s = np.minimum(v * _times(steps, dt)[None, :], d)
    return np.stack([s * np.cos(phi), s * np.sin(phi), np.broadcast_to(phi, s.shape)], axis=-1)


def baseline_trajectories(kind: str, samples: Samples) -> np.ndarray:
    """(N, 40, 3) float64 trajectories of baseline ``kind`` (``cv`` or ``goal-line``) for every sample."""
    if kind not in BASELINE_INPUTS:
        raise ContractError("<baseline>", f"unknown baseline {kind!r} (expected {', '.join(BASELINES)})")
    where = ", ".join(samples.paths) or "<samples>"
    need = BASELINE_INPUTS[kind]
    missing = [c for c in need if c not in samples.table.columns]
    if missing:
        raise ContractError(
            where,
            f"baseline {kind} needs the optional SAMPLES column(s) {', '.join(missing)} (written by mimic predict)",
        )
    cols = {c: samples.column(c).astype(np.float64) for c in need}
    bad = np.zeros(len(samples), bool)
    for c in need:
        bad |= ~np.isfinite(cols[c])
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        c = next(c for c in need if not np.isfinite(cols[c][row]))
        raise ContractError(
            where,
            f"row {row} (sample_id {samples.table['sample_id'][row]!r}): {c} is "
            f"{cols[c][row]} (baseline {kind} needs a finite value)",
        )
    if kind == "cv":
        return constant_velocity(cols["v"], cols["w"])
    return goal_line(cols["v"], cols["goal_d"], cols["goal_cos"], cols["goal_sin"])


def baseline_predictions(kind: str, samples: Samples) -> pl.DataFrame:
    """PREDICTIONS rows of baseline ``kind``: head ``final``, one mode (0), anchor -1, score 1."""
    traj = baseline_trajectories(kind, samples)
    n = len(samples)
    t = samples.table
    return prediction_rows(
        "final",
        t["sample_id"].to_numpy(),
        t["log"].to_numpy(),
        t["t_ns"].to_numpy(),
        traj[:, None],
        np.ones((n, 1), np.float32),
    )


def baseline_config_hash(kind: str) -> str:
    """The ``config_hash`` of a baseline's predictions (its name and definition version)."""
    return hashlib.sha256(json.dumps({"baseline": kind, "version": 1}, sort_keys=True).encode()).hexdigest()[:16]


def write_baseline(kind: str, samples_path: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Read SAMPLES, predict with baseline ``kind``, write PREDICTIONS atomically; return ``out``.

    The catalog hash is copied from the SAMPLES file (``unknown`` if it has none).
    """
    samples = read_samples(samples_path)
    meta = {
        "config_hash": baseline_config_hash(kind),
        "catalog_hash": samples.metadata[0].get("catalog_hash") or "unknown",
        "baseline": kind,
        **copied_provenance(samples.metadata),
    }
    return write_predictions(out, baseline_predictions(kind, samples), meta)
