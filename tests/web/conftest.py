"""Fixtures of the web UI's tests: a served folder of simulated logs, its catalog, policy files, a checkpoint.

``web_root`` holds ``drive/log_000.mcap`` (16 s at 64x36, quirks off, a
straight enough drive that the expansion perturbs windows from 3.6 s on) and
``short/log_001.mcap`` (4 s), for the log picker. The catalog and the policy's
files live beside the root, not in it.
"""

from __future__ import annotations

import warnings

import pytest
from webhelpers import SPIKE, quiet_sim, viz_helpers


@pytest.fixture(scope="session")
def web_dir(tmp_path_factory):
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_log

    d = tmp_path_factory.mktemp("web")
    root = d / "root"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(root / "drive" / "log_000.mcap", quiet_sim(16.0, seed=2))
        simulate_log(root / "short" / "log_001.mcap", quiet_sim(4.0, seed=1))
        curate([root / "drive" / "log_000.mcap"], d / "catalog.parquet")
    return d


@pytest.fixture(scope="session")
def web_root(web_dir):
    return web_dir / "root"


@pytest.fixture(scope="session")
def web_catalog(web_dir):
    return web_dir / "catalog.parquet"


@pytest.fixture(scope="session")
def web_policy(web_dir, web_root):
    """PolicyInputs of hand-made predictions, samples, errors and anchors for drive/log_000.mcap."""
    inputs, frames = viz_helpers().write_policy_files(
        web_root / "drive" / "log_000.mcap", web_dir / "policy", spike=SPIKE
    )
    assert frames[SPIKE] == 120
    return inputs


@pytest.fixture(scope="session")
def tiny_checkpoint(web_dir):
    """A randomly initialised policy of the tiny preset saved as a checkpoint (a real model, untrained)."""
    import torch

    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400), load_pretrained=False).eval()
    return save_checkpoint(web_dir / "ckpt", policy)
