"""One training run's settings, :class:`TrainConfig` (torch-free: ``mimic train``'s options take their
defaults from it without importing the loop).

:data:`TRAIN_DEFAULTS` holds each field's default (the source of ``mimic train``'s option defaults and
of the experiment scales' training sizes).
"""

from __future__ import annotations

import os
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import TYPE_CHECKING

from mimic_core.errors import ConfigError

if TYPE_CHECKING:
    from mimic_core.model.config import ModelConfig


@dataclass(frozen=True)
class TrainConfig:
    """One training run. lr is the peak learning rate (after ``warmup_steps``), decayed by a cosine
    to ``lr * min_lr_ratio`` at ``max_steps``; intervals in steps; ``model`` overrides fields of the preset."""

    catalog: str
    out: str
    preset: str = "cpu-small"
    model: dict = field(default_factory=dict)
    expansions: str | None = None
    corrective_ratio: float = 0.25
    #: ``mimic collect-online`` folders (DAgger's aggregate over rounds): the policy's own closed-loop
    #: states, labelled by the privileged expert, mixed into every batch at ``online_ratio``
    online: tuple[str, ...] | None = None
    online_ratio: float = 0.25
    #: balanced online samples: a yielding one weighs at most this many times another online one
    yield_weight_max: float = 5.0
    #: a run or checkpoint directory whose weights and anchors a new run starts from (fine-tuning)
    init_from: str | None = None
    relight: bool = False
    #: loss weight of a sample: ``catalog`` (its catalog weight) or ``uniform``
    sample_weights: str = "catalog"
    logs: tuple[str, ...] | None = None
    cache_dir: str | None = None
    anchors: str | None = None
    max_steps: int = 1000
    batch_size: int = 32
    lr: float = 5e-4
    min_lr_ratio: float = 0.1
    warmup_steps: int = 50
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    eval_interval: int = 100
    eval_samples: int = 256
    ckpt_interval: int = 100
    keep_checkpoints: int = 2
    log_interval: int = 10
    seed: int = 0
    #: loader worker processes; 0 keeps up on a CPU (benchmarks/bench_loader.py), raise it for a fast GPU step
    workers: int = 0
    threads: int | None = None
    device: str = "cpu"
    #: with a frozen backbone, train on its cached outputs (:mod:`.feature_cache`)
    backbone_cache: bool = True

    def __post_init__(self) -> None:
        def bad(name, why):
            raise ConfigError(f"train config: {name}={getattr(self, name)!r} {why}")

        for name in (
            "max_steps",
            "batch_size",
            "eval_interval",
            "eval_samples",
            "ckpt_interval",
            "keep_checkpoints",
            "log_interval",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                bad(name, "must be an integer >= 1")
        if isinstance(self.warmup_steps, bool) or not isinstance(self.warmup_steps, int) or self.warmup_steps < 0:
            bad("warmup_steps", "must be an integer >= 0")
        if not (isinstance(self.lr, (int, float)) and 0 < self.lr < 1):
            bad("lr", "must be a number in (0, 1)")
        if not 0 <= self.min_lr_ratio <= 1:
            bad("min_lr_ratio", "must be in [0, 1]")
        if not self.weight_decay >= 0:
            bad("weight_decay", "must be >= 0")
        if not self.grad_clip >= 0:
            bad("grad_clip", "must be >= 0 (0 = no clipping)")
        if not 0 <= self.corrective_ratio <= 1:
            bad("corrective_ratio", "must be in [0, 1]")
        if not 0 <= self.online_ratio <= 1 or (self.expansions and self.corrective_ratio + self.online_ratio > 1):
            bad("online_ratio", "must be in [0, 1] and, with expansions, at most 1 - corrective_ratio")
        if not 1 <= self.yield_weight_max <= 100:
            bad("yield_weight_max", "must be in [1, 100]")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            bad("workers", "must be an integer >= 0")
        if self.device not in ("cpu", "cuda", "auto"):
            bad("device", "must be cpu, cuda or auto")
        for name in ("logs", "online"):
            v = getattr(self, name)
            if isinstance(v, (str, os.PathLike)):
                object.__setattr__(self, name, (str(v),))
            elif v is not None and not isinstance(v, tuple):
                object.__setattr__(self, name, tuple(str(p) for p in v))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["logs"] = list(self.logs) if self.logs is not None else None
        d["online"] = list(self.online) if self.online is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"train config: unknown field(s) {', '.join(map(repr, unknown))}")
        d = dict(d)
        for name in ("logs", "online"):
            if d.get(name) is not None:
                d[name] = tuple(d[name])
        return cls(**d)

    def model_config(self) -> ModelConfig:
        from mimic_core.model import preset

        try:
            return preset(self.preset).replace(**self.model)
        except TypeError as e:
            raise ConfigError(
                f"train config: model overrides {self.model!r} do not fit the model config ({e})"
            ) from None


#: each TrainConfig field's plain default (left out: ``catalog`` and ``out``, which have none, and ``model``, an
#: empty dict of preset overrides made per config)
TRAIN_DEFAULTS: dict = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}

__all__ = ["TRAIN_DEFAULTS", "TrainConfig"]
