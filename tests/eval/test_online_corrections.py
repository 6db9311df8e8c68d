"""Online corrections: the privileged expert, the relabelled drives and the samples training reads.

The expert is tested on real seeded routes with their people (no rendering);
the collection drives the tiny random model at 64x36 over one short route.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from mimic_core.eval.closed_loop import make_policy, make_route, run_route
from mimic_core.eval.closed_loop.expert import LABEL_STEPS, ExpertDriver
from mimic_core.eval.closed_loop.metrics import summarize
from mimic_core.eval.closed_loop.suite import suite_route
from mimic_core.eval.closed_loop.vehicle import RobotState
from mimic_core.sim.scene import Pedestrian


def test_expert_reaches_the_goals_the_blind_oracle_loses_to_crossing_people():
    """Short routes of a seed with people: the oracle (blind to people) is hit by crossers on some; the
    expert, yielding to them, reaches every goal without hitting anyone."""
    routes = [suite_route(7, i, "short", pedestrians=True) for i in range(8)]
    crossers = [r for r in routes if r.crossing_pedestrians]
    assert len(crossers) >= 2
    oracle = [run_route(make_policy("oracle"), r) for r in routes]
    expert = [run_route(make_policy("expert"), r) for r in routes]
    assert sum(r.outcome == "collision" for r in oracle) >= 1
    assert all(r.outcome == "reached" for r in expert), [(r.outcome, r.detail) for r in expert]
    s = summarize(expert)
    assert s["pedestrians_met"] >= 2 and s["pedestrian_avoidance"] == 1.0


def test_expert_stops_short_of_someone_standing_in_the_way():
    r = make_route(0, 1, "short")
    i = len(r.path.xy) // 2
    r.scene.pedestrians = [Pedestrian(path=[r.path.xy[i]], speed=0.0, phase=0.0, kind="standing")]
    res = run_route(make_policy("expert"), r)
    assert res.outcome == "stalled"  # it waits for them, as long as they stand there
    expert = ExpertDriver(r)
    st = RobotState(*r.path.xy[i - 40], float(r.path.yaw[i - 40]), v=1.2)  # 4 m before them
    label = expert.label(st, int(r.scene.t0_ns))
    assert expert.last_yield and float(np.linalg.norm(label[-1, :2])) < 3.0
    expert.label(RobotState(*r.path.xy[i + 20], float(r.path.yaw[i + 20]), v=1.2), int(r.scene.t0_ns))
    assert not expert.last_yield  # past them: nobody ahead
    x, y = res.poses[-1, 1:3]
    gap = math.hypot(x - r.path.xy[i, 0], y - r.path.xy[i, 1])
    assert 0.7 < gap < 2.5


def test_label_from_a_drifted_state_leads_back_to_the_safe_path():
    r = make_route(0, 2, "short")
    i = 40  # 4 m along the route
    x, y = r.path.xy[i]
    yaw = float(r.path.yaw[i])
    nx, ny = -math.sin(yaw), math.cos(yaw)
    st = RobotState(x + 0.6 * nx, y + 0.6 * ny, yaw + 0.2, v=1.0, w=0.0)
    label = ExpertDriver(r).label(st, int(r.scene.t0_ns))
    assert label.shape == (LABEL_STEPS, 3) and label.dtype == np.float32
    c, s = math.cos(st.yaw), math.sin(st.yaw)
    world = np.stack([st.x + c * label[:, 0] - s * label[:, 1], st.y + s * label[:, 0] + c * label[:, 1]], 1)
    offset = [float(np.min(np.linalg.norm(r.path.xy - p, axis=1))) for p in world]
    assert offset[-1] < 0.1 and offset[4] < 0.6  # back on the path, already closer after 1 s
    step = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], label[:, :2]]), axis=0), axis=1)
    assert np.all(step <= 1.6 * 0.2 + 1e-3)  # the robot's speed limit
    assert float(np.sum(step)) > 6.0  # it drives on at about the cruise speed


def _along_path(r, i: int, ahead: float, side: float) -> np.ndarray:
    """The world point ``ahead`` m along the route's path from point ``i`` and ``side`` m to its left."""
    j = int(np.searchsorted(r.path.s, r.path.s[i] + ahead))
    yaw = float(r.path.yaw[j])
    return r.path.xy[j] + side * np.array([-math.sin(yaw), math.cos(yaw)])


