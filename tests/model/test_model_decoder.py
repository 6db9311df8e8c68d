"""The decoder's fast paths compute what the plain ones do: dropout, attention with dropout, queries
shared by the batch, and trajectories computed only where the loss reads them."""

import math

import pytest
import torch
from torch.nn import functional as F

from mimic_core.model import MimicPolicy, policy_loss
from mimic_core.model.decoder import Attention, HeadTrajectories, attention_with_dropout, dropout, dropout_noise


def test_dropout_keeps_each_element_with_probability_1_minus_p():
    p, n = 0.1, 400_000
    x = torch.ones(n, requires_grad=True)
    torch.manual_seed(0)
    y = dropout(x, p, True)
    scale = F.dropout(torch.ones(8), p, True).max()  # F.dropout's 1 / (1 - p), in float32
    assert set(y.unique().tolist()) == {0.0, scale.item()}
    kept = (y > 0).double().mean().item()
    assert abs(kept - (1 - p)) < 5 * math.sqrt(p * (1 - p) / n)
    y.sum().backward()
    assert torch.equal(x.grad, y.detach())  # d(x * noise)/dx = noise
    # the draws come from torch's global RNG: a seed fixes them
    torch.manual_seed(0)
    assert torch.equal(dropout(x, p, True), y)
    assert not torch.equal(dropout(x, p, True), y)
    # off in eval and at p = 0; F.dropout where the fast path does not apply
    assert dropout(x, p, False) is x and dropout(x, 0.0, True) is x
    assert torch.equal(dropout(x, 1.0, True), torch.zeros(n))
    assert dropout(x.double(), p, True).dtype == torch.float64
    noise = dropout_noise(torch.Size((3, 5)), 0.5)
    assert noise.shape == (3, 5) and noise.dtype == torch.float32


def test_attention_with_dropout_is_scaled_dot_product_attention():
    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(2, 4, n, 8, generator=g) for n in (6, 5, 5))
    torch.testing.assert_close(
        attention_with_dropout(q, k, v, 0.0), F.scaled_dot_product_attention(q, k, v), atol=1e-6, rtol=1e-5
    )
    # with dropout: the weights times the same noise
    torch.manual_seed(3)
    out = attention_with_dropout(q, k, v, 0.25)
    torch.manual_seed(3)
    noise = dropout_noise(torch.Size((2, 4, 6, 5)), 0.25)
    weights = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(8), dim=-1)
    torch.testing.assert_close(out, (weights * noise) @ v, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("train", [False, True])
def test_queries_shared_by_the_batch_equal_expanded_ones(train):
    torch.manual_seed(0)
    attn = Attention(16, 4, dropout=0.2).train(train)
    query, key = torch.randn(1, 6, 16), torch.randn(3, 5, 16)
    torch.manual_seed(1)
    shared = attn(query, key, key)
    torch.manual_seed(1)
    expanded = attn(query.expand(3, -1, -1), key, key)
    assert shared.shape == (3, 6, 16)
    torch.testing.assert_close(shared, expanded, atol=1e-6, rtol=1e-5)


def _loss_and_grads(policy, batch, anchors, config, lazy):
    torch.manual_seed(5)  # the same dropout draws in both runs
    policy.zero_grad(set_to_none=True)
    out = policy(batch, generator=torch.Generator().manual_seed(1), lazy_trajectories=lazy)
    loss, parts = policy_loss(out, batch, anchors, config)
    loss.backward()
    return out, loss, parts, {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}


def test_lazy_trajectories_give_the_same_loss_and_gradients(tiny_config, tiny_anchors, tiny_batch):
    config = tiny_config.replace(dropout=0.1)
    torch.manual_seed(0)
    policy = MimicPolicy(config, tiny_anchors).train()
    rows = []
    policy.decoder.layers[0].heads["L"].traj.register_forward_hook(lambda m, inp, out: rows.append(inp[0].shape))
    eager, loss_e, parts_e, grads_e = _loss_and_grads(policy, tiny_batch, tiny_anchors, config, lazy=False)
    assert rows == [(3, config.anchors_per_horizon, config.hidden)]
    rows.clear()
    lazy, loss_l, parts_l, grads_l = _loss_and_grads(policy, tiny_batch, tiny_anchors, config, lazy=True)
    assert rows == [(3, config.hidden)]  # only the positive anchor of each of the 3 samples
    torch.testing.assert_close(loss_l, loss_e, atol=1e-6, rtol=1e-6)
    assert parts_l == pytest.approx(parts_e, rel=1e-5, abs=1e-7)
    assert grads_l.keys() == grads_e.keys()
    for name, g in grads_e.items():
        torch.testing.assert_close(grads_l[name], g, atol=1e-6, rtol=1e-5, msg=name)
    # read in full, the lazy trajectories are the eager ones
    for le, ll in zip(eager.layers, lazy.layers):
        assert isinstance(ll.trajs, HeadTrajectories) and list(ll.trajs) == list(le.trajs) and len(ll.trajs) == 4
        for name in le.trajs:
            torch.testing.assert_close(ll.trajs[name], le.trajs[name], atol=1e-6, rtol=1e-5)
            assert ll.trajs[name].requires_grad
    lazy.last.trajs["S"] = eager.last.trajs["S"] + 1.0
    assert torch.equal(lazy.last.trajs["S"], eager.last.trajs["S"] + 1.0)
    with pytest.raises(KeyError):
        lazy.last.trajs["X"] = eager.last.trajs["S"]


def test_lazy_trajectories_keep_the_forward_grad_mode(tiny_policy, tiny_batch):
    with torch.no_grad():
        out = tiny_policy(tiny_batch, lazy_trajectories=True)
    assert not out.last.trajs["L"].requires_grad
    with torch.no_grad():
        eager = tiny_policy(tiny_batch)
    torch.testing.assert_close(out.last.trajs["L"], eager.last.trajs["L"], atol=1e-6, rtol=1e-5)
