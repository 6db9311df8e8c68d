"""Fixtures of the viz tests: two tiny simulated logs (4 s, 160x90) and a catalog built in the test."""

from __future__ import annotations

import warnings

import pytest
from vizhelpers import make_catalog


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory):
    from mimic_core.sim.simulate import simulate_logs

    out = tmp_path_factory.mktemp("sim")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(out, 2, 4.0, seed=1, size=(160, 90))
    return out


@pytest.fixture(scope="session")
def sim_log(sim_dir):
    return sim_dir / "log_000.mcap"


@pytest.fixture(scope="session")
def catalog(sim_log):
    return make_catalog(sim_log)
