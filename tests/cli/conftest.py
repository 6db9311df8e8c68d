"""One tiny simulated log and its catalog, shared by every CLI test.

16 s at 64x36 with depth and semantics and the quirks off: long enough for a
few full 16 + 40 sample windows (11.2 s), which curation keeps, `mimic expand`
re-renders and `mimic audit` compares, and small enough to make in about a
second.
"""

from __future__ import annotations

import warnings

import pytest


@pytest.fixture(scope="session")
def cli_log(tmp_path_factory):
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    quiet = QuirkConfig(park_start_prob=0.0, park_rate_per_min=0.0, reverse_rate_per_min=0.0,
                        spin_rate_per_min=0.0, heading_flip_rate_per_min=0.0, gps_jump_rate_per_min=0.0)
    cfg = SimConfig(seconds=16.0, seed=0, width=64, height=36, quirks=quiet)
    return simulate_log(tmp_path_factory.mktemp("cli_log") / "log_000.mcap", cfg).path


@pytest.fixture(scope="session")
def cli_catalog(cli_log):
    """The log's catalog, beside it (where `mimic expand` looks for the catalog's logs)."""
    from mimic_core.curation import curate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate([cli_log], cli_log.parent / "catalog.parquet")
    assert res.rows == 80 and not res.failed, res  # 16 s at 5 Hz
    return res.catalog
