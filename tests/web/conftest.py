"""Fixtures of the web UI's tests: a served folder of simulated logs, its catalog, policy files, a checkpoint.

``web_root`` holds ``drive/log_000.mcap`` (16 s at 64x36, quirks off, a
straight enough drive that the expansion perturbs windows from 3.6 s on) and
``short/log_001.mcap`` (4 s), for the log picker. The catalog and the policy's
files live beside the root, not in it.
"""

from __future__ import annotations

import importlib.util
import socket
import sys
import warnings
from pathlib import Path

import pytest


def viz_helpers():
    """tests/viz/vizhelpers.py (hand-made PREDICTIONS, SAMPLES, errors and anchors), imported by path."""
    if "vizhelpers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("vizhelpers", Path(__file__).parents[1] / "viz" / "vizhelpers.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["vizhelpers"] = module
        spec.loader.exec_module(module)
    return sys.modules["vizhelpers"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def quiet_sim(seconds: float, seed: int, width: int = 64, height: int = 36):
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig

    quiet = QuirkConfig(park_start_prob=0.0, park_rate_per_min=0.0, reverse_rate_per_min=0.0,
                        spin_rate_per_min=0.0, heading_flip_rate_per_min=0.0, gps_jump_rate_per_min=0.0)
    return SimConfig(seconds=seconds, seed=seed, width=width, height=height, quirks=quiet)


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


#: the sample (of every 4th frame) whose final modes all drift 2 m further: the worst by far (frame 120, 6 s)
SPIKE = 30


@pytest.fixture(scope="session")
def web_policy(web_dir, web_root):
    """PolicyInputs of hand-made predictions, samples, errors and anchors for drive/log_000.mcap."""
    inputs, frames = viz_helpers().write_policy_files(web_root / "drive" / "log_000.mcap", web_dir / "policy",
                                                      spike=SPIKE)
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
