"""The paper preset builds with the stated sizes (a ~33 M-parameter model; a few seconds)."""

import warnings

import torch

from mimic_core.model import PRESETS, MimicPolicy
from mimic_core.model.backbones import RandomWeightsWarning
from mimic_core.model.synthetic import synthetic_anchors


def vit_s16_params(d=384, layers=12, mlp=1536, patch=16, registers=4):
    """DINOv3 ViT-S/16 by hand: patch embedding, CLS + mask + register tokens, per layer two
    LayerNorms, q/k/v/o (no key bias), two LayerScales and the MLP, then the final norm."""
    embed = 3 * patch * patch * d + d + (2 + registers) * d
    layer = 2 * 2 * d + (4 * d * d + 3 * d) + 2 * d + (2 * d * mlp + mlp + d)
    return embed + layers * layer + 2 * d


def test_paper_preset_builds_with_the_stated_sizes():
    config = PRESETS["paper"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = MimicPolicy(config, synthetic_anchors(config, n=1300))
    assert any(issubclass(w.category, RandomWeightsWarning) for w in caught)
    vit = policy.frame_encoder.backbone.vit
    assert (
        vit.config.hidden_size,
        vit.config.num_attention_heads,
        vit.config.num_hidden_layers,
        vit.config.num_register_tokens,
        vit.config.patch_size,
    ) == (384, 6, 12, 4, 16)
    assert vit.embeddings.register_tokens.shape == (1, 4, 384)
    assert len(policy.decoder.layers) == 4
    assert policy.decoder.layers[0].query_block.attn.q.in_features == 512
    assert policy.anchor_L.shape == (64, 40, 3) and policy.anchor_I.shape == (64, 5, 3)
    counts = policy.parameter_counts()
    assert counts["backbone"] == vit_s16_params() == 21_596_544
    assert 40_000_000 < counts["total"] < 60_000_000, counts
    # one frame through the backbone gives the 16 x 16 patch grid, pooled to 64 fine tokens
    policy.eval()
    with torch.no_grad():
        coarse, fine = policy.frame_encoder(torch.zeros(1, 3, 256, 256, dtype=torch.uint8))
    assert coarse.shape == (1, 512) and fine.shape == (1, 64, 512)