def _capped(r, foresight: str, st: RobotState) -> bool:
    """Whether the expert of that foresight slows below its cruise speed at ``st`` at the scene's start."""
    expert = ExpertDriver(r, foresight=foresight)
    expert.plan(st, int(r.scene.t0_ns))
    return expert.last_cap < expert.speed


def test_the_observed_expert_yields_on_how_people_move_now_not_on_their_future():
    """Someone walking along the yard side, 1.8 m off the path, who will turn across it in 1.5 s: the
    truth expert slows already, the observed one (seeing a person walking parallel) does not; once they
    walk towards the path, both do."""
    r = make_route(0, 1, "short")
    i = 30
    st = RobotState(*r.path.xy[i], float(r.path.yaw[i]), v=1.2)
    turn, curb = _along_path(r, i, 3.5, 1.8), _along_path(r, i, 3.5, -1.6)
    start = turn - 1.5 * 1.2 * np.array([math.cos(r.path.yaw[i]), math.sin(r.path.yaw[i])])
    r.scene.pedestrians = [Pedestrian(path=[start, turn, curb], speed=1.2, phase=0.0, kind="across")]
    assert _capped(r, "truth", st) and not _capped(r, "observed", st)
    r.scene.pedestrians = [Pedestrian(path=[start, turn, curb], speed=1.2, phase=1.5 * 1.2 + 0.3, kind="across")]
    assert _capped(r, "truth", st) and _capped(r, "observed", st)


def test_the_observed_expert_reckons_with_someone_turning_back():
    """Someone who has just crossed the path 3 m ahead and walks on away from it, never to return: the
    truth expert goes on, the observed one (who cannot know they will not come back) slows."""
    r = make_route(0, 1, "short")
    i = 30
    st = RobotState(*r.path.xy[i], float(r.path.yaw[i]), v=1.2)
    near, far = _along_path(r, i, 3.0, -0.7), _along_path(r, i, 3.0, -30.0)
    r.scene.pedestrians = [Pedestrian(path=[near, far], speed=1.2, phase=0.0, kind="across")]
    assert not _capped(r, "truth", st) and _capped(r, "observed", st)


def test_a_standing_robot_with_observed_foresight_does_not_set_off_into_someone_close_ahead():
    """Someone crossing 0.5 m in front of a robot at rest: the truth expert goes on (out of the way of a
    person who would walk into its side, as a moving robot can), the observed one at rest waits."""
    r = make_route(0, 1, "short")
    i = 30
    a, b = _along_path(r, i, 0.5, 1.0), _along_path(r, i, 0.5, -1.0)
    r.scene.pedestrians = [Pedestrian(path=[a, b], speed=1.0, phase=1.0, kind="across")]
    at_rest = RobotState(*r.path.xy[i], float(r.path.yaw[i]), v=0.0)
    assert not _capped(r, "truth", at_rest) and _capped(r, "observed", at_rest)
    moving = RobotState(*r.path.xy[i], float(r.path.yaw[i]), v=1.0)
    assert not _capped(r, "observed", moving)


def test_the_observed_expert_reaches_the_goals_of_seeded_routes_with_crossing_people():
    routes = [suite_route(7, i, "short", pedestrians=True) for i in range(8)]
    results = [run_route(make_policy("expert-observed"), r) for r in routes]
    assert sum(r.outcome == "reached" for r in results) >= 7, [(r.outcome, r.detail) for r in results]
    assert summarize(results)["pedestrians_met"] >= 2


