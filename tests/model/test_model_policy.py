"""MimicPolicy on the tiny preset: shapes, masking, final modes, bad batches."""

import pytest
import torch

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.model import HEAD_NAMES, MimicPolicy
from mimic_core.model.encoder import draw_token_mask, goal_index
from mimic_core.model.synthetic import synthetic_anchors


def test_output_shapes(tiny_policy, tiny_batch, tiny_config):
    with torch.no_grad():
        out = tiny_policy(tiny_batch)
    assert len(out.layers) == tiny_config.decoder_layers
    k = tiny_config.anchors_per_horizon
    for layer in out.layers:
        for name, steps in zip(HEAD_NAMES, tiny_config.horizons):
            assert layer.scores[name].shape == (3, k)
            assert layer.trajs[name].shape == (3, k, steps, 3)
        assert layer.qf.shape == (3, tiny_config.qf_steps, 3)
    trajs, scores, idx = tiny_policy.final_modes(out)
    m = tiny_config.final_modes
    assert trajs.shape == (3, m, 40, 3) and scores.shape == (3, m) and idx.shape == (3, m)
    assert ((scores >= 0) & (scores <= 1)).all()
    assert torch.equal(scores[:, 0], torch.sigmoid(out.last.scores["L"]).amax(dim=1))  # best mode first
    assert torch.equal(trajs, out.last.trajs["L"][torch.arange(3)[:, None], idx])
    assert all(len(set(row.tolist())) == m for row in idx)


def test_trajectories_are_residuals_to_the_anchors(tiny_policy, tiny_batch, tiny_anchors):
    with torch.no_grad():
        out = tiny_policy(tiny_batch)
    for name in HEAD_NAMES:
        delta = out.last.trajs[name] - tiny_anchors[name]
        assert delta.abs().max() < 1.0  # initialised close to the anchors, not equal to them
        assert delta.abs().max() > 0


def test_token_mask_rates_and_determinism(tiny_config):
    c = tiny_config
    g = torch.Generator().manual_seed(0)
    mask = draw_token_mask(20000, c, g)
    assert mask.shape == (20000, c.context_tokens)
    gi = goal_index(c)
    assert abs(mask[:, gi].float().mean() - 0.5) < 0.02
    others = torch.cat([mask[:, :gi], mask[:, gi + 1 :]], dim=1)
    assert abs(others.float().mean() - 0.2) < 0.01
    again = draw_token_mask(20000, c, torch.Generator().manual_seed(0))
    assert torch.equal(mask, again)


def test_masking_only_in_training_and_reproducible(tiny_policy, tiny_batch):
    with torch.no_grad():
        eval_a = tiny_policy(tiny_batch).last.scores["L"]
        eval_b = tiny_policy(tiny_batch).last.scores["L"]
        assert torch.equal(eval_a, eval_b)
        tiny_policy.train()
        m1 = tiny_policy(tiny_batch, generator=torch.Generator().manual_seed(1)).last.scores["L"]
        m2 = tiny_policy(tiny_batch, generator=torch.Generator().manual_seed(1)).last.scores["L"]
        m3 = tiny_policy(tiny_batch, generator=torch.Generator().manual_seed(2)).last.scores["L"]
        unmasked = tiny_policy(tiny_batch, mask_tokens=False).last.scores["L"]
    assert torch.equal(m1, m2)
    assert not torch.allclose(m1, m3)
    assert torch.allclose(unmasked, eval_a, atol=1e-6)  # tiny has no dropout: train == eval without masks


def test_goal_masking_removes_the_goal(tiny_policy, tiny_batch, tiny_config):
    """A masked goal token carries no goal information: changing the goal changes nothing."""
    n = tiny_config.context_tokens
    mask = torch.zeros(3, n, dtype=torch.bool)
    mask[:, goal_index(tiny_config)] = True
    other = dict(tiny_batch, goal=tiny_batch["goal"] * -3.0)
    with torch.no_grad():
        outs = []
        for batch in (tiny_batch, other):
            coarse, fine = tiny_policy.encode_history(batch["images"])
            outs.append(
                tiny_policy.decode(
                    coarse, fine, batch["frame_dt"], batch["ego"], batch["goal"], batch["camera"], token_mask=mask
                ).last.scores["L"]
            )
        unmasked = tiny_policy(other).last.scores["L"]
    assert torch.equal(outs[0], outs[1])
    assert not torch.allclose(unmasked, outs[0])


