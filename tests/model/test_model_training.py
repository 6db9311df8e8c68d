"""The model learns: it overfits a tiny batch."""

import torch

from mimic_core.model import MimicPolicy, policy_loss


def test_overfits_a_tiny_batch(tiny_config, tiny_anchors, tiny_batch):
    """150 Adam steps (cosine learning rate, clipped gradients): the loss drops by more than 10x."""
    torch.manual_seed(0)
    policy = MimicPolicy(tiny_config, tiny_anchors).train()
    steps = 150
    opt = torch.optim.Adam(policy.parameters(), lr=1e-2)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    losses = []
    for _ in range(steps):
        loss, parts = policy_loss(policy(tiny_batch, mask_tokens=False), tiny_batch, tiny_anchors, tiny_config)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        opt.step()
        sched.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])
    # the positive modes now match the ground truth at every horizon
    assert max(parts[f"reg_{h}"] for h in "ISML") < 0.01 and parts["qf"] < 0.01
