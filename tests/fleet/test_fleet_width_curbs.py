"""The free width's bridge closes gaps in what was seen of the ground, never a thing standing in the way; a
curb counts when driven over forwards, where the camera looks."""

from __future__ import annotations

import numpy as np
import polars as pl

from mimic_core.fleet.measure import run_width
from mimic_core.fleet.tags import tag_by_name

BIN = 0.15


def _bins(free: str) -> tuple[np.ndarray, np.ndarray]:
    """'.' walkable and free, ' ' no ground seen, 'B' walkable with something standing in it."""
    walk = np.array([c in ".B" for c in free])
    blocked = np.array([c == "B" for c in free])
    return walk, blocked


def test_a_gap_in_the_seen_ground_is_bridged_but_a_pole_is_not():
    centre = 10
    # one bin of ground not seen beside the robot's line: bridged, one run of all 22 bins
    walk, blocked = _bins("....." + "...... ....." + ".....")
    assert np.isclose(run_width(walk, blocked, centre, BIN), 22 * BIN)
    # a pole one bin wide at the same place splits the way: the run holding the centre ends there
    walk, blocked = _bins("....." + "......B....." + ".....")
    assert np.isclose(run_width(walk, blocked, centre, BIN), 11 * BIN)
    # two bins (an obstacle 0.3 m wide) on the line: the wider way round, not a closed gap
    walk, blocked = _bins("......" + "....BB" + "..........")
    assert np.isclose(run_width(walk, blocked, centre, BIN), 10 * BIN)
    # the old rule (bridging the free bins) would have closed the pole and the obstacle
    assert np.isclose(run_width(walk, np.zeros_like(blocked), centre, BIN), len(walk) * BIN)


def test_a_curb_counts_driven_over_forwards_not_backwards():
    from mimic_core.fleet.audit import truth_conditions

    curb = tag_by_name("curb_ramp")
    df = pl.DataFrame({"curb_ahead_m": [0.5, 0.5, 0.5, 2.0], "speed": [1.0, -1.0, 0.05, 1.0]})
    assert df.select(curb.where.alias("hit"))["hit"].to_list() == [True, False, False, False]
    # the truth alike: a step 0.5 m ahead while reversing away from it is not driving over it
    tf = pl.DataFrame({"curb_m": [0.5, 0.5], "v": [1.0, -1.0]})
    assert tf.select(truth_conditions(tf, 0.0)["curb_ramp"].alias("hit"))["hit"].to_list() == [True, False]
