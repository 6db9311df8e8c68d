"""A small nested fleet of simulated logs, made once per session.

``fleet/robot1/day1/log_000.mcap`` (day) and ``fleet/robot2/day1/log_000.mcap``
(night): two same-named logs of two robots, 40 s at 96x54 with depth and
semantics; ``nodepth/log_000.mcap``: 8 s at 64x36 without them. ``index``: the
fleet's index, built once (tests that change it copy it first).
"""

from __future__ import annotations

import warnings

import pytest


@pytest.fixture(scope="session")
def fleet_root(tmp_path_factory):
    from mimic_core.sim.simulate import simulate_logs

    root = tmp_path_factory.mktemp("fleet_root")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(root / "fleet" / "robot1" / "day1", 1, 40.0, seed=7, size=(96, 54), workers=1)
        simulate_logs(root / "fleet" / "robot2" / "day1", 1, 40.0, seed=8, size=(96, 54), lighting="night")
        simulate_logs(root / "nodepth", 1, 8.0, seed=9, size=(64, 36), depth=False)
    return root


@pytest.fixture(scope="session")
def fleet_index(fleet_root, tmp_path_factory):
    from mimic_core.fleet.index import build_index

    out = tmp_path_factory.mktemp("fleet_index") / "idx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = build_index([fleet_root / "fleet"], out)
    assert not res.failed, res.failed
    return out
