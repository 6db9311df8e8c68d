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


@pytest.fixture(scope="module")
def grid_policy(frozen_policy):
    """The frozen tiny policy with a 2 x 2 coarse grid whose weights read it (it starts at zero)."""
    torch.manual_seed(1)
    policy = MimicPolicy(frozen_policy.config.replace(coarse_grid=2), frozen_policy.anchors)
    torch.nn.init.normal_(policy.frame_encoder.coarse_grid_proj[-1].weight, std=0.2)
    return policy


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


@pytest.mark.parametrize("which", ["frozen_policy", "grid_policy"])
def test_dataset_serves_features_for_the_model(sim_catalog, which, request):
    """A model with a coarse grid gets every history frame's patch grid, the others the current frame's."""
    from mimic_core.train.loop import attach_backbone_features

    policy = request.getfixturevalue(which)
    cfg = DataConfig.for_model(4, 64)
    images = PolicyDataset(sim_catalog, "val", cfg)
    feats = PolicyDataset(sim_catalog, "val", cfg)
    attach_backbone_features(policy, [feats])
    bi, _ = collate([images[i] for i in range(4)])
    bf, _ = collate([feats[i] for i in range(4)])
    assert "images" not in bf and bf["backbone_global"].shape[:2] == (4, 4)
    assert bf["backbone_patches"].ndim == (5 if policy.config.coarse_grid else 4)  # (B, [T_h,] Dp, h, w)
    policy.eval()
    with torch.no_grad():
        oi, of = policy(bi), policy(bf)
    torch.testing.assert_close(of.last.trajs["L"], oi.last.trajs["L"], atol=1e-5, rtol=1e-5)
    lit = PolicyDataset(sim_catalog, "val", DataConfig.for_model(4, 64, relight=True))
    with pytest.raises(DataError, match="every style"):
        lit.attach_features({})


def _outputs(policy, items):
    batch, _ = collate(items)
    policy.eval()
    with torch.no_grad():
        return policy(batch).last.trajs["L"]


def test_relit_features_equal_the_backbone_on_the_relit_frames(sim_catalog, frozen_policy):
    """Each style's relit frames have their own features; an item's draw takes its style's rows, so the
    model's outputs equal those on the relit images for the same augmentation seed."""
    from mimic_core.train.loop import attach_backbone_features

    cfg = DataConfig.for_model(4, 64, relight=True, relight_p=1.0, relight_styles=("night", "dusk"))
    images = PolicyDataset(sim_catalog, "val", cfg)
    feats = PolicyDataset(sim_catalog, "val", cfg)
    attach_backbone_features(frozen_policy, [feats])
    by_style = {}
    for seed in range(100):  # augmentation seeds that draw each style twice
        by_style.setdefault(feats._draw_style(seed), []).append(seed)
    seeds = by_style["night"][:2] + by_style["dusk"][:2]
    keys = [(i, seed) for i, seed in enumerate(seeds)]
    torch.testing.assert_close(
        _outputs(frozen_policy, [feats[k] for k in keys]),
        _outputs(frozen_policy, [images[k] for k in keys]),
        atol=1e-5,
        rtol=1e-5,
    )
    # the relit features differ from the recorded frames' (the draw is not ignored)
    plain = _outputs(frozen_policy, [feats[i] for i, _ in keys])
    assert not torch.allclose(plain, _outputs(frozen_policy, [feats[k] for k in keys]), atol=1e-3)
    side = feats._relit_features["night"][0]
    log = feats.logs[feats._log_names[0]]
    assert ensure_features(log.sidecar, frozen_policy, style="night") == (side, False)  # reused, not rebuilt
    assert "night" in side.name and open_features(side).glob.shape[0] == open_features(feats._features[0]).glob.shape[0]