def test_bad_batches_and_anchors(tiny_policy, tiny_batch, tiny_config):
    with pytest.raises(ShapeError, match="missing key.*goal"):
        tiny_policy({k: v for k, v in tiny_batch.items() if k != "goal"})
    with pytest.raises(ShapeError, match="images expected uint8"):
        tiny_policy(dict(tiny_batch, images=tiny_batch["images"].float()))
    with pytest.raises(ShapeError, match="ego expected"):
        tiny_policy(dict(tiny_batch, ego=tiny_batch["ego"][:, :2]))
    other = synthetic_anchors(tiny_config.replace(anchors_per_horizon=6), n=200)
    with pytest.raises(ConfigError, match="anchors have k=6"):
        MimicPolicy(tiny_config, other)


def test_cached_backbone_features_give_the_same_outputs():
    """A frozen backbone's per-frame outputs can stand in for the images (a training cache)."""
    from mimic_core.model import PRESETS
    from mimic_core.model.synthetic import synthetic_batch

    config = PRESETS["cpu-small"]
    torch.manual_seed(0)
    policy = MimicPolicy(config, synthetic_anchors(config, n=400)).eval()
    batch = synthetic_batch(config, 2)
    b, t = batch["images"].shape[:2]
    glob, patches = policy.backbone_features(batch["images"].flatten(0, 1), chunk=5)
    assert (tuple(glob.shape[1:]), tuple(patches.shape[1:])) == policy.backbone_feature_shapes == ((1280,), (112, 8, 8))
    cached = {k: v for k, v in batch.items() if k != "images"}
    cached["backbone_global"] = glob.reshape(b, t, -1)
    cached["backbone_patches"] = patches.reshape(b, t, *patches.shape[1:])[:, -1]
    with torch.no_grad():
        a, c = policy(batch).last, policy(cached).last
    assert torch.allclose(a.scores["L"], c.scores["L"], atol=1e-6) and torch.allclose(a.qf, c.qf, atol=1e-6)
    with pytest.raises(ShapeError, match="backbone_patches expected"):
        policy(dict(cached, backbone_patches=cached["backbone_patches"][:, :10]))


@pytest.mark.parametrize("preset", ["cpu-small-hg", "cpu-small-hg8"])
def test_coarse_grid_reads_where_things_are_in_every_history_frame(preset):
    """cpu-small-hg (and its narrow grid, cpu-small-hg8): cached features (every history frame's patch grid)
    give the images' outputs, and the earlier frames' grids matter: a history frame whose global embedding
    is kept but whose patches are moved changes the output (without the grid it could not)."""
    from mimic_core.model import PRESETS
    from mimic_core.model.synthetic import synthetic_batch

    config = PRESETS[preset]
    torch.manual_seed(0)
    policy = MimicPolicy(config, synthetic_anchors(config, n=400)).eval()
    proj = policy.frame_encoder.coarse_grid_proj[-1]
    assert not proj.weight.any() and not proj.bias.any()  # starts as cpu-small
    torch.nn.init.normal_(proj.weight, std=0.05)
    batch = synthetic_batch(config, 2)
    b, t = batch["images"].shape[:2]
    glob, patches = policy.backbone_features(batch["images"].flatten(0, 1))
    cached = {k: v for k, v in batch.items() if k != "images"}
    cached["backbone_global"] = glob.reshape(b, t, -1)
    cached["backbone_patches"] = patches.reshape(b, t, *patches.shape[1:])
    with torch.no_grad():
        a, c = policy(batch).last, policy(cached).last
        moved = dict(cached, backbone_patches=cached["backbone_patches"].clone())
        moved["backbone_patches"][:, 0] = moved["backbone_patches"][:, 0].flip(-1)  # the oldest frame, mirrored
        m = policy(moved).last
    assert torch.allclose(a.scores["L"], c.scores["L"], atol=1e-5) and torch.allclose(a.qf, c.qf, atol=1e-5)
    assert not torch.allclose(m.scores["L"], c.scores["L"], atol=1e-4)
    with pytest.raises(ShapeError, match="backbone_patches expected"):
        policy(dict(cached, backbone_patches=cached["backbone_patches"][:, -1]))  # the current frame's only


def test_cached_features_need_a_frozen_backbone(tiny_policy):
    with pytest.raises(ConfigError, match="freeze_backbone"):
        tiny_policy.backbone_features(torch.zeros(1, 3, 64, 64, dtype=torch.uint8))


def test_last_layer_only_equals_the_full_run(tiny_policy, tiny_batch):
    with torch.no_grad():
        full, last = tiny_policy(tiny_batch), tiny_policy(tiny_batch, all_layers=False)
    assert len(last.layers) == 1
    for h in HEAD_NAMES:
        assert torch.equal(full.last.scores[h], last.last.scores[h])
        assert torch.equal(full.last.trajs[h], last.last.trajs[h])
    assert torch.equal(full.last.qf, last.last.qf)
