"""The MIMIC policy: configuration, backbones, encoder, anchor decoder, loss, checkpoints.

Also the single-mode regression baselines shaped like ViNT and CityWalker
(module regression), and build_policy (module build), which makes the network
a config's architecture field names.

Public surface, from the modules config, anchors, backbones, encoder, decoder,
loss, nms, policy, regression, build, checkpoint, streaming and onnx_export::

    from mimic_core.model import (ModelConfig, PRESETS, Anchors, compute_anchors,
                                  MimicPolicy, policy_loss, save_checkpoint, load_checkpoint)
"""

from .anchors import AnchorError, Anchors, compute_anchors
from .build import POLICY_CLASSES, build_policy
from .checkpoint import (
    CheckpointError,
    load_checkpoint,
    read_checkpoint_config,
    save_checkpoint,
)
from .config import ARCHITECTURES, HEAD_NAMES, LOSS_HEADS, PRESETS, ModelConfig, ViTConfig, config_hash, preset
from .decoder import LayerOutput, PolicyOutput
from .loss import policy_loss, positive_modes
from .policy import MimicPolicy
from .regression import CityWalkerPolicy, RegressionOutput, RegressionPolicy, ViNTPolicy

__all__ = [
    "ARCHITECTURES",
    "HEAD_NAMES",
    "LOSS_HEADS",
    "POLICY_CLASSES",
    "PRESETS",
    "AnchorError",
    "Anchors",
    "CheckpointError",
    "CityWalkerPolicy",
    "LayerOutput",
    "MimicPolicy",
    "ModelConfig",
    "PolicyOutput",
    "RegressionOutput",
    "RegressionPolicy",
    "ViNTPolicy",
    "ViTConfig",
    "build_policy",
    "compute_anchors",
    "config_hash",
    "load_checkpoint",
    "policy_loss",
    "positive_modes",
    "preset",
    "read_checkpoint_config",
    "save_checkpoint",
]
