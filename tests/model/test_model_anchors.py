"""Anchors: K-means recovers a known clustering; safetensors round trip; validity filter."""

import numpy as np
import pytest
import torch

from mimic_core.errors import ShapeError
from mimic_core.model import AnchorError, Anchors, compute_anchors
from mimic_core.model.synthetic import arc_futures


def straight(n, steps, speed, turn, rng):
    t = 0.2 * np.arange(1, steps + 1)
    psi = turn * t
    x = speed * np.cos(psi / 2) * t  # near enough an arc for clustering
    y = speed * np.sin(psi / 2) * t
    base = np.stack([x, y, psi], -1)
    return (base[None] + rng.normal(0, 0.02, size=(n, steps, 3))).astype(np.float32)


def test_anchors_recover_known_clusters():
    rng = np.random.default_rng(0)
    centres = [(1.0, 0.0), (1.0, 0.2), (1.0, -0.2), (0.3, 0.0)]  # (speed, turn)
    fut = np.concatenate([straight(50, 40, s, w, rng) for s, w in centres])
    anchors = compute_anchors(fut, np.ones(fut.shape[:2], bool), k=4, seed=0)
    assert anchors.k == 4 and anchors.horizons == (5, 10, 20, 40)
    assert anchors["L"].shape == (4, 40, 3) and anchors["I"].shape == (4, 5, 3)
    for name, steps in zip("ISML", (5, 10, 20, 40)):
        t = 0.2 * steps
        truth = np.array([[s * np.cos(w * t / 2) * t, s * np.sin(w * t / 2) * t] for s, w in centres])
        got = anchors[name].numpy()
        # every true centre has an anchor within a few cm at its endpoint, and each cluster has 50 members
        d = np.linalg.norm(got[:, None, -1, :2] - truth[None], axis=-1)
        assert sorted(d.argmin(axis=0).tolist()) == [0, 1, 2, 3]
        assert d.min(axis=0).max() < 0.1
        assert anchors.counts[name].tolist() == [50, 50, 50, 50]
    # sorted left to right: the left turn (largest bearing) first
    assert anchors["L"][0, -1, 1] > 0.5 and anchors["L"][-1, -1, 1] < -0.5


def test_only_valid_futures_count_per_horizon():
    rng = np.random.default_rng(1)
    fut = np.concatenate([straight(30, 40, 1.0, 0.0, rng), straight(30, 40, 1.0, 0.8, rng)])
    valid = np.ones(fut.shape[:2], bool)
    valid[30:, 12:] = False  # the turning futures end after 12 steps
    fut[30:, 12:] = np.nan  # and carry garbage there
    with pytest.raises(AnchorError, match="only 30 futures are valid over 20 steps"):
        compute_anchors(fut, valid, k=31, seed=0, n_init=2)
    anchors = compute_anchors(np.nan_to_num(fut), valid, k=2, seed=0, n_init=2)
    assert anchors.counts["S"].sum() == 60 and anchors.counts["M"].sum() == 30
    # horizon M saw only straight futures: both anchors go straight
    assert np.abs(anchors["M"][:, -1, 1].numpy()).max() < 0.2


def test_deterministic_and_round_trip(tmp_path):
    fut = arc_futures(300, 40, seed=3)
    valid = np.ones(fut.shape[:2], bool)
    a = compute_anchors(fut, valid, k=8, seed=0, n_init=2)
    b = compute_anchors(fut, valid, k=8, seed=0, n_init=2)
    for name in a:
        assert torch.equal(a[name], b[name])
    a.save(tmp_path / "anchors.safetensors")
    c = Anchors.load(tmp_path / "anchors.safetensors")
    assert c.k == 8 and c.horizons == a.horizons
    for name in a:
        assert torch.equal(a[name], c[name]) and torch.equal(a.counts[name], c.counts[name])


def test_bad_inputs(tmp_path):
    with pytest.raises(ShapeError):
        compute_anchors(np.zeros((10, 40, 2), np.float32), np.ones((10, 40), bool), k=2)
    with pytest.raises(ShapeError, match="fewer than the longest horizon"):
        compute_anchors(np.zeros((10, 20, 3), np.float32), np.ones((10, 20), bool), k=2)
    (tmp_path / "bad.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(AnchorError, match="bad.safetensors"):
        Anchors.load(tmp_path / "bad.safetensors")
    with pytest.raises(AnchorError, match="no such anchors file"):
        Anchors.load(tmp_path / "none.safetensors")
