import pytest

from mimic_core.sim.simulate import SimConfig, simulate_log


@pytest.fixture(scope="session")
def tiny_logs(tmp_path_factory):
    """The same 2 s, 96x54 log in both encodings."""
    d = tmp_path_factory.mktemp("sim")
    out = {}
    for enc in ("protobuf", "ros2"):
        cfg = SimConfig(seconds=2.0, seed=5, encoding=enc, width=96, height=54)
        out[enc] = simulate_log(d / f"{enc}.mcap", cfg)
    return out
