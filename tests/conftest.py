"""Fixtures shared across test folders."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

# the fleet tests' hand-written index (tests/fleet/fleethelpers.py) serves the query, report and web tests too:
# importable from every folder, whichever test files this run collects
sys.path.insert(0, str(Path(__file__).parent / "fleet"))


@pytest.fixture(scope="session")
def two_log_catalog(tmp_path_factory):
    """catalog.parquet over logs/log_000.mcap and logs/log_001.mcap: two 60 s simulated logs (64x36), the main
    job's two-log case, with enough samples for every split of the policy (time blocks within each log)."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    d = tmp_path_factory.mktemp("two_logs")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(d / "logs", 2, 60.0, seed=2, size=(64, 36))
        curate([d / "logs"], d / "catalog.parquet")
    return d / "catalog.parquet"


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray with 2 CPUs for the whole session (starting one costs seconds), shut down at its end;
    `--ray` without an address, and ``backend="ray"``, use it instead of starting their own."""
    from mimic_core.parallel_ray import ray_session

    with ray_session(num_cpus=2) as backend:
        yield backend


@pytest.fixture()
def one_torch_thread():
    """Tiny models run fastest on one thread, and do not fight the machine's other jobs for cores
    (use it with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
