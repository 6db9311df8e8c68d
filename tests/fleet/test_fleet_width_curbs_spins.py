"""The free width's bridge closes gaps in what was seen of the ground, never a thing standing in the way; a
curb counts when driven over forwards, where the camera looks; a spin in place counts where the recorded
heading turns, whatever rate the log reports, and a spin out and back does not cancel."""

from __future__ import annotations

import numpy as np
import polars as pl

from mimic_core.curation.motion import turn_rate
from mimic_core.fleet.audit import truth_conditions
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
    curb = tag_by_name("curb_ramp")
    df = pl.DataFrame({"curb_ahead_m": [0.5, 0.5, 0.5, 2.0], "speed": [1.0, -1.0, 0.05, 1.0]})
    assert df.select(curb.where.alias("hit"))["hit"].to_list() == [True, False, False, False]
    # the truth alike: a step 0.5 m ahead while reversing away from it is not driving over it
    tf = pl.DataFrame({"curb_m": [0.5, 0.5], "v": [1.0, -1.0]})
    assert tf.select(truth_conditions(tf, 0.0)["curb_ramp"].alias("hit"))["hit"].to_list() == [True, False]


def test_a_spin_shows_in_the_turn_rate_where_the_reported_rate_does_not():
    t = np.arange(0, 4, 0.05)
    seg = np.zeros(len(t), np.int64)
    spin = (t >= 1.0) & (t < 2.5)
    yaw = np.cumsum(np.where(spin, 0.6, 0.0) * 0.05)  # the cleaned heading turns at 0.6 rad/s for 1.5 s
    quiet = np.zeros(len(t))  # while the log reports no rate (the wheels' rate, across a heading flip)
    r = turn_rate(t, yaw, quiet, seg)
    assert np.all(np.abs(r[(t >= 1.3) & (t < 2.2)] - 0.6) < 1e-6) and np.all(np.abs(r[t < 0.7]) < 1e-9)
    # a reported rate larger than the heading's slope wins, with its sign
    r = turn_rate(t, yaw, np.where(spin, -1.0, 0.0), seg)
    assert np.all(np.abs(r[(t >= 1.3) & (t < 2.2)] + 1.0) < 1e-6)
    # the tag reads it: no yaw rate reported, the heading turning, the robot standing
    df = pl.DataFrame({"turn_rate": [0.6, 0.6, 0.1], "yaw_rate": [0.0, 0.0, 0.0], "speed": [0.0, 0.5, 0.0]})
    assert df.select(tag_by_name("spin_in_place").where.alias("hit"))["hit"].to_list() == [True, False, False]


def test_a_spin_out_and_back_does_not_cancel_in_the_turn_rate():
    # the simulator's spin: the heading turns out at -0.5 rad/s for 0.3 s and back at +0.5 rad/s
    t = np.arange(0, 3, 0.05)
    seg = np.zeros(len(t), np.int64)
    w = np.where((t >= 1.0) & (t < 1.3), -0.5, 0.0) + np.where((t >= 1.3) & (t < 1.6), 0.5, 0.0)
    yaw = np.cumsum(w * 0.05)
    r = turn_rate(t, yaw, w, seg)
    mid = (t >= 1.2) & (t < 1.4)
    assert np.all(np.abs(r[mid]) > 0.4)  # a plain mean of the signed rate is about 0 here
    assert np.sum(np.abs(r) >= 0.25) * 0.05 >= 0.5  # long enough for the tag's 0.5 s
    assert np.all(np.abs(r[t < 0.7]) < 1e-9) and np.all(np.abs(r[t > 1.9]) < 1e-9)
    # a short spin keeps its length (a mean over the window would stretch it past the tag's 0.5 s) and a
    # lone spike of the rate is no spin
    short = np.where((t >= 1.0) & (t < 1.4), 0.8, 0.0)
    r = turn_rate(t, np.cumsum(short * 0.05), short, seg)
    assert abs(np.sum(np.abs(r) >= 0.25) * 0.05 - 0.4) <= 0.1 + 1e-9  # a sample either side at most
    spike = np.where(np.isclose(t, 1.0), 1.0, 0.0)
    assert np.all(np.abs(turn_rate(t, np.zeros(len(t)), spike, seg)) < 0.25)
    # the sign follows the mean turn: a spin all one way keeps it
    r = turn_rate(t, np.cumsum(np.where((t >= 1.0) & (t < 1.6), -0.5, 0.0) * 0.05), np.minimum(w, 0) * 2, seg)
    assert np.all(r[(t >= 1.2) & (t < 1.4)] < -0.4)
