"""Goals and motion of both sides of `mimic distributions`: the closed loop's routes and a catalog's samples.

The route side drives three real short routes of suite seed 0 (a crossing and two turns) with the scripted
oracle, which reads no image (well under a second each); the training side curates one 24 s simulated log
(64x36) whose drive turns left, so the future's turn angle has a turn to find.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import polars as pl
import pytest

from mimic_core.curation.goal_stats import (
    QUANTITIES,
    distribution_summary,
    future_turn,
    training_goal_summary,
    training_goals,
)
from mimic_core.errors import ConfigError, LogError
from mimic_core.eval.closed_loop import make_policy, make_route, run_route
from mimic_core.eval.closed_loop.pedestrians import NOMINAL_SPEED
from mimic_core.eval.closed_loop.route_stats import (
    RecordingPolicy,
    _future_turn,
    corner_turns,
    drive_routes,
    route_goal_summary,
)
from mimic_core.eval.closed_loop.routes import WAYPOINT_SPACING_M
from mimic_core.eval.closed_loop.vehicle import V_MAX, W_MAX

N_ROUTES = 3


@pytest.fixture(scope="module")
def driven():
    return drive_routes(N_ROUTES, "short", 0)


@pytest.fixture(scope="module")
def turning_catalog(tmp_path_factory):
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import SimConfig, simulate_log

    d = tmp_path_factory.mktemp("route_stats")
    path = simulate_log(d / "log_000.mcap", SimConfig(seconds=24.0, seed=3, width=64, height=36)).path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate([path], d / "catalog.parquet")
    return res.catalog


# -- the route side -------------------------------------------------------------------------------------


def test_recording_leaves_the_drive_unchanged_and_sees_every_step():
    route = make_route(0, 1, "short")
    plain = run_route(make_policy("oracle"), route)
    rec = RecordingPolicy(make_policy("oracle"))
    recorded = run_route(rec, make_route(0, 1, "short"))
    assert recorded.outcome == plain.outcome == "reached"
    assert recorded.steps == plain.steps == len(rec.records)
    assert np.array_equal(recorded.poses, plain.poses)
    assert rec.name == "oracle" and rec.needs_image is False and rec.image_size is None and rec.resets == 1
    # what the policy was handed at step k: the pose at 0.2 k s and a unit bearing vector
    t0 = route.scene.t0_ns
    for k, (t_ns, ego, goal, resets) in enumerate(rec.records):
        assert t_ns == t0 + k * 200_000_000 and resets == 1
        i = int(np.argmin(np.abs(plain.poses[:, 0] - k * 0.2)))
        assert np.allclose(ego[2:5], plain.poses[i, 1:4])
        assert goal[1] ** 2 + goal[2] ** 2 == pytest.approx(1.0, abs=1e-5)


def test_every_step_is_a_row_and_its_goal_is_a_route_waypoint(driven):
    steps, routes = driven
    assert routes["route"].to_list() == list(range(N_ROUTES))
    assert steps.height == routes["steps"].sum()
    assert set(QUANTITIES) <= set(steps.columns)
    for r in routes.iter_rows(named=True):
        route = make_route(0, r["route"], "short")
        s = steps.filter(pl.col("route") == r["route"]).sort("step")
        assert s.height == r["steps"] and s["step"].to_list() == list(range(r["steps"]))
        # the goal vector back in the world is exactly the waypoint it names
        d, b, yaw = s["goal_d_m"].to_numpy(), np.radians(s["goal_bearing_deg"].to_numpy()), s["yaw"].to_numpy()
        gx = s["x"].to_numpy() + d * np.cos(yaw + b)
        gy = s["y"].to_numpy() + d * np.sin(yaw + b)
        wp = route.waypoints[s["waypoint"].to_numpy()]
        assert np.hypot(gx - wp[:, 0], gy - wp[:, 1]).max() < 1e-3
        # waypoints are taken in turn, the last one is the route's goal, and none is ever far
        assert np.all(np.diff(s["waypoint"].to_numpy()) >= 0)
        assert s["final_goal"][-1] and s["waypoint"][-1] == len(route.waypoints) - 1
        assert r["waypoint_spacing_max_m"] <= WAYPOINT_SPACING_M + 1e-6
    assert steps["goal_d_m"].max() <= WAYPOINT_SPACING_M + 1.5
    assert steps["goal_d_m"].min() > 0


def test_turn_routes_turn_by_a_right_angle_and_crossings_go_straight(driven):
    steps, routes = driven
    assert set(routes["kind"]) == {"turn", "crossing"}
    for r in routes.iter_rows(named=True):
        s = steps.filter(pl.col("route") == r["route"])
        if r["kind"] == "turn":
            assert len(r["turns_deg"]) == 1 and abs(abs(r["turns_deg"][0]) - 90.0) < 5.0, r
            # the drive turned the same way, and the steps before the corner see the turn ahead
            assert abs(r["heading_change_deg"] - r["turns_deg"][0]) < 15.0, r
            ahead = s["turn_8s_deg"].to_numpy()
            assert np.max(np.abs(ahead)) > 75.0
            assert np.sign(ahead[np.argmax(np.abs(ahead))]) == np.sign(r["turns_deg"][0])
            # where the corner's waypoint is reached, the next goal lies off to the turn's side
            assert s["goal_bearing_deg"].abs().max() > 45.0
        else:
            assert abs(r["heading_change_deg"]) < 20.0, r
            assert s["turn_8s_deg"].abs().max() < 30.0


def test_speed_and_yaw_rate_are_the_robots_within_its_limits(driven):
    steps, _ = driven
    first = steps.filter(pl.col("step") == 0)
    assert np.allclose(first["speed_mps"].to_numpy(), NOMINAL_SPEED)  # routes start cruising
    assert steps["speed_mps"].min() >= 0.0 and steps["speed_mps"].max() <= V_MAX + 1e-9
    assert steps["yaw_rate_dps"].abs().max() <= math.degrees(W_MAX) + 1e-6
    assert steps["yaw_rate_dps"].abs().max() > 20.0  # the turns are taken


def test_route_summary_counts_and_shares(driven):
    steps, routes = driven
    s = route_goal_summary(steps, routes)
    assert s["samples"] == steps.height and s["routes"] == N_ROUTES
    assert sum(s["kinds"].values()) == N_ROUTES and s["outcomes"] == {"reached": N_ROUTES}
    assert len(s["turns_deg"]) == 2 and s["abs_turn_deg_mean"] == pytest.approx(90.0, abs=5.0)
    b = np.abs(steps["goal_bearing_deg"].to_numpy())
    assert s["shares"]["bearing_abs_gt_45deg"] == pytest.approx(np.mean(b > 45), abs=1e-4)
    assert s["shares"]["bearing_abs_gt_90deg"] <= s["shares"]["bearing_abs_gt_45deg"]
    assert s["shares"]["goal_d_gt_6m"] == pytest.approx(np.mean(steps["goal_d_m"].to_numpy() > 6), abs=1e-4)
    assert s["shares"]["goal_d_gt_12m"] == 0.0
    q = s["goal_d_m"]
    assert q["min"] <= q["p05"] <= q["p25"] <= q["p50"] <= q["p75"] <= q["p95"] <= q["max"]
    assert q["p50"] == pytest.approx(float(np.median(steps["goal_d_m"].to_numpy())), abs=1e-3)
    assert 0 < s["final_goal_share"] < 1


def test_corner_turns_are_signed_and_only_real_corners():
    assert corner_turns(np.array([[0, 0], [10, 0], [10, 10]])) == [90.0]
    assert corner_turns(np.array([[0, 0], [10, 0], [10, -10]])) == [-90.0]
    assert corner_turns(np.array([[0, 0], [5, 0], [5, 0], [10, 0.1]])) == []  # repeated point, a slight bend


def test_the_future_turn_stops_at_the_drive_end_and_at_interventions():
    t = np.arange(0, 10.01, 0.05)
    poses = np.column_stack([t, t, 0 * t, np.angle(np.exp(1j * 0.1 * t))])  # 0.1 rad/s, wrapped
    out = _future_turn(poses, np.array([0.0, 5.0]), [], 8.0)
    assert np.allclose(out, np.degrees([0.8, 0.5]))  # the second is cut at the end (10 s)
    out = _future_turn(poses, np.array([1.0, 6.0]), [4.0], 8.0)
    assert np.allclose(out, np.degrees([0.3, 0.4]))  # up to the intervention; then from it to the end


def test_bad_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="short or long"):
        drive_routes(1, "medium", 0)
    with pytest.raises(ConfigError, match="routes"):
        drive_routes(0, "short", 0)


# -- the training side ------------------------------------------------------------------------------------


def test_training_goals_are_the_kept_train_samples_with_their_catalog_goals(turning_catalog):
    from mimic_core.curation.splits import assign_splits

    cat = pl.read_parquet(turning_catalog)
    g, info = training_goals(turning_catalog, with_info=True)
    eff, _ = assign_splits(cat)
    want = eff.filter(pl.col("keep") & (pl.col("split") == "train")).sort("log", "t_ns")
    assert g.height == want.height == info.kept["train"] > 0
    assert g["t_ns"].to_list() == want["t_ns"].to_list()
    assert np.allclose(g["goal_d_m"].to_numpy(), want["goal_d"].to_numpy())
    bearing = np.degrees(np.arctan2(want["goal_sin"].to_numpy(), want["goal_cos"].to_numpy()))
    assert np.allclose(g["goal_bearing_deg"].to_numpy(), bearing)
    assert np.allclose(g["speed_mps"].to_numpy(), want["v"].to_numpy())
    assert np.allclose(g["yaw_rate_dps"].to_numpy(), np.degrees(want["w"].to_numpy()))
    assert g["goal_strategy"].to_list() == want["goal_strategy"].to_list()


def test_the_future_turn_is_the_heading_change_to_the_sample_8_s_later(turning_catalog):
    cat = pl.read_parquet(turning_catalog).sort("log", "t_ns")
    g = training_goals(turning_catalog)
    assert g["turn_8s_deg"].null_count() == 0  # kept samples have their whole future
    t = cat["t_ns"].to_numpy()
    yaw = np.unwrap(cat["yaw"].to_numpy())
    for t0, turn in zip(g["t_ns"].to_list(), g["turn_8s_deg"].to_list()):
        i, j = np.searchsorted(t, t0), np.searchsorted(t, t0 + 8_000_000_000)
        assert t[j] == t0 + 8_000_000_000  # the 5 Hz grid, no dropped frame in the simulator
        assert turn == pytest.approx(math.degrees(yaw[j] - yaw[i]), abs=1e-6)
    left = g.filter(pl.col("behavior") == "turn_left")
    assert left.height and left["turn_8s_deg"].min() > 0  # the curated class agrees on the side
    assert g["turn_8s_deg"].abs().max() > 60
    # the last samples of a log have no 8 s future
    full = future_turn(cat)
    assert np.isnan(full[-1]) and np.isfinite(full[0])


def test_training_summary_and_its_strategies(turning_catalog):
    g, info = training_goals(turning_catalog, with_info=True)
    s = training_goal_summary(g, info)
    assert s["samples"] == g.height and s["logs"] == 1
    assert s["split_scheme"]["scheme"] == info.scheme
    assert sum(v["share"] for v in s["goal_strategies"].values()) == pytest.approx(1.0, abs=1e-3)
    assert s["shares"]["goal_d_gt_6m"] == pytest.approx(np.mean(g["goal_d_m"].to_numpy() > 6), abs=1e-4)
    assert s["abs_turn_8s_deg"]["max"] == pytest.approx(g["turn_8s_deg"].abs().max(), abs=1e-3)
    empty = distribution_summary(g.head(0))
    assert empty["samples"] == 0 and empty["goal_d_m"] == {"n": 0} and empty["shares"]["goal_d_gt_6m"] is None


def test_a_catalog_without_goals_is_one_error(tmp_path, turning_catalog):
    bad = tmp_path / "bad.parquet"
    pl.read_parquet(turning_catalog).drop("goal_sin").write_parquet(bad)
    with pytest.raises(LogError, match="no column 'goal_sin'"):
        training_goals(bad)
    with pytest.raises(ConfigError, match="split must be"):
        training_goals(turning_catalog, "gap")
