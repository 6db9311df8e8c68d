"""Closed-loop evaluation: routes, the robot and its controller, outcomes, metrics, logs.

Routes are cheap to make (a world and a safe path, well under a second) and the
scripted policies need no rendering, so these drive real routes in the real
simulated worlds; the checkpoint and log tests render at 64x36 with the tiny model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mimic_core.eval.closed_loop import make_policy, make_route, run_route
from mimic_core.eval.closed_loop.collision import Collider
from mimic_core.eval.closed_loop.metrics import summarize
from mimic_core.eval.closed_loop.network import NetworkPoint, SidewalkNetwork
from mimic_core.eval.closed_loop.pedestrians import add_pedestrians
from mimic_core.eval.closed_loop.runner import RobotCamera, RouteResult
from mimic_core.eval.closed_loop.vehicle import (
    A_MAX,
    CONTROL_DT,
    V_MAX,
    W_MAX,
    PurePursuit,
    RobotState,
    step_unicycle,
)
from mimic_core.sim.scene import Pedestrian

N_SHORT = 6


@pytest.fixture(scope="module")
def short_routes():
    return [make_route(0, i, "short") for i in range(N_SHORT)]


def _without_timing(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "timing_ms"}


def test_routes_are_seeded_short_and_on_the_network(short_routes):
    again = make_route(0, 3, "short")
    assert np.array_equal(again.polyline, short_routes[3].polyline)
    assert again.world_seed == short_routes[3].world_seed
    other = make_route(1, 3, "short")
    assert other.world_seed != again.world_seed
    for r in short_routes:
        assert 17.0 < r.length < 26.0, r.describe()
        assert r.n_turns >= 1 or r.n_crossings >= 1, r.describe()
        # the start and the goal are on sidewalks; the whole safe path is walkable
        assert r.collider.walkable(*r.path.xy.T).all()
        assert r.scene.ground_height(*r.goal) > 0 and r.scene.ground_height(*r.path.xy[0]) > 0
    assert {r.kind for r in short_routes} == {"turn", "crossing"}


def test_long_route_is_about_400_m_with_turns_and_crossings():
    r = make_route(0, 0, "long")
    assert 395.0 < r.length < 420.0
    assert r.n_turns >= 2 and r.n_crossings >= 2
    assert np.all(np.diff(r.waypoint_s) <= 12.0 + 1e-6)


def test_shortest_path_round_a_corner_is_the_l():
    scene = make_route(0, 0).scene
    net = SidewalkNetwork(scene.layout)
    a, b, c = (2, 2), (2, 3), (3, 3)  # (2,2)-(2,3) and (2,3)-(3,3): one block's sidewalks
    assert net.edge_kind(a, b) == "sidewalk" and net.edge_kind(b, c) == "sidewalk"
    assert net.edge_kind((1, 2), (2, 2)) == "crossing"
    path = net.shortest_path(NetworkPoint(a, b, 0.5), NetworkPoint(b, c, 0.5))
    expect = 0.5 * np.linalg.norm(net.xy(b) - net.xy(a)) + 0.5 * np.linalg.norm(net.xy(c) - net.xy(b))
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(expect)
    assert np.allclose(path[1], net.xy(b))


def test_unicycle_respects_the_limits():
    st = RobotState(0.0, 0.0, 0.0)
    st1 = step_unicycle(st, 10.0, 10.0)
    assert st1.v == pytest.approx(A_MAX * CONTROL_DT) and st1.w <= W_MAX
    for _ in range(200):
        st = step_unicycle(st, 10.0, -10.0)
    assert st.v == pytest.approx(V_MAX) and st.w == pytest.approx(-W_MAX)
    assert step_unicycle(st, -5.0, 0.0).v >= 0.0  # never reverses


def test_pure_pursuit_tracks_an_arc_plan():
    v, w = 1.0, 0.3
    t = 0.2 * np.arange(1, 41)
    plan = np.stack([v * np.sin(w * t) / w, v * (1 - np.cos(w * t)) / w, w * t], -1)
    st = RobotState(2.0, -1.0, 0.5, v=1.0, w=0.3)
    pp = PurePursuit()
    pp.set_plan(plan, st)
    c, s = math.cos(0.5), math.sin(0.5)
    for _ in range(40):  # 2 s
        st = step_unicycle(st, *pp.command(st))
    want = plan[9]  # 2 s into the plan
    wx, wy = 2.0 + c * want[0] - s * want[1], -1.0 + s * want[0] + c * want[1]
    assert math.hypot(st.x - wx, st.y - wy) < 0.25
    pp.set_plan(np.zeros((40, 3)), st)  # a plan that stays put stops the robot
    for _ in range(20):
        st = step_unicycle(st, *pp.command(st))
    assert st.v == pytest.approx(0.0)


def test_oracle_reaches_every_short_goal(short_routes):
    oracle = make_policy("oracle")
    results = [run_route(oracle, r) for r in short_routes]
    for r, res in zip(short_routes, results):
        assert res.outcome == "reached", (r.describe(), res.describe())
        assert res.spl > 0.95 and res.person_collisions == 0 and not res.interventions
    s = summarize(results)
    assert s["goal_reaching"] == 1.0 and s["spl"] > 0.95 and s["collisions"] == {}


def test_straight_ahead_fails_turns(short_routes):
    turns = [r for r in short_routes if r.kind == "turn"]
    assert turns
    straight = make_policy("straight")
    for r in turns:
        res = run_route(straight, r)
        assert res.outcome in ("left_walkable", "stalled", "collision"), res.describe()
        # it drove on past the corner: further than the corner, but never round it
        assert res.distance_m > 8.0


def test_stationary_stalls(short_routes):
    res = run_route(make_policy("stationary"), short_routes[0])
    assert res.outcome == "stalled"
    assert res.time_s == pytest.approx(10.0, abs=0.1)
    assert res.distance_m < 1.0  # it only braked from its cruising start


def test_a_pedestrian_on_the_path_is_a_collision(short_routes):
    r = make_route(0, 1, "short")
    i = len(r.path.xy) // 2
    r.scene.pedestrians = [Pedestrian(path=[r.path.xy[i]], speed=0.0, phase=0.0, kind="standing")]
    r.crossing_pedestrians = [(0, float(r.path.s[i]))]
    res = run_route(make_policy("oracle"), r)
    assert res.outcome == "collision" and res.detail == "person"
    assert res.encounters == [{"pedestrian": 0, "s": round(float(r.path.s[i]), 3), "met": True, "hit": True}]
    assert summarize([res])["pedestrian_avoidance"] == 0.0
    # where the robot stopped, its footprint reaches the person
    x, y = res.poses[-1, 1:3]
    assert math.hypot(x - r.path.xy[i, 0], y - r.path.xy[i, 1]) < 0.35 + 0.25 + 0.1
    # the same route without the person: reached
    r.scene.pedestrians = []
    assert run_route(make_policy("oracle"), r).outcome == "reached"


def test_collider_kinds_and_walkable_area(short_routes):
    scene = short_routes[0].scene
    col = Collider(scene)
    facade = np.flatnonzero(col.box_kind == "building")[0]
    x0, y0, x1, y1 = col.boxes[facade]
    assert col.static_hit((x0 + x1) / 2, (y0 + y1) / 2, 0.3) == "building"
    pole = np.flatnonzero(col.circle_kind == "pole")[0]
    cx, cy, _r = col.circles[pole]
    assert col.static_hit(cx + 0.3, cy, 0.0) == "pole"  # the footprint's front half reaches it
    # the safe path is clear of every static solid
    path = short_routes[0].path
    assert col.static_hits(np.concatenate([path.xy, path.yaw[:, None]], axis=1)) == [None] * len(path.xy)
    p = short_routes[0].path.xy[0]
    assert col.walkable(*p)
    assert not col.walkable(scene.layout["origin"][0] - 3.0, scene.layout["origin"][1] - 3.0)  # a road


def test_interventions_put_the_robot_back_and_count():
    r = make_route(0, 1, "short")
    assert r.kind == "turn"
    res = run_route(make_policy("straight"), r, interventions=True)
    assert res.outcome == "reached"
    assert len(res.interventions) >= 1
    assert res.interventions[0]["cause"] in ("left_walkable", "stalled")
    # after the first intervention the robot stands on the safe path
    t_iv = res.interventions[0]["t_s"]
    after = res.poses[np.searchsorted(res.poses[:, 0], t_iv + 1e-10)]
    assert np.min(np.hypot(*(r.path.xy - after[1:3]).T)) < 1e-6


def test_runs_are_deterministic_for_a_seed():
    a = make_route(5, 0, "short")
    b = make_route(5, 0, "short")
    add_pedestrians(a, 5)
    add_pedestrians(b, 5)
    assert [p.to_dict() for p in a.scene.pedestrians] == [p.to_dict() for p in b.scene.pedestrians]
    ra = run_route(make_policy("goal-line"), a)
    rb = run_route(make_policy("goal-line"), b)
    assert _without_timing(ra.describe()) == _without_timing(rb.describe())
    assert np.array_equal(ra.poses, rb.poses)


def test_pedestrians_cross_the_path_on_some_routes():
    crossing = 0
    for i in range(8):
        r = make_route(0, i, "short")
        add_pedestrians(r, 0)
        assert r.scene.pedestrians
        for k, s_c in r.crossing_pedestrians:
            crossing += 1
            # timed for a robot at the nominal speed: on the centre line when it gets there
            t_ns = r.scene.t0_ns + int(s_c / 1.2 * 1e9)
            x, y = r.scene.pedestrian_states(t_ns)[k, :2]
            assert np.min(np.hypot(*(r.path.xy - (x, y)).T)) < 1.1
    assert 0 < crossing < 8


def test_metrics_spl_and_avoidance():
    def res(outcome, dist, shortest, enc=(), iv=0):
        return RouteResult(
            route={},
            outcome=outcome,
            detail=None,
            time_s=10.0,
            distance_m=dist,
            shortest_m=shortest,
            steps=5,
            interventions=[{"cause": "stalled"}] * iv,
            encounters=list(enc),
        )

    rs = [
        res("reached", 25.0, 20.0, [{"met": True, "hit": False}]),
        res("reached", 19.0, 20.0),
        res("collision", 5.0, 20.0, [{"met": True, "hit": True}]),
        res("time_out", 30.0, 20.0, [{"met": False, "hit": False}], iv=3),
    ]
    s = summarize(rs)
    assert s["goal_reaching"] == 0.5
    assert s["spl"] == pytest.approx((20 / 25 + 1.0) / 4)
    assert s["pedestrian_avoidance"] == 0.5 and s["pedestrians_met"] == 2
    assert s["interventions_per_route"] == 0.75
    assert s["outcomes"]["time_out"] == 1


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400)).eval()
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "step_000001", policy, extra={"step": 1})


def test_checkpoint_policy_drives_from_rendered_frames_and_the_log_shows_it(tiny_checkpoint, tmp_path):
    from mimic_core.eval.closed_loop.logs import RouteLog, read_outcome, read_steps
    from mimic_core.io import open_log
    from mimic_core.sim.simulate import load_scene

    torch.set_num_threads(1)
    policy = make_policy(tiny_checkpoint)
    seen = []
    step = policy.step

    def spy(image, t_ns, ego, goal, camera):
        seen.append((image.shape, image.dtype, float(goal[0]), np.asarray(camera).shape))
        return step(image, t_ns, ego, goal, camera)

    policy.step = spy
    r = make_route(0, 0, "short")
    path = tmp_path / "route_000.mcap"
    res = run_route(policy, r, camera=RobotCamera((64, 36)), log=RouteLog(path))
    assert res.outcome in ("reached", "collision", "left_walkable", "stalled", "time_out")
    assert seen and seen[0][0] == (3, 64, 64) and seen[0][1] == np.uint8 and seen[0][3] == (16,)
    assert seen[0][2] == pytest.approx(np.linalg.norm(r.waypoints[0] - r.path.xy[0]), abs=1e-3)
    with open_log(path) as log:
        assert len(log.frames) == res.steps
        traj = log.trajectory
        # the odometry is where the controller put the robot, tick by tick
        assert len(traj.t_ns) == len(res.poses)
        assert np.allclose(traj.x, res.poses[:, 1], atol=1e-6) and np.allclose(traj.y, res.poses[:, 2], atol=1e-6)
        steps = read_steps(log)
        assert len(steps) == res.steps
        assert np.array(steps[0]["modes"]).shape == (policy.stream.config.final_modes, 40, 3)
        assert steps[0]["pose"][:2] == pytest.approx(list(r.path.xy[0]), abs=1e-4)
        assert read_outcome(log)["outcome"] == res.outcome
        assert log.metadata["mimic.closed_loop.outcome"]["outcome"] == res.outcome
        assert len(load_scene(log).boxes) == len(r.scene.boxes)


def test_retime_keeps_the_path_and_takes_the_pace_of_another_plan():
    from mimic_core.eval.closed_loop.policies import retime

    t = np.arange(1, 41) * 0.2
    arc = np.stack([3.0 * np.sin(t / 3), 3.0 * (1 - np.cos(t / 3)), t / 3], axis=1)  # 1 m/s on a 3 m circle
    stop = np.zeros((10, 3))
    stop[:, 0] = np.minimum(0.5 * t[:10], 0.3)  # 0.3 m, then stands for the rest of its 2 s
    out = retime(arc, stop)
    seg = np.hypot(*np.diff(np.concatenate([[[0.0, 0.0]], out[:, :2]]), axis=0).T)
    along = np.cumsum(seg)
    assert along[:10] == pytest.approx(np.minimum(0.5 * t[:10], 0.3), abs=0.02)  # the pace's distances
    assert along[-1] == pytest.approx(0.3 + (t[-1] - t[9]) * 1.0, abs=0.05)  # then on at the path's own speed
    r = np.hypot(out[:, 0], out[:, 1] - 3.0)
    assert r == pytest.approx(np.full(40, 3.0), abs=0.02)  # every point on the path's circle
    assert np.allclose(retime(arc, arc[:10]), arc)  # its own pace: unchanged
    assert np.allclose(retime(arc, np.tile(arc[-1], (10, 1)) * 10)[-1], arc[-1])  # never past its end


def test_cautious_drives_the_best_path_at_the_slowest_plausible_pace():
    """The best mode keeps its path but takes the pace of the slowest mode scoring at least R times the
    best; a slower mode scoring below that, or R = 1, leaves the modes as predicted."""
    from mimic_core.eval.closed_loop.policies import cautious, retime

    t = 0.2 * np.arange(1, 41)
    go = np.stack([1.2 * t, 0.1 * t, 0 * t], -1)  # 1.2 m/s, drifting left
    stop = np.stack([np.minimum(0.5 * t, 0.4), 0 * t, 0 * t], -1)  # stops after 0.4 m
    mid = np.stack([0.8 * t, 0 * t, 0 * t], -1)
    modes, scores = np.stack([mid, go, stop]), np.array([0.2, 0.5, 0.2])
    out = cautious(modes, scores, 0.4)
    assert np.allclose(out[[0, 2]], modes[[0, 2]])  # only the followed mode changes
    assert np.allclose(out[1], retime(go, stop))  # the stop's pace on the best path
    assert np.hypot(*out[1, -1, :2]) == pytest.approx(0.4, abs=0.01)  # so it stops 0.4 m along it
    assert np.allclose(cautious(modes, scores, 0.5), modes)  # the stop scores 0.4 of the best: not plausible
    assert np.allclose(cautious(modes, scores, 1.0), modes)


def test_cautious_is_for_a_trained_policy_with_a_ratio(tiny_checkpoint):
    from mimic_core.errors import ConfigError

    assert make_policy(tiny_checkpoint, caution=0.3).caution == 0.3
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ConfigError, match="--cautious must be a score ratio"):
            make_policy(tiny_checkpoint, caution=bad)
    with pytest.raises(ConfigError, match="for a trained policy"):
        make_policy("cv", caution=0.5)


def test_speed_from_a_shorter_head_retimes_every_mode(tiny_checkpoint):
    """The same inputs give the same scores; the modes are the plain policy's, re-timed to the S head's best
    anchor; a head the model has not, or a built-in policy, is refused."""
    from mimic_core.errors import ConfigError
    from mimic_core.eval.closed_loop.policies import retime

    torch.set_num_threads(1)
    plain, paced = make_policy(tiny_checkpoint), make_policy(tiny_checkpoint, speed_head="S")
    rng = np.random.default_rng(0)
    size = plain.image_size
    camera = RobotCamera((64, 36)).vector
    for k in range(3):  # a few steps, so the history is the stream's own
        image = rng.integers(0, 255, (3, size, size), dtype=np.uint8)
        ego = np.array([0.8, 0.05, 0.16 * k, 0.0, 0.0])
        goal = np.array([6.0, 1.0, 0.0])
        a, sa = plain.step(image, int(k * 2e8), ego, goal, camera)
        b, sb = paced.step(image, int(k * 2e8), ego, goal, camera)
    out = paced.stream.last_output.last
    pace = out.trajs["S"][0, int(out.scores["S"][0].argmax())].numpy()
    assert np.allclose(sa, sb) and np.allclose(b, np.stack([retime(m, pace) for m in a]), atol=1e-6)
    with pytest.raises(ConfigError, match="no head 'L'"):
        make_policy(tiny_checkpoint, speed_head="L")
    with pytest.raises(ConfigError, match="for a trained policy"):
        make_policy("goal-line", speed_head="S")
