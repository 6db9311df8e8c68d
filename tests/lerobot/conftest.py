"""A small simulated log, its catalog, two corrective samples and their LeRobot export, shared by the tests here.

16 s at 64x36 with the quirks off (80 catalog rows at 5 Hz, a few full 16 + 40 windows that curation keeps),
expanded at +0.2 m for the first two kept rows (32x32 views), then exported with the corrective samples.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def small_catalog(tmp_path_factory):
    from mimic_core.curation import curate
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    quiet = QuirkConfig.clean()
    d = tmp_path_factory.mktemp("lerobot_log")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_log(d / "log_000.mcap", SimConfig(seconds=16.0, seed=0, width=64, height=36, quirks=quiet))
        res = curate([d / "log_000.mcap"], d / "catalog.parquet")
    assert res.rows == 80 and not res.failed, res
    return res.catalog


@pytest.fixture(scope="session")
def small_expansions(small_catalog):
    from mimic_viz.cli import main

    out = small_catalog.parent / "expanded"
    argv = ["expand", small_catalog, "--out", out, "--size", "32x32", "--no-fuse", "--alpha", "0.2", "--limit", "2"]
    assert main([str(a) for a in argv]) == 0
    return out


@pytest.fixture(scope="session")
def small_export(small_catalog, small_expansions):
    """(the export's result, the catalog, the expansions) of the log with its corrective samples."""
    from mimic_core.lerobot import export_lerobot

    res = export_lerobot(small_catalog, small_catalog.parent / "lerobot", expansions=small_expansions)
    return res, small_catalog, small_expansions


@pytest.fixture(scope="session")
def lerobot():
    """The Python of the cached LeRobot test environment (``lerobot_env``): made here if missing; in CI a
    failure to make it fails the test, elsewhere (no network) skips it."""
    from lerobot_env import LeRobotEnvError, lerobot_python

    try:
        return lerobot_python()
    except LeRobotEnvError as e:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI: the LeRobot environment could not be made: {e}")
        pytest.skip(f"the LeRobot environment could not be made (no network?): {e}")