def test_an_unknown_foresight_is_refused():
    from mimic_core.errors import ConfigError
    from mimic_core.eval.closed_loop.online import CollectConfig

    with pytest.raises(ConfigError, match="foresight"):
        ExpertDriver(make_route(0, 1, "short"), foresight="psychic")
    with pytest.raises(ConfigError, match="foresight"):
        CollectConfig(expert_foresight="psychic")
    assert "expert_foresight" not in CollectConfig().to_dict()  # collections made before it are reused
    assert CollectConfig(expert_foresight="observed").to_dict()["expert_foresight"] == "observed"


def test_a_higher_crossing_share_adds_crossers_and_keeps_the_default_worlds_ones():
    from mimic_core.errors import ConfigError
    from mimic_core.eval.closed_loop.online import CollectConfig

    half = [suite_route(500, i, "short", pedestrians=True) for i in range(12)]
    every = [suite_route(500, i, "short", pedestrians=True, crossing_share=1.0) for i in range(12)]
    none = [suite_route(500, i, "short", pedestrians=True, crossing_share=0.0) for i in range(12)]
    assert sum(len(r.crossing_pedestrians) for r in none) == 0
    assert sum(len(r.crossing_pedestrians) for r in every) > sum(len(r.crossing_pedestrians) for r in half) > 0
    for a, b in zip(half, every):
        if a.crossing_pedestrians:  # the default world's people are all still there, on the same paths
            assert a.crossing_pedestrians == b.crossing_pedestrians
            assert len(a.scene.pedestrians) == len(b.scene.pedestrians)
            for p, q in zip(a.scene.pedestrians, b.scene.pedestrians):
                assert np.array_equal(p.path, q.path) and p.phase == q.phase
    with pytest.raises(ConfigError, match="crossing share"):
        CollectConfig(crossing_share=1.5)
    assert "crossing_share" not in CollectConfig().to_dict()  # collections made before it are reused
    assert CollectConfig(crossing_share=1.0).to_dict()["crossing_share"] == 1.0


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400)).eval()
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "step_000001", policy, extra={"step": 1})


@pytest.fixture(scope="module")
def collected(tiny_checkpoint, tmp_path_factory):
    from mimic_core.eval.closed_loop.online import CollectConfig, collect_online

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("online")
    doc = collect_online(tiny_checkpoint, out, CollectConfig(routes=1, seed=3, size=(64, 36)))
    return out, doc


def test_collect_online_writes_the_policys_states_with_the_experts_labels(collected):
    from mimic_core.eval.closed_loop.runner import goal_in_ego
    from mimic_core.train.online import OnlineSamples

    out, doc = collected
    assert json.loads((out / "collect.json").read_text()) == doc
    assert doc["privileged"] and doc["samples"] > 10 and doc["settings"]["seed"] == 3
    with np.load(out / "drives" / "route_000.npz") as z:
        ego, goal, fut, seg = z["ego"], z["goal"], z["future"], z["segment"]
    assert fut.shape == (doc["samples"], 40, 3) and ego.shape == (doc["samples"], 5)
    route = suite_route(3, 0, "short", pedestrians=True)
    # the label of a step is the expert's drive from the robot's state at that step
    k = len(ego) // 2
    v, w, x, y, yaw = ego[k]
    t_ns = int(np.load(out / "drives" / "route_000.npz")["t_ns"][k])
    expert = ExpertDriver(route)
    again = expert.label(RobotState(x, y, yaw, v, w), t_ns)
    assert np.allclose(fut[k], again, atol=1e-5)
    with np.load(out / "drives" / "route_000.npz") as z:
        assert bool(z["yielding"][k]) == expert.last_yield
    # the goal the policy was handed is the route's waypoint seen from that state
    d = goal[k, 0]
    assert any(np.allclose(goal_in_ego(RobotState(x, y, yaw), wp), goal[k], atol=1e-4) for wp in route.waypoints), d
    # a random tiny policy fails: interventions start new segments, and every route ends reached or timed out
    assert doc["routes"][0]["interventions"] == seg.max()
    samples = OnlineSamples(out, history=4, image_size=64, future=40)
    assert len(samples) == doc["samples"]
    a = samples.arrays(0)
    assert a["ego"].shape == (4, 4) and np.all(a["frame_dt"] == 0.0)  # the first step: its own frame repeated
    assert samples.views(0).shape == (4, 64, 64, 3)
    # a step with three earlier steps of its own segment: its history is those four, 0.2 s apart
    full = next(k for k in range(3, len(seg)) if len(set(seg[k - 3 : k + 1])) == 1)
    a = samples.arrays(full)
    assert np.allclose(a["frame_dt"], [-0.6, -0.4, -0.2, 0.0], atol=1e-6)
    assert np.allclose(a["ego"][-1, 2:], 0.0) and not np.allclose(a["ego"][0, 2:], 0.0)
    # a segment's first sample does not reach into the segment before it
    starts = np.flatnonzero(np.diff(seg)) + 1
    for s in starts:
        assert np.all(samples.arrays(int(s))["frame_dt"] == 0.0)
    assert samples.meta(0)["subset"] == "online"


