"""The third round's measurements: people standing close counted one each, the sky's brightness from the sky's
own pixels, and the audit's truth counting overlapping walkers once."""

from __future__ import annotations

import numpy as np
import polars as pl

from mimic_core.fleet.audit import OVERLAP_M, _overlapped
from mimic_core.fleet.measure import _clusters, _count_people
from mimic_core.fleet.store import part_path
from mimic_core.fleet.tags import NIGHT_LUMA


def _body(cx: float, cy: float, z0: float = 0.0, z1: float = 1.7, n: int = 80) -> np.ndarray:
    """Points on the near half (facing the origin) of a 0.19 m body standing at (cx, cy), from z0 to z1."""
    rng = np.random.default_rng(int(100 * (cx + cy + z1)))
    face = np.arctan2(-cy, -cx)
    a = face + rng.uniform(-np.pi / 2, np.pi / 2, n)
    return np.c_[cx + 0.19 * np.cos(a), cy + 0.19 * np.sin(a), rng.uniform(z0, z1, n)]


def _count(*bodies: np.ndarray, near: float = 5.0) -> tuple[int, int]:
    p = np.concatenate(bodies)
    return len(_clusters(p[:, 0], p[:, 1])[0]), _count_people(p[:, 0], p[:, 1], p[:, 2], near)


def test_two_people_side_by_side_in_one_cluster_count_two():
    # 0.6 m apart: their points touch on the clusters' 0.3 m grid, so one cluster; two upper bodies
    assert _count(_body(2.0, 0.0), _body(2.0, 0.6)) == (1, 2)
    # one behind the other, both seen: two
    assert _count(_body(2.0, 0.0), _body(2.55, 0.1)) == (1, 2)
    # apart: two clusters, two people
    assert _count(_body(2.0, -1.0), _body(2.0, 1.0)) == (2, 2)


def test_a_far_leg_or_a_person_beyond_the_radius_is_not_counted():
    # a body and, just out of a body's reach of its nearest point, a leg (no upper body): one person
    assert _count(_body(2.0, 0.0), _body(2.0, 0.55, z1=0.7, n=20)) == (1, 1)
    # a lone cluster of legs is still a person (what the index counted before: one per cluster)
    assert _count(_body(3.0, 2.0, z1=0.7, n=20))[1] == 1
    # beyond 5 m (to the nearest point) a person is not counted, also in the cluster of a nearer one
    assert _count(_body(4.7, 0.0), _body(5.3, 0.0))[1] == 1
    assert _count(_body(6.0, 0.0))[1] == 0


def test_the_truth_counts_overlapping_walkers_once():
    # frame 0: two walkers 0.1 m apart (through each other) and one 1 m away; frame 1: a file of three
    # 0.15 m apart (the third overlaps only the second, who does not count, so the third does); frame 2: the
    # nearer of two overlapping people is not seen, so the other counts
    ex = np.array([[2.0, 2.1, 2.0], [2.0, 2.15, 2.3], [2.0, 2.1, 9.0]])
    ey = np.array([[0.0, 0.05, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    seen = np.array([[True, True, True], [True, True, True], [False, True, True]])
    d = np.hypot(ex, ey)
    out = _overlapped(ex, ey, d, seen)
    assert 0.15 < OVERLAP_M < 0.3
    assert out.tolist() == [[False, True, False], [False, True, False], [False, False, False]]


def test_the_sky_brightness_tells_night_from_day_by_the_sky_pixels(fleet_index):
    day = pl.read_parquet(part_path(fleet_index, "robot1/day1/log_000.mcap"))["sky_brightness"]
    night = pl.read_parquet(part_path(fleet_index, "robot2/day1/log_000.mcap"))["sky_brightness"]
    assert day.null_count() == 0 and night.null_count() == 0
    # by day the sky is bright wherever the robot looks (walls and trees over the image's top do not count)
    assert day.min() > NIGHT_LUMA + 0.2  # type: ignore[operator]
    assert night.max() < NIGHT_LUMA - 0.05  # type: ignore[operator]
