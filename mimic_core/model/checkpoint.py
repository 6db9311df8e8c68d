"""Checkpoints: ``model.safetensors`` + ``config.json`` + ``anchors.safetensors`` in one directory.

No pickle anywhere. ``config.json`` holds ``{"format": "mimic-policy",
"model_config": {...}, "config_hash": "...", "extra": {...}}``; the model
config's ``architecture`` (absent for MIMIC, else ``vint`` or ``citywalker``)
says which network the weights are for; ``extra`` is
whatever JSON-serialisable dict the caller passes (training step, metrics, ...).
Each file is written to a temporary name and renamed, the config last, so a
directory with a ``config.json`` holds a complete checkpoint.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from ..errors import ConfigError, MimicError
from ..io.atomic import atomic_write, atomic_write_text
from .anchors import AnchorError, Anchors
from .build import PolicyNet, build_policy
from .config import ModelConfig

MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
ANCHORS_FILE = "anchors.safetensors"


class CheckpointError(MimicError):
    """A checkpoint directory cannot be read; the message names the file."""


#: state-dict prefix of the backbone's own weights
BACKBONE_PREFIX = "frame_encoder.backbone."


def backbone_digest(policy: PolicyNet) -> str:
    """16 hex digits over the backbone's weights (names and values)."""
    h = hashlib.sha256()
    for name, t in sorted(policy.state_dict().items()):
        if name.startswith(BACKBONE_PREFIX):
            h.update(name.encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _package_backbone(config: ModelConfig) -> bool:
    """Whether the backbone's weights ship in an installed package and stay frozen (so a checkpoint may
    leave them out)."""
    return (
        config.architecture == "mimic"
        and config.backbone == "efficientnet-lite0"
        and config.pretrained
        and config.freeze_backbone
    )


def save_checkpoint(
    directory: str | Path,
    policy: PolicyNet,
    anchors: Anchors | None = None,
    extra: dict[str, Any] | None = None,
    omit_package_backbone: bool = False,
) -> Path:
    """Write the checkpoint into ``directory`` (created if needed); returns it.

    omit_package_backbone: leave out the frozen backbone's weights when they ship in an installed package
    (``cpu-small``'s efficientnet-lite0: the bulk of the file); ``config.json`` then records their digest
    and :func:`load_checkpoint` takes them from the package, refusing weights that differ.
    """
    from safetensors.torch import save_file

    directory = Path(directory)
    anchors = policy.anchors if anchors is None else anchors
    if anchors is None:  # a regression baseline made without anchors: a checkpoint has an anchors file
        raise ConfigError(f"{directory}: a checkpoint needs anchors, and neither the policy nor the call has any")
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous().clone() for k, v in policy.state_dict().items()}
    doc = {
        "format": "mimic-policy",
        "model_config": policy.config.to_dict(),
        "config_hash": policy.config.config_hash(),
        "extra": extra or {},
    }
    if omit_package_backbone:
        if not _package_backbone(policy.config):
            raise ConfigError(
                f"{directory}: only a frozen pretrained efficientnet-lite0 MIMIC backbone can be "
                "left out of a checkpoint (its weights ship in a package)"
            )
        state = {k: v for k, v in state.items() if not k.startswith(BACKBONE_PREFIX)}
        doc["backbone_weights"] = {"source": "package", "digest": backbone_digest(policy)}
    try:
        text = json.dumps(doc, indent=2, sort_keys=True)
    except TypeError as e:
        raise ConfigError(f"{directory / CONFIG_FILE}: extra is not JSON-serialisable ({e})") from None
    with atomic_write(directory / MODEL_FILE) as tmp:
        save_file(state, tmp, metadata={"format": "pt"})
    anchors.save(directory / ANCHORS_FILE)
    atomic_write_text(directory / CONFIG_FILE, text + "\n")
    return directory


def read_checkpoint_config(directory: str | Path) -> tuple[ModelConfig, dict[str, Any]]:
    """``(config, extra)`` from ``directory/config.json`` without loading weights."""
    config, extra, _doc = _read_config(directory)
    return config, extra


def _read_config(directory: str | Path) -> tuple[ModelConfig, dict[str, Any], dict]:
    path = Path(directory) / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint config")
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: not a readable JSON checkpoint config ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != "mimic-policy" or "model_config" not in doc:
        raise CheckpointError(f"{path}: not a mimic policy checkpoint config")
    config = ModelConfig.from_dict(doc["model_config"], where=str(path))
    return config, dict(doc.get("extra") or {}), doc


def _some(keys: list[str], n: int = 4) -> str:
    shown = ", ".join(repr(k) for k in keys[:n])
    return shown + (f", ... ({len(keys) - n} more)" if len(keys) > n else "")


def load_weights(
    policy: torch.nn.Module,
    state: dict[str, torch.Tensor],
    model_path: str | Path,
    omitted_prefix: str | None = None,
    against: str = CONFIG_FILE,
) -> None:
    """Load ``state`` (read from ``model_path``) into ``policy``, strictly: every weight of the policy present
    at its shape, every weight of the file used; only the names starting with ``omitted_prefix`` may be
    missing (a backbone the checkpoint leaves out, its weights from a package). Else a
    :class:`CheckpointError` naming the file and the keys; ``against`` names what the weights must fit."""
    try:
        result = policy.load_state_dict(state, strict=False)
    except RuntimeError as e:  # a tensor of the wrong shape for this config
        detail = next((line.strip() for line in str(e).splitlines() if "size mismatch" in line), str(e))
        raise CheckpointError(f"{model_path}: weights do not fit {against} ({detail})") from None
    missing = [k for k in result.missing_keys if not (omitted_prefix and k.startswith(omitted_prefix))]
    unexpected = list(result.unexpected_keys)
    if missing or unexpected:
        parts = ([f"{len(missing)} missing weight(s) {_some(missing)}"] if missing else []) + (
            [f"{len(unexpected)} unexpected weight(s) {_some(unexpected)}"] if unexpected else []
        )
        raise CheckpointError(f"{model_path}: weights do not fit {against}: {'; '.join(parts)}")


def load_checkpoint(
    directory: str | Path, map_location: str | torch.device = "cpu"
) -> tuple[PolicyNet, Anchors, dict[str, Any]]:
    """``(policy in eval mode, anchors, extra)``; the policy is the class of the config's
    architecture (:func:`~mimic_core.model.build.build_policy`); strict: every weight must be present and used."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    directory = Path(directory)
    config, extra, doc = _read_config(directory)
    package = (doc.get("backbone_weights") or {}).get("source") == "package"
    try:
        anchors = Anchors.load(directory / ANCHORS_FILE)
    except AnchorError as e:
        raise CheckpointError(str(e)) from None
    model_path = directory / MODEL_FILE
    if not model_path.is_file():
        raise CheckpointError(f"{model_path}: no such model weights file")
    try:
        state = load_file(str(model_path), device=str(map_location))
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{model_path}: not a safetensors weights file ({str(e).splitlines()[0]})") from None
    try:
        policy = build_policy(config, anchors, load_pretrained=package)
    except ConfigError as e:
        raise CheckpointError(f"{directory}: {e}") from None
    load_weights(policy, state, model_path, omitted_prefix=BACKBONE_PREFIX if package else None)
    if package and backbone_digest(policy) != doc["backbone_weights"].get("digest"):
        raise CheckpointError(
            f"{directory / CONFIG_FILE}: the installed {config.backbone} weights differ from "
            "those this policy was trained with (another package version?)"
        )
    policy.to(map_location).eval()
    return policy, anchors, extra