def test_with_expert_yields_the_expert_drives_exactly_the_steps_where_it_yields(tiny_checkpoint):
    """Someone standing on the path 3 m ahead: the expert yields from the first step, so with
    ``expert_yields`` it drives those steps (the robot follows its label and waits) and the policy the
    others; without it the expert drives none."""
    from mimic_core.eval.closed_loop.online import RelabellingPolicy
    from mimic_core.eval.closed_loop.runner import RobotCamera

    torch.set_num_threads(1)
    r = make_route(0, 1, "short")
    i = 30
    r.scene.pedestrians = [Pedestrian(path=[r.path.xy[i]], speed=0.0, phase=0.0, kind="standing")]
    steps = {}
    for gated in (False, True):
        wrapper = RelabellingPolicy(make_policy(tiny_checkpoint), expert_yields=gated)
        res = run_route(wrapper, r, camera=RobotCamera((64, 36)), interventions=False)
        steps[gated] = wrapper.steps
        drove = [s["expert_drove"] for s in wrapper.steps]
        yielding = [s["yielding"] for s in wrapper.steps]
        assert yielding[0]
        assert drove == (yielding if gated else [False] * len(drove))
    # waiting for them: the robot stands still short of the person, never reaching or hitting them
    assert res.outcome == "stalled" and res.person_collisions == 0
    assert sum(s["yielding"] for s in steps[True]) >= 5


