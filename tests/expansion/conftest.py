import pytest

from mimic_core.curation.config import CurationConfig
from mimic_core.sim.simulate import SimConfig, simulate_log

#: short windows (4 history + 6 future samples at 5 Hz = 2 s) so tiny logs have many
SHORT = CurationConfig(history_frames=4, future_frames=6)


@pytest.fixture(scope="session")
def tiny_log(tmp_path_factory):
    """A 12 s, 96x54 simulated log with depth and semantics (quirks off: a clean drive)."""
    from mimic_core.sim.driver import QuirkConfig

    d = tmp_path_factory.mktemp("exp")
    q = QuirkConfig.clean()
    cfg = SimConfig(seconds=12.0, seed=4, width=96, height=54, quirks=q)
    return simulate_log(d / "tiny.mcap", cfg).path


@pytest.fixture(scope="session")
def no_depth_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp_nodepth")
    return simulate_log(d / "nodepth.mcap", SimConfig(seconds=1.0, seed=1, width=64, height=36, depth=False)).path


@pytest.fixture(scope="session", autouse=True)
def _warm():
    from mimic_core.expansion.warp import warm_up

    warm_up()
