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

    quiet = QuirkConfig.clean()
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


@pytest.fixture(scope="session")
def policy_catalog(two_log_catalog):
    """Two 60 s simulated logs (64x36) and their catalog: enough samples for every split of the policy."""
    return two_log_catalog


@pytest.fixture(scope="session")
def policy_run(policy_catalog, tmp_path_factory):
    """A `tiny` policy trained for 4 steps on ``policy_catalog`` through `mimic train` (a run folder)."""
    from mimic_viz.cli import main

    run_dir = tmp_path_factory.mktemp("cli_policy_run") / "run"
    rc = main(
        [
            "train",
            "--preset",
            "tiny",
            "--catalog",
            str(policy_catalog),
            "--out",
            str(run_dir),
            "--max-steps",
            "4",
            "--batch-size",
            "4",
            "--eval-interval",
            "2",
            "--ckpt-interval",
            "2",
            "--workers",
            "0",
            "--threads",
            "1",
        ]
    )
    assert rc == 0
    return run_dir