def test_training_mixes_online_samples_and_starts_from_a_run(collected, two_log_catalog, tmp_path):
    sim_catalog = two_log_catalog
    from mimic_core.train.data import DataConfig, PolicyDataset, StepSampler
    from mimic_core.train.loop import TrainConfig, latest_checkpoint, train

    out, doc = collected
    cfg = DataConfig.for_model(4, 64, online_ratio=0.25)
    ds = PolicyDataset(sim_catalog, "train", cfg, online=out)
    assert ds.n_online == doc["samples"] and len(ds) == ds.n_regular + ds.n_online
    sampler = StepSampler(ds.n_regular, 0, 8, n_online=ds.n_online, online_ratio=0.25, seed=0)
    batch = sampler.batch(3)
    online = [i for i, _ in batch if i >= ds.n_regular]
    assert len(online) == 2
    item = ds[online[0]]
    assert item["images"].shape == (4, 3, 64, 64) and item["meta"]["subset"] == "online"
    # without online samples the batches are those a run always had
    plain = StepSampler(ds.n_regular, 0, 8, seed=0).batch(3)
    assert plain == StepSampler(ds.n_regular, 0, 8, n_online=0, online_ratio=0.25, seed=0).batch(3)

    first = TrainConfig(
        catalog=str(sim_catalog),
        out=str(tmp_path / "base"),
        preset="tiny",
        max_steps=2,
        eval_interval=2,
        ckpt_interval=2,
        threads=1,
    )
    train(first)
    tuned = TrainConfig(
        catalog=str(sim_catalog),
        out=str(tmp_path / "tuned"),
        preset="tiny",
        max_steps=2,
        eval_interval=2,
        ckpt_interval=2,
        threads=1,
        online=str(out),
        online_ratio=0.5,
        yield_weight_max=3.0,
        init_from=str(tmp_path / "base"),
    )
    res = train(tuned)
    assert res.step == 2
    record = json.loads((tmp_path / "tuned" / "run.json").read_text())
    assert record["train_data"]["online"]["samples"] == doc["samples"]
    from mimic_core.model.checkpoint import load_checkpoint

    extra = load_checkpoint(latest_checkpoint(tmp_path / "tuned"))[2]
    assert record["train_config"]["yield_weight_max"] == extra["data_config"]["yield_weight_max"] == 3.0
    from safetensors.torch import load_file

    a = load_file(str(latest_checkpoint(tmp_path / "base") / "anchors.safetensors"))
    b = load_file(str(latest_checkpoint(tmp_path / "tuned") / "anchors.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)  # the anchors of the run it started from


def test_online_features_give_the_outputs_of_the_images(collected, two_log_catalog):
    """With a frozen backbone the online samples train on cached outputs, as the recorded frames do."""
    from mimic_core.model import MimicPolicy, preset
    from mimic_core.model.synthetic import synthetic_anchors
    from mimic_core.train.data import DataConfig, PolicyDataset, collate
    from mimic_core.train.errors import DataError
    from mimic_core.train.feature_cache import ensure_online_features
    from mimic_core.train.loop import attach_backbone_features, init_weights

    out, _doc = collected
    mcfg = preset("tiny").replace(freeze_backbone=True)
    torch.manual_seed(0)
    policy = MimicPolicy(mcfg, synthetic_anchors(mcfg)).eval()
    cfg = DataConfig.for_model(4, 64, online_ratio=0.5)
    images = PolicyDataset(two_log_catalog, "train", cfg, online=out)
    feats = PolicyDataset(two_log_catalog, "train", cfg, online=out)
    with pytest.raises(DataError, match="online samples' features"):
        feats.attach_features({name: None for name in feats.logs})
    attach_backbone_features(policy, [feats])
    idx = [feats.n_regular + j for j in (0, 3, 7)]
    got, want = [feats[i] for i in idx], [images[i] for i in idx]
    assert "images" not in got[0] and got[0]["backbone_global"].shape[0] == 4

    def outputs(items):
        with torch.no_grad():
            return policy(collate(items)[0]).last.trajs["L"]

    torch.testing.assert_close(outputs(got), outputs(want), atol=1e-5, rtol=1e-5)
    sides, built = ensure_online_features(feats, policy)
    assert not built and [s.parent for s in sides] == [feats.cache_dir]
    # a run started from a checkpoint has its weights
    fresh = MimicPolicy(preset("tiny"), synthetic_anchors(preset("tiny"), seed=1))
    with torch.no_grad():
        for p in fresh.parameters():
            p.add_(1.0)
    from mimic_core.model.checkpoint import save_checkpoint

    ckpt = save_checkpoint(out.parent / "init_ckpt", policy, extra={"step": 1})
    init_weights(fresh, ckpt)
    for (k, a), b in zip(policy.state_dict().items(), fresh.state_dict().values()):
        assert torch.equal(a, b), k


def test_each_collect_online_folder_has_its_own_feature_cache(collected, two_log_catalog, tmp_path):
    """A DAgger round adds a folder: its features are computed, the earlier rounds' are reused, and a
    sample of the new folder gets the features of its own frames."""
    import shutil

    import polars as pl

    from mimic_core.model import MimicPolicy, preset
    from mimic_core.model.synthetic import synthetic_anchors
    from mimic_core.train.data import DataConfig, PolicyDataset, collate
    from mimic_core.train.feature_cache import ensure_online_features
    from mimic_core.train.loop import attach_backbone_features

    out, _doc = collected
    later = tmp_path / "round2"
    shutil.copytree(out, later)
    idx = pl.read_parquet(later / "index.parquet")
    idx.head(idx.height // 2).write_parquet(later / "index.parquet")  # the first half of the drives
    mcfg = preset("tiny").replace(freeze_backbone=True)
    torch.manual_seed(0)
    policy = MimicPolicy(mcfg, synthetic_anchors(mcfg)).eval()
    cfg = DataConfig.for_model(4, 64, online_ratio=0.5)
    first = PolicyDataset(two_log_catalog, "train", cfg, online=out)
    (side_a,), _ = ensure_online_features(first, policy)
    before = side_a.stat().st_mtime_ns
    both = PolicyDataset(two_log_catalog, "train", cfg, online=[out, later])
    sides, built = ensure_online_features(both, policy)
    assert built and sides[0] == side_a and side_a.stat().st_mtime_ns == before and sides[1] != side_a
    assert ensure_online_features(both, policy)[1] is False
    images = PolicyDataset(two_log_catalog, "train", cfg, online=[out, later])
    attach_backbone_features(policy, [both])  # the log frames' features too; the online ones reused
    assert both.online is not None and both.online.folder_of(len(both.online) - 1) == 1
    picks = [both.n_regular + j for j in (0, len(both.online) - 3, len(both.online) - 1)]

    def outputs(items):
        with torch.no_grad():
            return policy(collate(items)[0]).last.trajs["L"]

    torch.testing.assert_close(
        outputs([both[i] for i in picks]), outputs([images[i] for i in picks]), atol=1e-5, rtol=1e-5
    )


def test_yielding_samples_are_a_class_of_their_own_and_balanced(collected, tmp_path):
    """The samples whose label slows for someone are behaviour ``yield``, weighted up to balance the
    others (capped); without balancing every sample weighs 1."""
    import shutil

    import polars as pl

    from mimic_core.train.online import YIELD_WEIGHT_MAX, OnlineSamples

    out, doc = collected
    copy = tmp_path / "online"
    shutil.copytree(out, copy)
    idx = pl.read_parquet(copy / "index.parquet")
    n = idx.height
    flags = np.zeros(n, bool)
    flags[: max(1, n // 4)] = True  # a quarter yielding: weight 3 balances them
    idx.with_columns(pl.Series("yielding", flags)).write_parquet(copy / "index.parquet")
    s = OnlineSamples(copy, history=4, image_size=64, future=40)
    w = np.array([s.arrays(j)["weight"] for j in range(n)])
    share = flags.mean()
    assert np.allclose(w[flags], min(YIELD_WEIGHT_MAX, (1 - share) / share)) and np.all(w[~flags] == 1.0)
    assert s.meta(0)["behavior"] == "yield" and s.meta(n - 1)["behavior"] == "online"
    flat = OnlineSamples(copy, history=4, image_size=64, future=40, balance=False)
    assert all(flat.arrays(j)["weight"] == 1.0 for j in range(n))
    capped = OnlineSamples(copy, history=4, image_size=64, future=40, yield_weight_max=1.5)
    assert np.allclose([capped.arrays(j)["weight"] for j in np.flatnonzero(flags)], min(1.5, (1 - share) / share))


def test_a_yield_weight_cap_below_one_is_refused():
    """A yielding sample weighing less than another would undo the balancing: refused with its name."""
    from mimic_core.errors import ConfigError
    from mimic_core.train.config import TrainConfig

    with pytest.raises(ConfigError, match="yield_weight_max"):
        TrainConfig(catalog="c", out="o", yield_weight_max=0.5)


def test_the_yield_probe_replays_every_step_with_the_experts_label(collected, tiny_checkpoint):
    """Each step of a drive is replayed once, in order, its label's distances those of the drive's file,
    and the modes' distances are the policy's own (the best mode the controller's choice)."""
    from mimic_core.eval.yield_probe import AT_1S, AT_2S, COLUMNS, replay_drives, summarize_stops

    out, _doc = collected
    z = np.load(out / "drives" / "route_000.npz")
    rows = replay_drives(tiny_checkpoint, out, only_yielding_routes=False)
    assert [r["step"] for r in rows] == list(range(len(z["t_ns"]))) and set(rows[0]) == set(COLUMNS)
    lab = z["future"]
    assert [r["label_2s"] for r in rows] == pytest.approx(np.hypot(lab[:, AT_2S, 0], lab[:, AT_2S, 1]).tolist())
    assert [r["label_1s"] for r in rows] == pytest.approx(np.hypot(lab[:, AT_1S, 0], lab[:, AT_1S, 1]).tolist())
    assert all(r["slowest_2s"] <= r["best_2s"] + 1e-9 and 0 <= r["best_score"] <= 1 for r in rows)
    assert all(r["head_I_1s"] is not None for r in rows)
    s = summarize_stops(rows, stop_m=1e9)  # every step "stops": the counts are the rows'
    assert s["stops"] == len(rows) and s["best_stops"] == s["any_stops"] == len(rows)
    if not z["yielding"].any():
        assert replay_drives(tiny_checkpoint, out) == []  # no one to yield to: nothing replayed


def test_the_yield_probe_summary_tells_scores_from_learning():
    from mimic_core.errors import ConfigError
    from mimic_core.eval.yield_probe import reading, summarize_stops

    def row(label, best, slowest):
        return {
            "yielding": True,
            "label_1s": label / 2,
            "label_2s": label,
            "best_1s": best / 2,
            "best_2s": best,
            "slowest_2s": slowest,
            "best_score": 0.5,
            "slowest_score": 0.1,
            "head_I_1s": 0.3,
            "head_S_1s": 0.3,
            "head_M_1s": 0.3,
        }

    scored_low = [row(0.2, 2.0, 0.3)] * 4 + [row(2.0, 2.0, 2.0)] * 3
    s = summarize_stops(scored_low)
    assert (s["steps"], s["stops"], s["best_stops"], s["any_stops"]) == (7, 4, 0, 4)
    assert s["at_stops"]["label_1s"] == pytest.approx(0.1) and s["elsewhere"]["best_1s"] == pytest.approx(1.0)
    assert "scored below another" in reading(s)
    assert "has not learned" in reading(summarize_stops([row(0.2, 2.0, 2.0)] * 4))
    assert "stops where the expert does" in reading(summarize_stops([row(0.2, 0.3, 0.3)] * 4))
    assert "never stops" in reading(summarize_stops([row(2.0, 2.0, 2.0)]))
    with pytest.raises(ConfigError, match="stop distance"):
        summarize_stops([], stop_m=0)


def test_a_frozen_history_changes_only_what_the_earlier_frames_showed(collected, tiny_checkpoint):
    """With every history frame showing the current image, a segment's first step (whose history is that
    frame repeated anyway) answers as before; later steps see no motion and may answer otherwise."""
    from mimic_core.eval.yield_probe import replay_drives

    out, _doc = collected
    plain = replay_drives(tiny_checkpoint, out, only_yielding_routes=False)
    frozen = replay_drives(tiny_checkpoint, out, only_yielding_routes=False, frozen_history=True)
    assert [r["step"] for r in frozen] == [r["step"] for r in plain]
    assert [r["label_2s"] for r in frozen] == [r["label_2s"] for r in plain]
    assert frozen[0]["best_2s"] == pytest.approx(plain[0]["best_2s"], abs=1e-6)
    assert any(abs(a["best_2s"] - b["best_2s"]) > 1e-6 for a, b in zip(plain[8:], frozen[8:]))
