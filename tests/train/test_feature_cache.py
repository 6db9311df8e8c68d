"""Cached backbone outputs: equal to the backbone on the cached frames, reused, recomputed when stale."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from mimic_core.model import MimicPolicy, preset
from mimic_core.model.synthetic import synthetic_anchors
from mimic_core.train.data import DataConfig, PolicyDataset, collate
from mimic_core.train.errors import DataError
from mimic_core.train.feature_cache import backbone_key, ensure_features, open_features
from mimic_core.train.frame_cache import ensure_cache, open_cache


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.fixture(scope="module")
def frozen_policy():
    cfg = preset("tiny").replace(freeze_backbone=True)
    torch.manual_seed(0)
    return MimicPolicy(cfg, synthetic_anchors(cfg))


def test_features_equal_the_backbone_and_are_reused(sim_catalog, frozen_policy, tmp_path):
    log = sim_catalog.parent / "logs" / "log_000.mcap"
    cache, _ = ensure_cache(log, 64, tmp_path)
    side, built = ensure_features(cache.sidecar, frozen_policy)
    assert built and side.name == f"log_000-64-feat-{backbone_key(frozen_policy)}.json"
    f = open_features(side)
    assert f.glob.shape[0] == len(cache) and f.patches.shape[1:] == frozen_policy.backbone_feature_shapes[1]
    rows = np.array([0, 17, len(cache) - 1])
    imgs = torch.from_numpy(np.ascontiguousarray(cache.images[rows].transpose(0, 3, 1, 2)))
    g, p = frozen_policy.backbone_features(imgs)
    np.testing.assert_allclose(f.glob[rows], g.numpy(), atol=1e-5)
    np.testing.assert_allclose(f.patches[rows], p.numpy(), atol=1e-5)
    assert ensure_features(cache.sidecar, frozen_policy) == (side, False)
    # other weights, other key; a rebuilt frame cache makes the features stale
    other = MimicPolicy(frozen_policy.config, frozen_policy.anchors)
    assert backbone_key(other) != backbone_key(frozen_policy)
    cache2, built = ensure_cache(log, 64, tmp_path, frames=[1])
    assert built
    side2, rebuilt = ensure_features(cache2.sidecar, frozen_policy)
    assert rebuilt and side2 == side and open_features(side2).glob.shape[0] == len(open_cache(cache2.sidecar))


def test_dataset_serves_features_for_the_model(sim_catalog, frozen_policy):
    from mimic_core.train.loop import attach_backbone_features

    cfg = DataConfig.for_model(4, 64)
    images = PolicyDataset(sim_catalog, "val", cfg)
    feats = PolicyDataset(sim_catalog, "val", cfg)
    attach_backbone_features(frozen_policy, [feats])
    bi, _ = collate([images[i] for i in range(4)])
    bf, _ = collate([feats[i] for i in range(4)])
    assert "images" not in bf and bf["backbone_global"].shape[:2] == (4, 4)
    frozen_policy.eval()
    with torch.no_grad():
        oi, of = frozen_policy(bi), frozen_policy(bf)
    torch.testing.assert_close(of.last.trajs["L"], oi.last.trajs["L"], atol=1e-5, rtol=1e-5)
    lit = PolicyDataset(sim_catalog, "val", DataConfig.for_model(4, 64, relight=True))
    with pytest.raises(DataError, match="unchanging images"):
        lit.attach_features({})
