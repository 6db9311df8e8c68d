"""Checkpoints: safetensors + JSON round trip gives identical outputs; broken files are named."""

import json

import pytest
import torch

from mimic_core.model import (
    CheckpointError,
    MimicPolicy,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from mimic_core.model.checkpoint import ANCHORS_FILE, CONFIG_FILE, MODEL_FILE


def test_round_trip_gives_identical_outputs(tmp_path, tiny_config, tiny_anchors, tiny_batch):
    torch.manual_seed(3)
    policy = MimicPolicy(tiny_config, tiny_anchors)
    with torch.no_grad():  # move the weights off their initial values
        for p in policy.parameters():
            p.add_(0.01 * torch.randn_like(p))
    policy.eval()
    save_checkpoint(tmp_path / "ck", policy, tiny_anchors, extra={"step": 7, "val_loss": 1.25})
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == sorted([MODEL_FILE, CONFIG_FILE, ANCHORS_FILE])
    loaded, anchors, extra = load_checkpoint(tmp_path / "ck")
    assert extra == {"step": 7, "val_loss": 1.25}
    assert loaded.config == tiny_config and not loaded.training
    for name in tiny_anchors:
        assert torch.equal(anchors[name], tiny_anchors[name])
    with torch.no_grad():
        a, b = policy(tiny_batch), loaded(tiny_batch)
    for la, lb in zip(a.layers, b.layers):
        for h in la.scores:
            assert torch.equal(la.scores[h], lb.scores[h]) and torch.equal(la.trajs[h], lb.trajs[h])
        assert torch.equal(la.qf, lb.qf)
    doc = json.loads((tmp_path / "ck" / CONFIG_FILE).read_text())
    assert doc["config_hash"] == tiny_config.config_hash()
    config, extra = read_checkpoint_config(tmp_path / "ck")
    assert config == tiny_config and extra["step"] == 7


def test_frozen_pretrained_backbone_is_saved_too(tmp_path, tiny_anchors, tiny_batch):
    """Loading does not re-read pretrained weights: the checkpoint holds the backbone."""
    from mimic_core.model import PRESETS
    from mimic_core.model.synthetic import synthetic_anchors, synthetic_batch

    config = PRESETS["cpu-small"]
    anchors = synthetic_anchors(config, n=400)
    policy = MimicPolicy(config, anchors).eval()
    save_checkpoint(tmp_path / "ck", policy)
    loaded, _, _ = load_checkpoint(tmp_path / "ck")
    batch = synthetic_batch(config, 1)
    with torch.no_grad():
        assert torch.equal(policy(batch).last.scores["L"], loaded(batch).last.scores["L"])


def test_broken_checkpoints(tmp_path, tiny_config, tiny_anchors):
    policy = MimicPolicy(tiny_config, tiny_anchors)
    with pytest.raises(CheckpointError, match="no such checkpoint config"):
        load_checkpoint(tmp_path / "none")
    save_checkpoint(tmp_path / "ck", policy)
    (tmp_path / "ck" / MODEL_FILE).write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="model.safetensors: not a safetensors"):
        load_checkpoint(tmp_path / "ck")
    save_checkpoint(tmp_path / "ck2", MimicPolicy(tiny_config.replace(hidden=16), tiny_anchors))
    (tmp_path / "ck2" / CONFIG_FILE).write_text((tmp_path / "ck" / CONFIG_FILE).read_text())
    with pytest.raises(CheckpointError, match="model.safetensors: weights do not fit config.json .*size mismatch"):
        load_checkpoint(tmp_path / "ck2")
    (tmp_path / "ck" / CONFIG_FILE).write_text("{}")
    with pytest.raises(CheckpointError, match="not a mimic policy checkpoint"):
        load_checkpoint(tmp_path / "ck")
