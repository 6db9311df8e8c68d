"""Configuration of the MIMIC policy: dataclasses that validate themselves.

A :class:`ModelConfig` fixes everything that shapes the network (backbone,
history length, image size, widths, anchors, horizons) and the few training
facts that belong to the model (token masking, the score-loss weight, NMS). It
is saved as JSON beside the weights (``config.json``) and hashed
(:meth:`ModelConfig.config_hash`) so predictions can name the model they came
from.

Presets (``PRESETS``):

- ``paper``: the paper's size. DINOv3-S (ViT-S/16: 384 dims, 6 heads, 12
  layers, 4 register tokens), 16 frames of 256 x 256, 4 decoder layers of
  hidden 512, 64 anchors per horizon.
- ``cpu-small``: trains usefully in minutes on 2 CPU cores. The
  efficientnet-lite0 backbone with its real ImageNet weights, frozen: a frozen
  backbone needs no backward pass (the dominant cost on a CPU) and pretrained
  features are useful from step 0, where a small CNN trained from scratch on a
  few thousand samples mostly learns the ego state. 8 frames of 128 x 128
  (1.6 s of history; lite0 at 128 px is ~0.13 GFLOP per frame, stride 16 gives
  exactly the 8 x 8 fine grid), hidden 128, 2 decoder layers (deep supervision
  still has two layers), 32 anchors per horizon (a few thousand training
  samples do not fill 64 distinct K-means clusters per horizon), feed-forward
  width 2 x hidden (the 4 x 32 queries' feed-forward is most of the decoder's
  cost). With the backbone frozen, a training loop may cache its per-frame
  outputs (``MimicPolicy.backbone_features``) and skip it altogether.
- ``tiny``: the small CNN, for tests (seconds).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError

BACKBONES = ("dinov3", "efficientnet-lite0", "small-cnn")
HEAD_NAMES = ("I", "S", "M", "L")  # horizons T/8, T/4, T/2, T
LOSS_HEADS = HEAD_NAMES + ("QF",)
#: ``mimic``: the anchor policy; ``vint`` and ``citywalker``: the single-mode regression baselines
#: (:mod:`mimic_core.model.regression`)
ARCHITECTURES = ("mimic", "vint", "citywalker")
#: fields left out of ``to_dict`` (and so of the hash) at their default, so configs written before they
#: existed keep their hash
OPTIONAL_DEFAULTS = {"architecture": "mimic", "loss_heads": LOSS_HEADS, "coarse_grid": 0, "coarse_grid_channels": 0}


def _fail(where: str, name: str, value: Any, problem: str) -> None:
    raise ConfigError(f"{where}: {name}={value!r} {problem}")


def _check_int(where: str, name: str, value: Any, lo: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        _fail(where, name, value, "must be an integer")
    if value < lo:
        _fail(where, name, value, f"must be >= {lo}")


def _check_prob(where: str, name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        _fail(where, name, value, "must be a number in [0, 1]")


def _check_nonneg(where: str, name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0.0:
        _fail(where, name, value, "must be a number >= 0")


@dataclass(frozen=True)
class ViTConfig:
    """Architecture of the DINOv3 ViT backbone (used when ``backbone="dinov3"``).

    Defaults are ViT-S/16 as in DINOv3-S. ``weights_dir``: a local directory
    holding a transformers DINOv3 checkpoint (``config.json`` +
    ``model.safetensors``); ``None`` means randomly initialised (with a warning).
    """

    hidden_size: int = 384
    num_layers: int = 12
    num_heads: int = 6
    intermediate_size: int = 1536
    patch_size: int = 16
    num_register_tokens: int = 4
    weights_dir: str | None = None

    def __post_init__(self) -> None:
        w = "model config vit"
        for name in ("hidden_size", "num_layers", "num_heads", "intermediate_size", "patch_size"):
            _check_int(w, name, getattr(self, name))
        _check_int(w, "num_register_tokens", self.num_register_tokens, lo=0)
        if self.hidden_size % self.num_heads:
            _fail(w, "hidden_size", self.hidden_size, f"must be divisible by num_heads={self.num_heads!r}")
        if (self.hidden_size // self.num_heads) % 4:
            _fail(w, "hidden_size", self.hidden_size, "must give a head size divisible by 4 (2D RoPE)")
        if self.weights_dir is not None and not isinstance(self.weights_dir, str):
            _fail(w, "weights_dir", self.weights_dir, "must be a directory path or null")


@dataclass(frozen=True)
class ModelConfig:
    """Everything that shapes the policy network. Units: metres, radians, seconds.

    Inputs: ``history`` frames (oldest first) of ``image_size`` x ``image_size``
    RGB at 5 Hz. Outputs: per horizon in ``horizons`` (steps of 0.2 s, heads I,
    S, M, L) ``anchors_per_horizon`` scored trajectories, plus the query-free
    head of ``qf_steps`` steps; ``final_modes`` after NMS on head L.

    Loss weights (the paper gives no numbers): the score BCE is summed over the K anchors
    (about 3-4.5 nats at initialisation, near 0 once the positive is found), so
    ``score_loss_weight`` 0.1 puts it on the scale of the per-horizon regression (smooth L1
    in metres, ~0.05-0.5 early on). ``smooth_l1_beta`` 0.1 m: quadratic only within 10 cm,
    so small errors keep a useful gradient.

    ``architecture``: ``mimic`` (this policy) or a regression baseline (``vint``,
    ``citywalker``), which reads the backbone, history, image size, ``hidden``,
    ``heads``, ``ffn_mult``, ``dropout`` and ``horizons`` (T) fields and uses
    ``decoder_layers`` as its transformer encoder's depth. ``loss_heads``: the
    heads the loss trains (the head ablation; default all of I, S, M, L and QF).
    """

    backbone: str = "dinov3"
    pretrained: bool = False
    freeze_backbone: bool = False
    vit: ViTConfig = field(default_factory=ViTConfig)
    cnn_channels: tuple[int, ...] = (32, 64, 128, 256)
    history: int = 16
    image_size: int = 256
    hidden: int = 512
    decoder_layers: int = 4
    heads: int = 8
    ffn_mult: int = 4
    dropout: float = 0.1
    fine_grid: int = 8
    #: 0: a history frame's coarse token is its global embedding (the paper's); g > 0: plus its patch
    #: grid average-pooled to g x g, so where things are in each earlier frame (a person moving across
    #: the view) reaches the decoder (the ``cpu-small-hg`` preset)
    coarse_grid: int = 0
    #: with ``coarse_grid``: 0, every grid cell brings all of the backbone's patch channels; c > 0, each
    #: cell's channels are first squeezed to c by one layer shared by the cells (fewer inputs to learn
    #: from: the ``cpu-small-hg8`` preset)
    coarse_grid_channels: int = 0
    anchors_per_horizon: int = 64
    horizons: tuple[int, ...] = (5, 10, 20, 40)
    qf_steps: int = 10
    goal_mask_p: float = 0.5
    token_mask_p: float = 0.2
    score_loss_weight: float = 0.1
    smooth_l1_beta: float = 0.1
    nms_threshold_m: float = 2.0
    final_modes: int = 6
    architecture: str = "mimic"
    loss_heads: tuple[str, ...] = LOSS_HEADS

    def __post_init__(self) -> None:
        w = "model config"
        # JSON gives lists; the config keeps tuples so it stays hashable and frozen.
        for name in ("cnn_channels", "horizons", "loss_heads"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))
        if isinstance(self.vit, dict):
            object.__setattr__(self, "vit", ViTConfig(**self.vit))
        if self.backbone not in BACKBONES:
            _fail(w, "backbone", self.backbone, f"is not one of {', '.join(BACKBONES)}")
        if self.architecture not in ARCHITECTURES:
            _fail(w, "architecture", self.architecture, f"is not one of {', '.join(ARCHITECTURES)}")
        if (
            not isinstance(self.loss_heads, tuple)
            or not self.loss_heads
            or any(h not in LOSS_HEADS for h in self.loss_heads)
            or len(set(self.loss_heads)) != len(self.loss_heads)
        ):
            _fail(
                w,
                "loss_heads",
                self.loss_heads,
                f"must be a non-empty list of distinct heads among {', '.join(LOSS_HEADS)}",
            )
        for name in ("pretrained", "freeze_backbone"):
            if not isinstance(getattr(self, name), bool):
                _fail(w, name, getattr(self, name), "must be true or false")
        if not isinstance(self.vit, ViTConfig):
            _fail(w, "vit", self.vit, "must be a ViTConfig")
        if not isinstance(self.cnn_channels, tuple) or not self.cnn_channels:
            _fail(w, "cnn_channels", self.cnn_channels, "must be a non-empty list of integers")
        for c in self.cnn_channels:
            _check_int(w, "cnn_channels", c)
        for name in (
            "history",
            "image_size",
            "hidden",
            "decoder_layers",
            "heads",
            "ffn_mult",
            "fine_grid",
            "anchors_per_horizon",
            "qf_steps",
            "final_modes",
        ):
            _check_int(w, name, getattr(self, name))
        _check_int(w, "coarse_grid", self.coarse_grid, lo=0)
        _check_int(w, "coarse_grid_channels", self.coarse_grid_channels, lo=0)
        if self.coarse_grid_channels and not self.coarse_grid:
            _fail(w, "coarse_grid_channels", self.coarse_grid_channels, "needs coarse_grid > 0")
        if self.hidden % self.heads:
            _fail(w, "hidden", self.hidden, f"must be divisible by heads={self.heads!r}")
        multiple = self.image_multiple
        if self.image_size % multiple:
            _fail(
                w, "image_size", self.image_size, f"must be a multiple of {multiple} for the {self.backbone} backbone"
            )
        grid = self.image_size // self.patch_stride
        if grid < self.fine_grid:
            _fail(
                w,
                "fine_grid",
                self.fine_grid,
                f"is larger than the backbone's {grid}x{grid} patch grid at image_size={self.image_size!r}",
            )
        if self.coarse_grid and self.architecture != "mimic":
            _fail(w, "coarse_grid", self.coarse_grid, f"is for the mimic architecture, not {self.architecture}")
        if self.coarse_grid > grid:
            _fail(
                w,
                "coarse_grid",
                self.coarse_grid,
                f"is larger than the backbone's {grid}x{grid} patch grid at image_size={self.image_size!r}",
            )
        if (
            not isinstance(self.horizons, tuple)
            or len(self.horizons) != len(HEAD_NAMES)
            or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.horizons)
            or list(self.horizons) != sorted(set(self.horizons))
        ):
            _fail(w, "horizons", self.horizons, "must be 4 strictly increasing positive step counts (I, S, M, L)")
        if self.qf_steps > self.horizons[-1]:
            _fail(w, "qf_steps", self.qf_steps, f"must be <= the longest horizon {self.horizons[-1]}")
        if self.final_modes > self.anchors_per_horizon:
            _fail(w, "final_modes", self.final_modes, f"must be <= anchors_per_horizon={self.anchors_per_horizon!r}")
        for name in ("dropout", "goal_mask_p", "token_mask_p"):
            _check_prob(w, name, getattr(self, name))
        for name in ("score_loss_weight", "smooth_l1_beta", "nms_threshold_m"):
            _check_nonneg(w, name, getattr(self, name))
        if self.pretrained and self.backbone == "small-cnn":
            _fail(w, "pretrained", self.pretrained, "has no weights for the small-cnn backbone")
        if self.pretrained and self.backbone == "dinov3" and not self.vit.weights_dir:
            _fail(w, "pretrained", self.pretrained, "needs vit.weights_dir (a local DINOv3 directory)")

    # -- derived sizes -------------------------------------------------------------------------

    @property
    def future_steps(self) -> int:
        """T: the longest horizon in 0.2 s steps (40 = 8 s in the paper)."""
        return self.horizons[-1]

    @property
    def head_steps(self) -> dict[str, int]:
        """Head name -> its horizon in steps, e.g. ``{"I": 5, "S": 10, "M": 20, "L": 40}``."""
        return dict(zip(HEAD_NAMES, self.horizons))

    @property
    def fine_tokens(self) -> int:
        return self.fine_grid * self.fine_grid

    @property
    def context_tokens(self) -> int:
        """Tokens the decoder attends to: history coarse + fine + goal + camera + ego."""
        return self.history + self.fine_tokens + 3

    @property
    def patch_stride(self) -> int:
        """Pixels per cell of the backbone's patch-feature grid."""
        if self.backbone == "dinov3":
            return self.vit.patch_size
        if self.backbone == "efficientnet-lite0":
            return 16  # the grid is taken at stride 16 (112 channels), the global head at 32
        return 2 ** len(self.cnn_channels)

    @property
    def image_multiple(self) -> int:
        """``image_size`` must be a multiple of this (the backbone's total stride)."""
        return 32 if self.backbone == "efficientnet-lite0" else self.patch_stride

    # -- serialisation -------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["cnn_channels"] = list(self.cnn_channels)
        d["horizons"] = list(self.horizons)
        for name, default in OPTIONAL_DEFAULTS.items():
            if getattr(self, name) == default:
                del d[name]
            elif isinstance(d[name], tuple):
                d[name] = list(d[name])
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "model config") -> ModelConfig:
        if not isinstance(d, dict):
            raise ConfigError(f"{where}: expected a JSON object, got {type(d).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}")
        d = dict(d)
        if isinstance(d.get("vit"), dict):
            vit_known = {f.name for f in dataclasses.fields(ViTConfig)}
            bad = sorted(set(d["vit"]) - vit_known)
            if bad:
                raise ConfigError(f"{where}: unknown vit field(s) {', '.join(map(repr, bad))}")
            d["vit"] = ViTConfig(**d["vit"])
        return cls(**d)

    @classmethod
    def from_json(cls, text_or_path: str | Path) -> ModelConfig:
        """Parse JSON text, or read it from a path (a ``Path`` or a string naming a file)."""
        where = "model config"
        text = str(text_or_path)
        if isinstance(text_or_path, Path) or (
            isinstance(text_or_path, str) and not text_or_path.lstrip().startswith("{")
        ):
            path = Path(text_or_path)
            where = str(path)
            try:
                text = path.read_text()
            except OSError as e:
                raise ConfigError(f"{path}: cannot read the model config ({e.strerror})") from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError(f"{where}: not valid JSON ({e.msg} at line {e.lineno})") from None
        return cls.from_dict(d, where)

    def config_hash(self) -> str:
        """16 hex digits of the SHA-256 of the canonical JSON (what predictions cite)."""
        canon = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canon.encode()).hexdigest()[:16]

    def replace(self, **changes: Any) -> ModelConfig:
        return dataclasses.replace(self, **changes)


