"""The policy class of a config's ``architecture``: MIMIC or one of the regression baselines."""

from __future__ import annotations

from typing import TypeAlias

from torch import nn

from .anchors import Anchors
from .config import ModelConfig
from .policy import MimicPolicy
from .regression import CityWalkerPolicy, RegressionPolicy, ViNTPolicy

#: a policy network: what :func:`build_policy` and :func:`~mimic_core.model.checkpoint.load_checkpoint` give
PolicyNet: TypeAlias = MimicPolicy | RegressionPolicy

POLICY_CLASSES: dict[str, type[nn.Module]] = {"mimic": MimicPolicy, "vint": ViNTPolicy, "citywalker": CityWalkerPolicy}


def build_policy(config: ModelConfig, anchors: Anchors, load_pretrained: bool = True) -> PolicyNet:
    """A fresh policy of ``config.architecture`` (train mode, as ``nn.Module`` starts)."""
    return POLICY_CLASSES[config.architecture](config, anchors, load_pretrained=load_pretrained)


__all__ = ["POLICY_CLASSES", "PolicyNet", "build_policy"]
