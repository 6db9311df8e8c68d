"""The loss: zero on a perfect prediction, positive otherwise; positive-mode selection."""

import math

import pytest
import torch

from mimic_core.model import HEAD_NAMES, policy_loss, positive_modes
from mimic_core.model.decoder import LayerOutput, PolicyOutput
from mimic_core.model.loss import reference_steps


def perfect_output(batch, anchors, config, layers=2, logit=1e4):
    """Every mode equals the ground truth; the positive anchor's logit +1e4, the others -1e4."""
    fut = batch["future"]
    b = fut.shape[0]
    outs = []
    for _ in range(layers):
        scores, trajs = {}, {}
        for name in HEAD_NAMES:
            a = anchors[name]
            pos, _ = positive_modes(a, fut, batch["valid"])
            s = torch.full((b, a.shape[0]), -logit)
            s[torch.arange(b), pos] = logit
            scores[name] = s
            trajs[name] = fut[:, None, : a.shape[1]].expand(b, a.shape[0], -1, -1).clone()
        outs.append(LayerOutput(scores, trajs, fut[:, : config.qf_steps].clone()))
    return PolicyOutput(outs)


def test_positive_mode_hand_made_case():
    # three anchors of 4 steps ending at (4, 0), (3, 3), (3, -3)
    t = torch.arange(1, 5, dtype=torch.float32)
    anchors = torch.stack(
        [
            torch.stack([t, 0 * t, 0 * t], -1),
            torch.stack([0.75 * t, 0.75 * t, 0 * t], -1),
            torch.stack([0.75 * t, -0.75 * t, 0 * t], -1),
        ]
    )
    fut = torch.zeros(3, 6, 3)
    fut[0, 3, :2] = torch.tensor([3.9, 0.2])  # endpoint near anchor 0
    fut[1, 3, :2] = torch.tensor([2.0, 2.5])  # near anchor 1
    fut[2, 1, :2] = torch.tensor([1.4, -1.6])  # log ends after step 2: compare at step 2 -> anchor 2
    fut[2, 3, :2] = torch.tensor([3.0, 3.0])  # (garbage past the end, would say anchor 1)
    valid = torch.ones(3, 6, dtype=torch.bool)
    valid[2, 2:] = False
    pos, included = positive_modes(anchors, fut, valid)
    assert pos.tolist() == [0, 1, 2] and included.all()
    valid[2] = False
    pos, included = positive_modes(anchors, fut, valid)
    assert included.tolist() == [True, True, False]
    last, any_valid = reference_steps(torch.tensor([[True, True, False], [False, False, False]]))
    assert last.tolist() == [1, 0] and any_valid.tolist() == [True, False]


def test_loss_is_zero_on_a_perfect_prediction(tiny_batch, tiny_anchors, tiny_config):
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config)
    loss, parts = policy_loss(out, tiny_batch, tiny_anchors, tiny_config)
    assert loss.item() == 0.0
    assert all(v == 0.0 for v in parts.values())


def test_loss_is_positive_otherwise(tiny_batch, tiny_anchors, tiny_config):
    base = perfect_output(tiny_batch, tiny_anchors, tiny_config)
    # a 10 cm error on the positive mode of head S
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config)
    for layer in out.layers:
        layer.trajs["S"] = layer.trajs["S"] + 0.1
    loss, parts = policy_loss(out, tiny_batch, tiny_anchors, tiny_config)
    assert loss.item() > 0 and parts["reg_S"] > 0 and parts["reg_I"] == 0 and parts["bce_S"] == 0
    # wrong scores only
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config, logit=0.0)
    loss, parts = policy_loss(out, tiny_batch, tiny_anchors, tiny_config)
    k = tiny_config.anchors_per_horizon
    assert parts["bce_L"] == pytest.approx(k * math.log(2), rel=1e-5)
    assert loss.item() == pytest.approx(4 * tiny_config.score_loss_weight * k * math.log(2), rel=1e-5)
    # an error past the end of the log is ignored (the last sample ends 7 steps early)
    out = base
    for layer in out.layers:
        layer.trajs["L"][-1, :, 35:] += 5.0
    loss, _ = policy_loss(out, tiny_batch, tiny_anchors, tiny_config)
    assert loss.item() == 0.0
    # a yaw error of 2 pi is no error
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config)
    for layer in out.layers:
        layer.qf = layer.qf + torch.tensor([0.0, 0.0, 2 * math.pi])
    assert policy_loss(out, tiny_batch, tiny_anchors, tiny_config)[0].item() < 1e-6


def test_sample_weights_and_layer_average(tiny_batch, tiny_anchors, tiny_config):
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config, layers=2)
    out.layers[0].qf = out.layers[0].qf + 1.0  # every sample off by 1 in layer 0 only
    loss, parts = policy_loss(out, tiny_batch, tiny_anchors, tiny_config)
    beta = tiny_config.smooth_l1_beta
    per = 1.0 - beta / 2  # smooth L1 of 1 m / 1 rad
    assert parts["qf"] == pytest.approx(per / 2, rel=1e-5)
    assert loss.item() == pytest.approx(per / 2, rel=1e-5)
    # weights: an error only on sample 0, weight 3 of a total 5
    out = perfect_output(tiny_batch, tiny_anchors, tiny_config, layers=1)
    out.layers[0].qf[0] += 1.0
    batch = dict(tiny_batch, weight=torch.tensor([3.0, 1.0, 1.0]))
    loss, _ = policy_loss(out, batch, tiny_anchors, tiny_config)
    assert loss.item() == pytest.approx(per * 3 / 5, rel=1e-5)


