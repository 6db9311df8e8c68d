"""Synthetic policy inputs for tests, golden outputs and benchmarks (no logs needed).

Futures are constant-speed, constant-turn-rate arcs (how a sidewalk robot
mostly moves); images are seeded noise. Everything is a pure function of its
seed.
"""

from __future__ import annotations

import numpy as np
import torch

from .anchors import Anchors, compute_anchors
from .config import ModelConfig

STEP_S = 0.2


def arc_futures(
    n: int,
    steps: int,
    seed: int = 0,
    speed: tuple[float, float] = (0.3, 1.8),
    turn: tuple[float, float] = (-0.6, 0.6),
) -> np.ndarray:
    """``(n, steps, 3)`` float32 (x, y, psi) arcs from the origin heading +x, 5 Hz from 0.2 s;
    speed in m/s and turn rate in rad/s drawn uniformly from the given ranges."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(*speed, size=(n, 1))
    w = rng.uniform(*turn, size=(n, 1))
    t = STEP_S * np.arange(1, steps + 1)[None, :]
    psi = w * t
    safe_w = np.where(np.abs(w) < 1e-6, 1e-6, w)
    x = np.where(np.abs(w) < 1e-6, v * t, v / safe_w * np.sin(psi))
    y = np.where(np.abs(w) < 1e-6, 0.0, v / safe_w * (1.0 - np.cos(psi)))
    return np.stack([x, y, psi], axis=-1).astype(np.float32)


def synthetic_anchors(config: ModelConfig, seed: int = 0, n: int | None = None) -> Anchors:
    """K-means anchors over ``n`` synthetic arcs (default 20 K)."""
    n = n or max(20 * config.anchors_per_horizon, 200)
    fut = arc_futures(n, config.future_steps, seed)
    return compute_anchors(
        fut, np.ones(fut.shape[:2], bool), k=config.anchors_per_horizon, seed=seed, horizons=config.horizons, n_init=2
    )


def synthetic_batch(config: ModelConfig, batch_size: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    """A batch in the train-data format (see ``mimic_core.model.policy``), futures as arcs; the
    last sample's log ends 7 steps before the longest horizon."""
    rng = np.random.default_rng(seed)
    b, th, s = batch_size, config.history, config.image_size
    images = rng.integers(0, 256, size=(b, th, 3, s, s), dtype=np.uint8)
    frame_dt = np.tile(-STEP_S * np.arange(th - 1, -1, -1, dtype=np.float32), (b, 1))
    fut = arc_futures(b, config.future_steps, seed + 1)
    v = rng.uniform(0.3, 1.8, size=(b, th)).astype(np.float32)
    w = rng.uniform(-0.5, 0.5, size=(b, th)).astype(np.float32)
    xs = (frame_dt * v).astype(np.float32)  # past positions behind the robot
    ego = np.stack([v, w, xs, np.zeros_like(xs)], axis=-1).astype(np.float32)
    goal_d = rng.uniform(2, 20, size=b)
    goal_phi = rng.uniform(-1, 1, size=b)
    goal = np.stack([goal_d, np.cos(goal_phi), np.sin(goal_phi)], axis=-1).astype(np.float32)
    camera = np.zeros((b, 16), np.float32)
    camera[:, :4] = [0.418, 0.743, 0.5, 0.5]
    camera[:, 4:6] = [-0.028, 0.003]
    camera[:, 8:11] = [0.3, 0.0, 0.456]
    camera[:, 14] = 1.0
    valid = np.ones((b, config.future_steps), bool)
    if b > 1:
        valid[-1, config.future_steps - 7 :] = False
    return {
        "images": torch.from_numpy(images),
        "frame_dt": torch.from_numpy(frame_dt),
        "ego": torch.from_numpy(ego),
        "goal": torch.from_numpy(goal),
        "camera": torch.from_numpy(camera),
        "future": torch.from_numpy(fut),
        "valid": torch.from_numpy(valid),
        "weight": torch.ones(b, dtype=torch.float32),
    }
