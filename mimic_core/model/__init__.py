"""The MIMIC policy: configuration, backbones, encoder, anchor decoder, loss, checkpoints.

Public surface, from the modules config, anchors, backbones, encoder, decoder,
loss, nms, policy, checkpoint, streaming and onnx_export::

    from mimic_core.model import (ModelConfig, PRESETS, Anchors, compute_anchors,
                                  MimicPolicy, policy_loss, save_checkpoint, load_checkpoint)
"""

from .anchors import AnchorError, Anchors, compute_anchors
from .checkpoint import (
    CheckpointError,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from .config import HEAD_NAMES, PRESETS, ModelConfig, ViTConfig, config_hash, preset
from .decoder import LayerOutput, PolicyOutput
from .loss import policy_loss, positive_modes
from .policy import MimicPolicy

__all__ = [
    "HEAD_NAMES",
    "PRESETS",
    "AnchorError",
    "Anchors",
    "CheckpointError",
    "LayerOutput",
    "MimicPolicy",
    "ModelConfig",
    "PolicyOutput",
    "ViTConfig",
    "compute_anchors",
    "config_hash",
    "load_checkpoint",
    "policy_loss",
    "positive_modes",
    "preset",
    "read_checkpoint_config",
    "save_checkpoint",
]