@pytest.mark.parametrize("which", ["frozen_policy", "grid_policy"])
def test_corrective_features_equal_the_backbone_on_the_views(sim_catalog, sim_expansions, which, request):
    """Also for a model with a coarse grid, whose cache keeps every view's patch grid (a cache of its own)."""
    from mimic_core.train.feature_cache import ensure_corrective_features
    from mimic_core.train.loop import attach_backbone_features

    frozen_policy = request.getfixturevalue(which)

    cfg = DataConfig.for_model(4, 64, corrective_ratio=0.5)
    images = PolicyDataset(sim_catalog, "train", cfg, expansions=sim_expansions)
    feats = PolicyDataset(sim_catalog, "train", cfg, expansions=sim_expansions)
    assert feats.n_corrective > 0
    with pytest.raises(DataError, match="corrective samples' features"):
        feats.attach_features({name: None for name in feats.logs})
    attach_backbone_features(frozen_policy, [feats])
    idx = [feats.n_regular + j for j in range(min(3, feats.n_corrective))] + [0]
    got, want = [feats[i] for i in idx], [images[i] for i in idx]
    assert "images" not in got[0] and got[0]["backbone_global"].shape[0] == 4
    for g, w in zip(got, want):  # everything but the images is the same item
        for k in ("ego", "frame_dt", "future", "goal", "valid"):
            np.testing.assert_array_equal(g[k], w[k])
    torch.testing.assert_close(_outputs(frozen_policy, got), _outputs(frozen_policy, want), atol=1e-5, rtol=1e-5)
    side, built = ensure_corrective_features(feats, frozen_policy)
    assert not built and side.parent == feats.cache_dir
    grid = bool(frozen_policy.config.coarse_grid)
    assert open_features(side).patches.ndim == (5 if grid else 4)
    with pytest.raises(DataError, match="corrective features with"):  # a cache of the other kind
        feats.attach_features(
            {n: feats._features[i] for i, n in enumerate(feats.logs)}, corrective=side, history_patches=not grid
        )


def test_a_cache_another_process_is_building_is_left_to_it_or_waited_for(sim_catalog, frozen_policy, tmp_path):
    # flock locks belong to an open file, so a lock held here stands for another process's build
    from mimic_core.train.feature_cache import build_lock

    log = sim_catalog.parent / "logs" / "log_000.mcap"
    cache, _ = ensure_cache(log, 64, tmp_path)
    side = cache.sidecar.with_name(f"{cache.sidecar.stem}-feat-{backbone_key(frozen_policy)}.json")
    with build_lock(side) as held:
        assert held
        assert ensure_features(cache.sidecar, frozen_policy, wait=False) == (side, None)
        assert not side.exists()  # left to the other builder
    assert ensure_features(cache.sidecar, frozen_policy, wait=False) == (side, True)
    assert ensure_features(cache.sidecar, frozen_policy, wait=False) == (side, False)


def test_two_runs_at_once_build_each_relit_cache_once(sim_catalog, frozen_policy, tmp_path, monkeypatch):
    """Two trainings that relight the same logs (an experiment's rows trained two at a time) split the
    relit caches between them: each is computed once, and both runs get every style's."""
    import threading
    import time

    from mimic_core.train import feature_cache
    from mimic_core.train.loop import attach_backbone_features

    built: list[str] = []
    build = feature_cache._build

    def slow_build(side, *args, **kwargs):
        built.append(side.name)
        time.sleep(0.3)  # long enough for the other run to reach the same caches
        return build(side, *args, **kwargs)

    monkeypatch.setattr(feature_cache, "_build", slow_build)
    styles = ("night", "dusk", "rain")
    cfg = DataConfig.for_model(4, 64, relight=True, relight_styles=styles)
    runs = [PolicyDataset(sim_catalog, "val", cfg, cache_dir=tmp_path) for _ in range(2)]
    policies = [frozen_policy, MimicPolicy(frozen_policy.config, frozen_policy.anchors)]
    policies[1].load_state_dict(frozen_policy.state_dict())  # the same backbone weights: one key
    errors = []

    def train_like(policy, ds):
        try:
            attach_backbone_features(policy, [ds])
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=train_like, args=pair) for pair in zip(policies, runs, strict=True)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    logs = len(runs[0].logs)
    relit = [n for n in built if any(f"-{st}-" in n for st in styles)]
    assert sorted(relit) == sorted(set(relit)) and len(relit) == logs * len(styles)  # each once, all built
    for ds in runs:
        assert set(ds._relit_features) == set(styles)
        assert all(len(by_log) == logs for by_log in ds._relit_features.values())
