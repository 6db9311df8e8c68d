"""The ViNT- and CityWalker-shaped regression baselines: shapes, loss, checkpoints, streaming, a fit."""

import json

import pytest
import torch
from test_model_streaming import drive, recompute_batch

from mimic_core.model import (
    PRESETS,
    CityWalkerPolicy,
    ViNTPolicy,
    build_policy,
    load_checkpoint,
    policy_loss,
    save_checkpoint,
)
from mimic_core.model.regression import ARRIVAL_RADIUS_M, RegressionOutput, arrival_targets, polar_features
from mimic_core.model.streaming import StreamingPolicy
from mimic_core.model.synthetic import synthetic_anchors, synthetic_batch

ARCHS = {"vint": ViNTPolicy, "citywalker": CityWalkerPolicy}


def make(arch, seed=0):
    cfg = PRESETS["tiny"].replace(architecture=arch)
    torch.manual_seed(seed)
    return build_policy(cfg, synthetic_anchors(cfg, n=400))


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_one_trajectory_per_sample_as_one_final_mode(arch):
    policy = make(arch).eval()
    assert type(policy) is ARCHS[arch]
    batch = synthetic_batch(policy.config, batch_size=3, seed=1)
    out = policy(batch)
    assert out.trajs.shape == (3, 40, 3)
    assert (out.arrival is not None) == (arch == "citywalker")
    trajs, scores, idx = policy.final_modes(out)
    assert trajs.shape == (3, 1, 40, 3) and torch.equal(trajs[:, 0], out.trajs)
    assert torch.equal(scores, torch.ones(3, 1)) and torch.equal(idx, torch.full((3, 1), -1))


def test_vint_ignores_the_robot_state_and_citywalker_reads_past_positions():
    batch = synthetic_batch(PRESETS["tiny"], batch_size=2, seed=3)
    moved = dict(batch, ego=batch["ego"].clone())
    moved["ego"][..., 2:4] += 1.5  # other past positions
    for arch, reads in (("vint", False), ("citywalker", True)):
        policy = make(arch).eval()
        with torch.no_grad():
            differs = not torch.allclose(policy(batch).trajs, policy(moved).trajs)
        assert differs == reads, arch


def test_citywalker_sums_its_waypoint_deltas():
    """The first waypoint is the first delta; each later one adds the next: a change to the last
    delta moves only the last waypoint."""
    policy = make("citywalker").eval()
    batch = synthetic_batch(policy.config, batch_size=2, seed=4)
    with torch.no_grad():
        base = policy(batch).trajs
        policy.waypoint_head[-1].bias[-3:] += 1.0  # the last step's (x, y, psi) delta
        bumped = policy(batch).trajs
    diff = (bumped - base).abs()
    assert diff[:, :-1].max() < 1e-6
    assert torch.allclose(diff[:, -1], torch.full((2, 3), 0.2), atol=1e-5)  # scaled by STEP_SCALE_M


def test_loss_is_zero_for_a_perfect_prediction_and_arrival_by_hand():
    cfg = PRESETS["tiny"].replace(architecture="citywalker")
    batch = synthetic_batch(cfg, batch_size=3, seed=2)
    # goals: sample 0 on its 3rd ground-truth step (reached), 1 far away, 2 within the radius already
    future = batch["future"]
    g0 = future[0, 2, :2]
    batch["goal"] = torch.tensor(
        [
            [float(g0.norm()), float(g0[0] / g0.norm()), float(g0[1] / g0.norm())],
            [500.0, 1.0, 0.0],
            [0.5 * ARRIVAL_RADIUS_M, 0.0, 1.0],
        ]
    )
    target = arrival_targets(future, batch["valid"], batch["goal"])
    assert target.tolist() == [1.0, 0.0, 1.0]
    logits = (target * 2 - 1) * 1e4
    loss, parts = policy_loss(RegressionOutput(future.clone(), logits), batch, None, cfg)
    assert float(loss) == 0.0 and parts["reg"] == 0.0 and parts["arrival"] == 0.0
    off = future.clone()
    off[..., 0] += 1.0  # 1 m off in x on every step: smooth L1 (beta 0.1) = 0.95 on x, 0 on y, psi
    loss, parts = policy_loss(RegressionOutput(off, logits), batch, None, cfg.replace(architecture="vint"))
    assert parts["reg"] == pytest.approx(0.95 / 3, abs=1e-6)