def config_hash(config: ModelConfig) -> str:
    return config.config_hash()


PRESETS: dict[str, ModelConfig] = {
    "paper": ModelConfig(),
    "cpu-small": ModelConfig(
        backbone="efficientnet-lite0",
        pretrained=True,
        freeze_backbone=True,
        history=8,
        image_size=128,
        hidden=128,
        decoder_layers=2,
        heads=4,
        ffn_mult=2,
        dropout=0.1,
        anchors_per_horizon=32,
    ),
    "tiny": ModelConfig(
        backbone="small-cnn",
        cnn_channels=(8, 16, 32),
        history=4,
        image_size=64,
        hidden=32,
        decoder_layers=2,
        heads=2,
        ffn_mult=2,
        dropout=0.0,
        anchors_per_horizon=8,
    ),
}
# cpu-small whose history frames each bring a 4 x 4 summary of where things are in them (``coarse_grid``)
PRESETS["cpu-small-hg"] = PRESETS["cpu-small"].replace(coarse_grid=4)
# the same grid with each cell squeezed to 8 channels (128 inputs per frame instead of 1792)
PRESETS["cpu-small-hg8"] = PRESETS["cpu-small-hg"].replace(coarse_grid_channels=8)


def preset(name: str) -> ModelConfig:
    """The preset called ``name`` (``paper``, ``cpu-small``, ``tiny``, ``cpu-small-hg``, ``cpu-small-hg8``)."""
    if name not in PRESETS:
        raise ConfigError(f"model config: preset={name!r} is not one of {', '.join(PRESETS)}")
    return PRESETS[name]
