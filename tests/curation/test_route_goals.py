"""Route-style goals: one rule for the closed loop and curation's ``waypoint`` strategy."""

import numpy as np

from mimic_core.curation.route_goals import (
    WAYPOINT_SPACING_M,
    current_waypoint,
    path_corners,
    route_goals_along,
    waypoints_of,
)


def _l_path(noise=0.0, seed=0, step=0.24):
    """20 m east then 15 m north, 5 Hz at 1.2 m/s, with lateral weaving of ``noise`` m."""
    rng = np.random.default_rng(seed)
    a = np.stack([np.arange(0, 20, step), np.zeros(int(np.ceil(20 / step)))], -1)
    b = np.stack([np.full(int(np.ceil(15 / step)), 20.0), np.arange(0, 15, step)], -1)
    xy = np.concatenate([a, b])
    return xy + rng.normal(0, noise, xy.shape)


def test_waypoints_split_every_leg_to_the_spacing():
    wps, s = waypoints_of(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 30.0]]))
    gaps = np.hypot(*np.diff(np.concatenate([[[0.0, 0.0]], wps]), axis=0).T)
    assert gaps.max() <= WAYPOINT_SPACING_M + 1e-9
    assert np.allclose(wps[1], [20.0, 0.0]) and np.allclose(wps[-1], [20.0, 30.0])
    assert np.allclose(s, np.cumsum(gaps))


def test_current_waypoint_skips_reached_and_passed_ones():
    wps, s = waypoints_of(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    assert current_waypoint(0.0, 0.0, 0.0, wps, s) == 0
    assert current_waypoint(9.2, 9.2, 0.0, wps, s) == 1  # passed along the route (within 1 m of its arc)
    assert current_waypoint(8.0, 9.0, 0.9, wps, s) == 1  # within 1.5 m of the corner
    assert current_waypoint(25.0, 10.0, 10.0, wps, s) == 1  # the last one stays current


def test_corners_of_a_weaving_drive_are_its_route_corners():
    xy = _l_path(noise=0.1)
    idx = path_corners(xy)
    assert len(idx) == 3
    assert np.hypot(*(xy[idx[1]] - [20.0, 0.0])) < 1.0


def test_route_goals_along_a_drive_are_the_closed_loop_rule():
    xy = _l_path(noise=0.1)
    goals = route_goals_along(xy)
    d = np.hypot(*(goals - xy).T)
    assert d.max() <= WAYPOINT_SPACING_M + 1.5
    # before the corner the goal is on the first leg (or the corner); right after, beside the robot's path
    before = xy[:, 0] < 17.0
    assert np.all(np.abs(goals[before, 1]) < 1.0)
    after = (xy[:, 1] > 0.5) & (xy[:, 1] < 3.0)
    assert np.all(goals[after, 1] > 3.0)
    # bearings at the corner: the goal is to the left of a robot still heading east
    at = np.flatnonzero((xy[:, 0] > 18.6) & (xy[:, 1] < 0.3))
    heading_east = goals[at] - xy[at]
    assert np.all(np.degrees(np.arctan2(heading_east[:, 1], heading_east[:, 0])) > 45.0)


def test_parked_poses_and_reversing_do_not_advance_the_goal_early():
    xy = _l_path()
    parked = np.concatenate([xy[:20], np.repeat(xy[20:21], 30, axis=0), xy[20:]])
    g = route_goals_along(parked)
    assert np.allclose(g[20:50], g[20])