def test_loss_gradients_reach_the_model(tiny_policy, tiny_batch, tiny_anchors, tiny_config):
    tiny_policy.train()
    loss, _ = policy_loss(tiny_policy(tiny_batch), tiny_batch, tiny_anchors, tiny_config)
    loss.backward()
    grads = {n: p.grad for n, p in tiny_policy.named_parameters()}
    assert all(g is not None for g in grads.values()), [n for n, g in grads.items() if g is None]
    assert grads["frame_encoder.backbone.features.0.weight"].abs().sum() > 0


def loop_policy_loss(output, batch, anchors, config):
    """The loss as it was first written, one layer and one head at a time (the reference of
    :func:`policy_loss`, which computes each head's terms for every layer at once)."""
    from torch.nn import functional as F

    from mimic_core.model.loss import loss_targets, trajectory_error, weighted_mean

    future, valid, weight = loss_targets(batch)
    lam, beta = config.score_loss_weight, config.smooth_l1_beta
    rows = torch.arange(future.shape[0])
    positives = {name: positive_modes(anchors[name], future, valid) for name in HEAD_NAMES}
    qf_valid = valid[:, : config.qf_steps]
    layer_totals, sums = [], {}
    for layer in output.layers:
        total = torch.zeros(())
        for name in [h for h in HEAD_NAMES if h in config.loss_heads]:
            steps = anchors[name].shape[1]
            pos, included = positives[name]
            reg = weighted_mean(
                trajectory_error(layer.trajs[name][rows, pos], future[:, :steps], valid[:, :steps], beta),
                weight,
                included,
            )
            logits = layer.scores[name]
            target = F.one_hot(pos, logits.shape[1]).to(logits.dtype)
            bce = weighted_mean(
                F.binary_cross_entropy_with_logits(logits, target, reduction="none").sum(dim=1), weight, included
            )
            total = total + reg + lam * bce
            sums[f"reg_{name}"] = sums.get(f"reg_{name}", 0) + reg.detach()
            sums[f"bce_{name}"] = sums.get(f"bce_{name}", 0) + bce.detach()
        if "QF" in config.loss_heads:
            qf = weighted_mean(
                trajectory_error(layer.qf, future[:, : config.qf_steps], qf_valid, beta), weight, qf_valid.any(dim=1)
            )
            total = total + qf
            sums["qf"] = sums.get("qf", 0) + qf.detach()
        layer_totals.append(total)
    loss = torch.stack(layer_totals).mean()
    parts = {k: float(v) / len(layer_totals) for k, v in sums.items()}
    parts["loss"], parts["loss_last"] = float(loss.detach()), float(layer_totals[-1].detach())
    return loss, parts


def random_output(config, anchors, b, layers, seed):
    """Random scores, trajectories and query-free trajectories (leaf tensors, for gradients)."""
    g = torch.Generator().manual_seed(seed)
    outs = []
    for _ in range(layers):
        scores = {n: torch.randn(b, anchors[n].shape[0], generator=g).requires_grad_() for n in HEAD_NAMES}
        trajs = {n: (anchors[n] + torch.randn(b, *anchors[n].shape, generator=g)).requires_grad_() for n in HEAD_NAMES}
        outs.append(LayerOutput(scores, trajs, torch.randn(b, config.qf_steps, 3, generator=g).requires_grad_()))
    return PolicyOutput(outs)


def _leaves(output):
    return [t for layer in output.layers for t in (*layer.scores.values(), *layer.trajs.values(), layer.qf)]


@pytest.mark.parametrize("layers, heads", [(2, None), (3, ("I", "L")), (1, ("QF",)), (2, ("S", "M", "QF"))])
def test_vectorised_loss_equals_the_loop_version(tiny_anchors, tiny_config, layers, heads):
    config = tiny_config if heads is None else tiny_config.replace(loss_heads=heads)
    g = torch.Generator().manual_seed(layers)
    b = 5
    batch = {
        "future": torch.randn(b, config.future_steps, 3, generator=g) * 3,
        "valid": torch.ones(b, config.future_steps, dtype=torch.bool),
        "weight": torch.rand(b, generator=g) + 0.5,
    }
    batch["valid"][1, 12:] = False  # ends inside head M
    batch["valid"][2, 3:] = False  # ends inside head I
    batch["valid"][3] = False  # no valid step: left out of every term
    batch["weight"][4] = 0.0
    for seed in range(3):
        want_out, got_out = (
            random_output(config, tiny_anchors, b, layers, seed),
            random_output(config, tiny_anchors, b, layers, seed),
        )
        want, want_parts = loop_policy_loss(want_out, batch, tiny_anchors, config)
        got, got_parts = policy_loss(got_out, batch, tiny_anchors, config)
        torch.testing.assert_close(got, want, atol=1e-6, rtol=1e-6)
        assert got_parts.keys() == want_parts.keys()
        assert got_parts == pytest.approx(want_parts, rel=1e-6, abs=1e-7)
        want.backward()
        got.backward()
        for w, t in zip(_leaves(want_out), _leaves(got_out)):
            if w.grad is None:
                assert t.grad is None or not t.grad.any()
            else:
                torch.testing.assert_close(t.grad, w.grad, atol=1e-7, rtol=1e-5)
