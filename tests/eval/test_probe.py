"""The goal-sensitivity probe (mimic_core.eval.probe) on a tiny simulated log and a random tiny-preset policy."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import torch

from mimic_core.errors import FrameIndexError, MimicError
from mimic_core.eval.probe import (
    ProbeFrameError,
    best_mode,
    fit_stats,
    frame_inputs,
    goal_sweep,
    goal_vector,
    mode_bearings,
    reading,
    run_goals,
    sweep_bearings,
)

FRAME = 40  # 2 s into a 20 Hz log: more than the tiny model's 0.6 s of history


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def probe_files(tmp_path_factory):
    """(log, catalog, checkpoint): 3 s simulated at 64x36 with the quirks off, its catalog beside it, and a
    randomly initialised tiny-preset policy saved as a checkpoint."""
    from mimic_core.curation import curate
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    d = tmp_path_factory.mktemp("probe")
    quiet = QuirkConfig.clean()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = simulate_log(d / "log_000.mcap", SimConfig(seconds=3.0, seed=0, width=64, height=36, quirks=quiet)).path
        catalog = curate([log], d / "catalog.parquet").catalog
    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400), load_pretrained=False).eval()
    return log, catalog, save_checkpoint(d / "ckpt", policy)


@pytest.fixture(scope="module")
def sweep(probe_files):
    log, catalog, ckpt = probe_files
    return goal_sweep(ckpt, log, FRAME, catalog=catalog)


def test_bearings_and_goal_vectors():
    b = sweep_bearings()
    assert len(b) == 25 and b[0] == -180.0 and b[-1] == 180.0 and 0.0 in b
    assert sweep_bearings(90) == (-180.0, -90.0, 0.0, 90.0, 180.0)
    assert len(sweep_bearings(7)) == 52  # 360 / 7 is not whole: up to 177
    np.testing.assert_allclose(goal_vector(6.0, 90.0), [6.0, 0.0, 1.0], atol=1e-7)  # + = left
    np.testing.assert_allclose(goal_vector(3.0, -45.0), [3.0, math.sqrt(0.5), -math.sqrt(0.5)], atol=1e-6)
    with pytest.raises(MimicError, match="bearing step"):
        sweep_bearings(0)


def test_mode_bearings_of_simple_paths():
    t = np.arange(1, 41) * 0.2
    straight = np.stack([t, 0 * t, 0 * t], -1)
    assert mode_bearings(straight)["endpoint_bearing_deg"] == pytest.approx(0.0)
    # a left quarter circle of radius 4 m: ends 45 deg left of ahead; at 2 m of path the chord is ~14 deg left
    a = np.linspace(0, math.pi / 2, 41)[1:]
    arc = np.stack([4 * np.sin(a), 4 * (1 - np.cos(a)), a], -1)
    b = mode_bearings(arc)
    assert b["endpoint_bearing_deg"] == pytest.approx(45.0, abs=1e-6)
    assert b["bearing_2m_deg"] == pytest.approx(math.degrees(0.25), abs=0.2)
    assert b["path_length_m"] == pytest.approx(2 * math.pi, abs=0.01)
    stopped = np.zeros((40, 3))
    assert mode_bearings(stopped) == {"endpoint_bearing_deg": None, "bearing_2m_deg": None, "path_length_m": 0.0}
    assert best_mode([0.2, 0.7, 0.7]) == 1


def test_fit_of_a_goal_follower_and_of_a_goal_ignorer():
    goal = list(sweep_bearings(15))
    follow = fit_stats(goal, [max(-100.0, min(100.0, g)) for g in goal])
    assert follow["slope"] == pytest.approx(1.0) and follow["corr"] == pytest.approx(1.0)
    assert follow["mae_front_deg"] == 0.0 and follow["n_front"] == 13 and reading(follow) == "follows its goal"
    flat = fit_stats(goal, [3.0] * len(goal))
    assert flat["slope"] == pytest.approx(0.0) and flat["corr"] is None and reading(flat) == "ignores its goal"
    # the error is wrapped: a mode at -179 for a goal at +180 is 1 deg off
    assert fit_stats([180.0], [-179.0])["mae_deg"] == pytest.approx(1.0)
    assert reading(fit_stats(goal, [None] * len(goal))).startswith("no fit")


def test_goal_sweep_result(sweep, probe_files):
    log, _catalog, ckpt = probe_files
    r = sweep
    json.dumps(r, allow_nan=False)  # JSON-ready as is
    assert r["probe"] == "goal_sweep" and r["frame"] == FRAME and r["log"] == str(log)
    st = r["settings"]
    assert st["bearings_deg"] == list(sweep_bearings()) and st["distances_m"] == [3.0, 6.0, 12.0]
    assert st["history"] == 4 and st["final_modes"] == 6 and st["future_steps"] == 40
    assert len(r["sweep"]) == 3 * 25
    assert [(s["distance_m"], s["bearing_deg"]) for s in r["sweep"][:2]] == [(3.0, -180.0), (3.0, -165.0)]
    for s in r["sweep"]:
        assert len(s["modes"]) == 6
        assert all(np.asarray(m["traj"]).shape == (40, 3) for m in s["modes"])
        assert s["best"] == best_mode([m["score"] for m in s["modes"]])
        assert s["best_endpoint_bearing_deg"] == s["modes"][s["best"]]["endpoint_bearing_deg"]
        np.testing.assert_allclose(s["goal"], goal_vector(s["distance_m"], s["bearing_deg"]), atol=1e-6)
        for m in s["modes"]:
            end = m["traj"][-1]
            assert m["endpoint"] == end[:2]
            want = math.degrees(math.atan2(end[1], end[0]))
            assert m["endpoint_bearing_deg"] == pytest.approx(want, abs=0.2)  # want is from mm-rounded points
    assert r["inputs"]["history_frames"][-1] == FRAME and len(r["inputs"]["history_frames"]) == 4
    assert r["inputs"]["frame_dt_s"] == [-0.6, -0.4, -0.2, 0.0]
    # the reference without a goal (the mask embedding) is there, in the same form
    assert r["masked"] is not None and len(r["masked"]["modes"]) == 6
    assert r["summary"]["masked_best_endpoint_bearing_deg"] == r["masked"]["best_endpoint_bearing_deg"]
    per = r["summary"]["per_distance"]
    assert [p["distance_m"] for p in per] == [3.0, 6.0, 12.0]
    assert all(p["endpoint"]["n_front"] == 13 and p["reading"] for p in per)
    # the frame is a catalog row: its own goal was run too
    a = r["actual_goal"]
    assert a is not None and a["finite"] and len(a["modes"]) == 6
    assert a["bearing_deg"] == pytest.approx(math.degrees(math.atan2(a["goal"][2], a["goal"][1])), abs=1e-3)


def test_the_masked_goal_and_the_goals_change_the_modes(probe_files):
    """On the raw outputs (the JSON rounds): the mask embedding is not any goal, and goals differ from each other."""
    from mimic_core.model import load_checkpoint

    log, _catalog, ckpt = probe_files
    policy, _a, _e = load_checkpoint(ckpt)
    inputs = frame_inputs(log, FRAME, history=4, image_size=64)
    goals = np.stack([goal_vector(6.0, -90.0), goal_vector(6.0, 90.0), goal_vector(6.0, 0.0)])
    trajs, scores = run_goals(policy, inputs, goals, masked=[False, False, True])
    assert trajs.shape == (3, 6, 40, 3) and scores.shape == (3, 6)
    assert np.abs(trajs[0] - trajs[1]).max() > 1e-6
    assert np.abs(trajs[2] - trajs[0]).max() > 1e-6 and np.abs(trajs[2] - trajs[1]).max() > 1e-6


def test_decoding_many_goals_over_one_encoding_is_the_full_forward(probe_files):
    """The probe encodes the history once and decodes each goal: the same modes as the model's forward
    (what `mimic serve`'s what-if and `mimic predict` run), masked or not."""
    from mimic_core.model import load_checkpoint
    from mimic_core.model.encoder import goal_index

    log, _catalog, ckpt = probe_files
    policy, _a, _e = load_checkpoint(ckpt)
    inputs = frame_inputs(log, FRAME, history=4, image_size=64)
    goal = goal_vector(12.0, 30.0)
    trajs, scores = run_goals(policy, inputs, np.stack([goal, goal]), masked=[False, True])
    batch = {k: torch.from_numpy(np.ascontiguousarray(v)[None]) for k, v in inputs.batch(goal).items()}
    mask = torch.zeros((1, policy.config.context_tokens), dtype=torch.bool)
    mask[0, goal_index(policy.config)] = True
    with torch.no_grad():
        for j, tm in enumerate((None, mask)):
            t, s, _ = policy.final_modes(policy(batch, mask_tokens=False, all_layers=False, token_mask=tm))
            np.testing.assert_allclose(trajs[j], t[0].numpy(), atol=1e-5)
            np.testing.assert_allclose(scores[j], s[0].numpy(), atol=1e-6)


def test_frame_inputs_are_the_training_samples(probe_files, tmp_path):
    """For catalog rows, the probe's inputs are the dataset's items (images, frame times, ego, camera)."""
    from mimic_core.train.data import DataConfig, PolicyDataset

    log, catalog, _ckpt = probe_files
    ds = PolicyDataset(catalog, "train", DataConfig.for_model(4, 64), cache_dir=tmp_path / "cache", keep_only=False)
    checked = 0
    for i in range(0, ds.n_regular, 5):
        item = ds[i]
        f = item["meta"]["frame"]
        if item["meta"]["t_ns"] - (ds.logs[log.name].frame_t_ns[0]) < 6e8:
            continue  # too little history for the probe (the dataset repeats its oldest frame)
        fi = frame_inputs(log, f, history=4, image_size=64, catalog=catalog)
        for k in ("images", "frame_dt", "ego", "camera"):
            assert fi.arrays[k].dtype == item[k].dtype and fi.arrays[k].shape == item[k].shape, k
            np.testing.assert_allclose(fi.arrays[k].astype(float), item[k].astype(float), atol=1e-5, err_msg=k)
        checked += 1
    assert checked >= 2


@pytest.mark.parametrize(
    "frame, words",
    [(3, "of history, the policy needs 0.6 s (frame 12 or later)"), (-1, "out of range"), (10_000, "out of range")],
)
def test_a_bad_frame_is_a_one_line_error_naming_log_and_frame(probe_files, frame, words):
    log, _catalog, ckpt = probe_files
    with pytest.raises(ProbeFrameError) as e:
        goal_sweep(ckpt, log, frame, bearings_deg=[0.0], distances_m=[3.0])
    msg = str(e.value)
    assert isinstance(e.value, MimicError) and isinstance(e.value, FrameIndexError)
    assert msg.startswith(f"{log}: frame {frame} ") and words in msg and "\n" not in msg


def test_bad_sweeps_are_config_errors(probe_files):
    log, _catalog, ckpt = probe_files
    for kw in (
        {"distances_m": [0.0]},
        {"distances_m": [3.0, 3.0]},
        {"bearings_deg": [float("nan")]},
        {"bearings_deg": []},
    ):
        with pytest.raises(MimicError, match="goal sweep"):
            goal_sweep(ckpt, log, FRAME, **kw)


def test_a_regression_baseline_has_no_masked_reference(probe_files, tmp_path):
    from mimic_core.model import PRESETS
    from mimic_core.model.build import build_policy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    log, _catalog, _ckpt = probe_files
    cfg = PRESETS["tiny"].replace(architecture="vint")
    torch.manual_seed(0)
    ckpt = save_checkpoint(
        tmp_path / "vint", build_policy(cfg, synthetic_anchors(cfg, seed=0, n=50), load_pretrained=False).eval()
    )
    r = goal_sweep(ckpt, log, FRAME, bearings_deg=[-45.0, 0.0, 45.0], distances_m=[6.0])
    assert r["masked"] is None and r["summary"]["masked_best_endpoint_bearing_deg"] is None
    assert r["actual_goal"] is None  # no catalog given
    assert len(r["sweep"]) == 3 and all(len(s["modes"]) == 1 and s["best"] == 0 for s in r["sweep"])
    assert r["settings"]["architecture"] == "vint"
