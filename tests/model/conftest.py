"""Shared fixtures of the model tests: the tiny preset, its anchors and a batch."""

import pytest
import torch

from mimic_core.model import PRESETS, MimicPolicy
from mimic_core.model.synthetic import synthetic_anchors, synthetic_batch


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny models run fastest on one thread, and do not fight the machine's other jobs for cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_config():
    return PRESETS["tiny"]


@pytest.fixture(scope="session")
def tiny_anchors(tiny_config):
    return synthetic_anchors(tiny_config, seed=0, n=400)


@pytest.fixture()
def tiny_policy(tiny_config, tiny_anchors):
    torch.manual_seed(0)
    return MimicPolicy(tiny_config, tiny_anchors).eval()


@pytest.fixture()
def tiny_batch(tiny_config):
    return synthetic_batch(tiny_config, batch_size=3, seed=0)
