"""Simulated logs with every quirk, shared by the curation tests that need them (made once per session)."""

from __future__ import annotations

import warnings

import pytest


@pytest.fixture(scope="session")
def quirky_logs(tmp_path_factory):
    """Four 45 s logs (seed 7, 32x18, no depth) with quirks more frequent than the defaults, so that a few
    short logs hold every kind: parks, reversing, spins in place, heading flips, GPS jumps. Their folder."""
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import simulate_logs

    out = tmp_path_factory.mktemp("quirky") / "logs"
    quirks = QuirkConfig(
        park_rate_per_min=1.5,
        reverse_rate_per_min=1.5,
        spin_rate_per_min=1.5,
        heading_flip_rate_per_min=6.0,
        gps_jump_rate_per_min=1.5,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(out, 4, 45.0, seed=7, size=(32, 18), depth=False, quirks=quirks)
    return out
