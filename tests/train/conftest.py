"""Fixtures of the training tests: two 60 s simulated logs (64x36), their catalog, a few expanded samples."""

from __future__ import annotations

import warnings

import pytest


@pytest.fixture(scope="session")
def sim_catalog(two_log_catalog):
    """catalog.parquet over logs/log_000.mcap and logs/log_001.mcap (the main job's two-log case)."""
    return two_log_catalog


@pytest.fixture(scope="session")
def sim_expansions(sim_catalog):
    """A few corrective samples (lateral +-0.3 m, 48x48 views) of the catalog, in expanded/."""
    from mimic_core.expansion.dataset import ExpandConfig, expand
    from mimic_core.expansion.synth import SynthConfig

    out = sim_catalog.parent / "expanded"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = expand(
            sim_catalog,
            out,
            ExpandConfig(alphas=(0.3, -0.3), every=5, synth=SynthConfig(size=(48, 48), fuse=())),
            limit=12,
        )
    assert res.ok > 0, res.reasons
    return out