def test_polar_features_range_and_bearing():
    f = polar_features(torch.tensor([0.0, 10.0]), torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0]))
    assert f.shape == (2, 14)
    assert torch.allclose(f[1, :2], torch.tensor([0.0, 1.0]))
    assert torch.allclose(f[1, 2], torch.sin(torch.tensor(1.0)))  # d * 2^0 / 10 = 1


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_checkpoint_round_trip_keeps_the_architecture(arch, tmp_path):
    policy = make(arch).eval()
    save_checkpoint(tmp_path, policy, policy.anchors, {"step": 3})
    doc = json.loads((tmp_path / "config.json").read_text())
    assert doc["model_config"]["architecture"] == arch
    loaded, _anchors, extra = load_checkpoint(tmp_path)
    assert type(loaded) is ARCHS[arch] and extra == {"step": 3}
    batch = synthetic_batch(policy.config, batch_size=2, seed=5)
    with torch.no_grad():
        assert torch.equal(loaded(batch).trajs, policy(batch).trajs)


def test_mimic_configs_keep_their_hash_and_json():
    """The architecture and loss_heads fields are absent from a MIMIC config's JSON at their defaults."""
    for name, cfg in PRESETS.items():
        d = cfg.to_dict()
        assert "architecture" not in d and "loss_heads" not in d, name
    vint = PRESETS["tiny"].replace(architecture="vint")
    assert vint.config_hash() != PRESETS["tiny"].config_hash()
    assert type(vint).from_json(vint.to_json()) == vint


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_streaming_equals_recomputing(arch):
    policy = make(arch).eval()
    config = policy.config
    frames = drive(config.history + 3, config.image_size)
    goal, camera = [6.0, 0.8, 0.6], [0.1] * 16
    stream = StreamingPolicy(policy)
    for k, (image, t_ns, ego) in enumerate(frames):
        trajs, scores, idx = stream.step(torch.from_numpy(image), t_ns, ego, goal, camera)
        with torch.no_grad():
            ref = policy.final_modes(policy(recompute_batch(frames, k, config, goal, camera)))
        assert trajs.shape == (1, 40, 3)
        assert torch.allclose(trajs, ref[0][0], atol=1e-5)
        assert scores.tolist() == [1.0] and idx.tolist() == [-1]


@pytest.mark.parametrize("arch", sorted(ARCHS))
def test_training_steps_fit_a_fixed_batch(arch):
    policy = make(arch).train()
    batch = synthetic_batch(policy.config, batch_size=8, seed=6)
    opt = torch.optim.AdamW(policy.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        loss, _ = policy_loss(policy(batch), batch, None, policy.config)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0], losses


def test_loss_heads_train_only_the_heads_named():
    from mimic_core.model import MimicPolicy

    cfg = PRESETS["tiny"].replace(loss_heads=("QF",))
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, n=400)).train()
    batch = synthetic_batch(cfg, batch_size=4, seed=7)
    loss, parts = policy_loss(policy(batch), batch, policy.anchors, cfg)
    assert set(parts) == {"qf", "loss", "loss_last"}
    loss.backward()
    anchor_heads = [p for n, p in policy.named_parameters() if ".heads." in n]
    qf = [p for n, p in policy.named_parameters() if "qf_head" in n]
    assert qf and all(p.grad is not None and p.grad.abs().sum() > 0 for p in qf)
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in anchor_heads)
    assert anchor_heads
