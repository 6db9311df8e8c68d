"""Constant velocity and goal line: exact on analytic trajectories, end to end through the contract."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_core.eval.baselines import (
    baseline_config_hash,
    baseline_trajectories,
    constant_velocity,
    goal_line,
    write_baseline,
)
from mimic_core.eval.contract import ContractError, read_eval_inputs, read_metadata, read_samples, write_samples
from mimic_core.eval.metrics import evaluate

T = 0.2 * np.arange(1, 41)


def _arc(v: float, w: float) -> np.ndarray:
    """A constant-turn path by circle geometry (centre (0, v / w) in the ego frame), (40, 3)."""
    r = v / w
    theta = w * T
    return np.stack([r * np.sin(theta), r - r * np.cos(theta), theta], axis=-1)


def _line(speed: float, bearing: float, stop_at: float = np.inf) -> np.ndarray:
    s = np.minimum(speed * T, stop_at)
    return np.stack([s * np.cos(bearing), s * np.sin(bearing), np.full(40, bearing)], axis=-1)


def test_constant_velocity_straight_and_arcs():
    np.testing.assert_allclose(constant_velocity(np.array([1.3]), np.array([0.0]))[0], _line(1.3, 0.0), atol=1e-12)
    for v, w in ((1.2, 0.4), (0.8, -0.9), (-0.5, 0.3), (2.0, 1e-3)):
        np.testing.assert_allclose(constant_velocity(np.array([v]), np.array([w]))[0], _arc(v, w), atol=1e-9)
    # continuous through w -> 0: a tiny yaw rate is the straight line up to O(w)
    tiny = constant_velocity(np.array([1.0]), np.array([1e-12]))[0]
    np.testing.assert_allclose(tiny, _line(1.0, 0.0), atol=1e-9)


def test_goal_line_at_the_recorded_speed_stops_at_the_goal():
    got = goal_line(
        np.array([1.3, -1.0, 1.0]),
        np.array([50.0, 50.0, 2.0]),
        np.array([np.cos(0.5), 1.0, 0.0]),
        np.array([np.sin(0.5), 0.0, 1.0]),
    )
    np.testing.assert_allclose(got[0], _line(1.3, 0.5), atol=1e-12)
    np.testing.assert_allclose(got[1], _line(1.0, 0.0), atol=1e-12)  # reversing: speed is |v|
    np.testing.assert_allclose(got[2], _line(1.0, np.pi / 2, stop_at=2.0), atol=1e-12)
    assert got.shape == (3, 40, 3)


def _write_samples(path, gts, extra):
    n = len(gts)
    return write_samples(
        path,
        {
            "sample_id": [f"s{i}" for i in range(n)],
            "log": ["analytic.mcap"] * n,
            "t_ns": np.arange(n) * 10**8,
            "frame": np.arange(n),
            "split": ["test"] * n,
            "subset": ["regular"] * n,
            "behavior": ["straight"] * n,
            "gt": np.stack(gts),
            "valid": np.ones((n, 40), bool),
            **extra,
        },
        {"catalog_hash": "analytic"},
    )


@pytest.mark.parametrize("kind", ["cv", "goal-line"])
def test_baselines_score_zero_on_their_own_analytic_paths(tmp_path, kind):
    if kind == "cv":
        gts = [_line(1.3, 0.0), _arc(1.1, 0.35), _arc(0.9, -0.6)]
        extra = {"v": [1.3, 1.1, 0.9], "w": [0.0, 0.35, -0.6]}
    else:
        gts = [_line(1.3, 0.0), _line(0.7, -0.4)]
        extra = {
            "v": [1.3, 0.7],
            "goal_d": [30.0, 12.0],
            "goal_cos": [1.0, np.cos(-0.4)],
            "goal_sin": [0.0, np.sin(-0.4)],
        }
    samples = _write_samples(tmp_path / "S.parquet", gts, extra)
    out = write_baseline(kind, samples, tmp_path / "P.parquet")
    meta = read_metadata(out)
    assert meta["catalog_hash"] == "analytic" and meta["config_hash"] == baseline_config_hash(kind)
    s, p = read_eval_inputs(out, samples)
    fin = p.heads["final"]
    assert fin.traj.shape == (len(gts), 1, 40, 3) and (fin.score == 1).all() and (fin.anchor == -1).all()
    got = evaluate(s, p)["all"]["final"]
    for name in ("minADE_1s", "minFDE_1s", "L2_1s", "L2_2s", "L2_4s", "L2_8s"):
        assert got[name] == pytest.approx(0.0, abs=1e-5), name  # float32 storage
    assert got["mAP"] == 1.0


def test_cv_is_not_zero_off_its_path(tmp_path):
    samples = _write_samples(tmp_path / "S.parquet", [_arc(1.0, 0.5)], {"v": [1.0], "w": [0.0]})
    s, p = read_eval_inputs(write_baseline("cv", samples, tmp_path / "P.parquet"), samples)
    assert evaluate(s, p)["all"]["final"]["L2_8s"] > 1.0


def test_baseline_needs_its_columns(tmp_path):
    samples = _write_samples(tmp_path / "S.parquet", [_line(1.0, 0.0)] * 2, {"v": [1.0, 1.0], "w": [0.0, None]})
    with pytest.raises(ContractError, match="needs the optional SAMPLES column.s. goal_d, goal_cos, goal_sin"):
        baseline_trajectories("goal-line", read_samples(samples))
    with pytest.raises(ContractError, match=r"row 1 \(sample_id 's1'\): w is nan"):
        baseline_trajectories("cv", read_samples(samples))
    with pytest.raises(ContractError, match="unknown baseline"):
        baseline_trajectories("nope", read_samples(samples))
