"""Single-mode regression baselines shaped like ViNT and CityWalker (the paper's ViNT* and CityWalker* rows).

Both read the same batches as the MIMIC policy (the train data contract; with a
frozen backbone the cached per-frame ``backbone_global`` instead of images) and
predict one trajectory ``(B, T, 3)`` [x m, y m, psi rad] at 5 Hz from 0.2 s in
the current ego frame. Neither has anchors, scores or several modes: as
predictions they are the ``final`` head with one mode of score 1.

- :class:`ViNTPolicy` (after ViNT): one token per history frame (the backbone's
  global feature, LayerNorm, linear, plus a learned position per slot) and one
  goal token (an MLP of ``[d/10, cos phi, sin phi]``) go through a transformer
  encoder; its output tokens, flattened, go through an MLP to all T waypoints
  at once. No robot state enters (ViNT conditions on images and the goal only).
- :class:`CityWalkerPolicy` (after CityWalker): the same frame tokens, one token
  per past position (that history frame's x, y in the current ego frame) and
  the goal token, both through a polar embedding (range as sinusoids of
  several frequencies, bearing as cos/sin), and one learned action token go
  through a transformer encoder; the action token's output gives T waypoint
  *deltas* that are summed (cumsum) into the trajectory, and an arrival logit
  (whether the robot reaches the goal within the horizon).

Outputs are normalised the way ViNT normalises its actions, by a nominal
waypoint spacing (:data:`STEP_SCALE_M`, 1 m/s at 5 Hz): the networks regress
values of order one. ``decoder_layers`` of the config is the encoder's depth.

Loss (:func:`regression_loss`): smooth L1 (``smooth_l1_beta``) over the valid
steps as the MIMIC loss's regression term, sample-weighted; CityWalker adds
:data:`ARRIVAL_LOSS_WEIGHT` x the arrival BCE. The arrival target is 1 when a
valid ground-truth step lies within :data:`ARRIVAL_RADIUS_M` of the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from ..errors import ConfigError
from .anchors import Anchors
from .config import ModelConfig
from .encoder import GOAL_SCALE, BackboneModule, mlp
from .loss import loss_targets, trajectory_error, weighted_mean
from .policy import FEATURE_KEYS, FrameInputs

STEP_S = 0.2
#: nominal waypoint spacing: 1 m/s and 1 rad/s over one 0.2 s step
STEP_SCALE_M = 0.2
ARRIVAL_RADIUS_M = 1.0
ARRIVAL_LOSS_WEIGHT = 0.1
#: polar embedding: range frequencies 2^k / 10 per metre, k = 0 .. POLAR_FREQUENCIES-1
POLAR_FREQUENCIES = 6


@dataclass
class RegressionOutput:
    """``trajs (B, T, 3)`` x, y m, psi rad in the ego frame; ``arrival (B,)`` logits or None."""

    trajs: torch.Tensor
    arrival: torch.Tensor | None = None


class RegressionFrameEncoder(BackboneModule):
    """``images (N, 3, H, W) uint8 -> frame tokens (N, D), None``: the backbone's global feature,
    LayerNorm, linear (the second output keeps the MIMIC frame encoder's shape for streaming)."""

    def __init__(self, config: ModelConfig, load_pretrained: bool = True):
        super().__init__(config, load_pretrained=load_pretrained)
        dg = self.backbone.global_dim
        self.coarse_proj = nn.Sequential(nn.LayerNorm(dg), nn.Linear(dg, config.hidden))

    def forward(self, images: torch.Tensor, fine: bool = True) -> tuple[torch.Tensor, None]:
        glob, _patches = self.run_backbone(images)
        return self.coarse_proj(glob), None


def transformer_encoder(config: ModelConfig) -> nn.TransformerEncoder:
    d = config.hidden
    layer = nn.TransformerEncoderLayer(
        d,
        config.heads,
        dim_feedforward=config.ffn_mult * d,
        dropout=config.dropout,
        activation="gelu",
        batch_first=True,
        norm_first=True,
    )
    return nn.TransformerEncoder(layer, config.decoder_layers, norm=nn.LayerNorm(d), enable_nested_tensor=False)


def polar_features(d: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Range ``d`` (...,) m and bearing cos/sin (...,) -> (..., 2 + 2 F): cos, sin, then sin and cos
    of ``d * 2^k / 10`` for k < F."""
    freqs = (2.0 ** torch.arange(POLAR_FREQUENCIES, device=d.device, dtype=d.dtype)) / 10.0
    arg = d.unsqueeze(-1) * freqs
    return torch.cat([cos.unsqueeze(-1), sin.unsqueeze(-1), torch.sin(arg), torch.cos(arg)], dim=-1)


def polar_of_xy(xy: torch.Tensor) -> torch.Tensor:
    """Points (..., 2) m -> :func:`polar_features` (bearing 0 at the origin)."""
    d = torch.linalg.vector_norm(xy, dim=-1)
    safe = d.clamp(min=1e-6)
    near = d < 1e-6
    cos = torch.where(near, torch.ones_like(d), xy[..., 0] / safe)
    sin = torch.where(near, torch.zeros_like(d), xy[..., 1] / safe)
    return polar_features(d, cos, sin)


class RegressionPolicy(FrameInputs, nn.Module):
    """Shared by the two baselines: the frame encoder, the batch path, one final mode.

    ``anchors`` are not used by the network; they are kept so a checkpoint has the same files
    as a MIMIC one (and the viewers can still draw the run's anchor set)."""

    architecture = ""

    def __init__(self, config: ModelConfig, anchors: Anchors | None = None, load_pretrained: bool = True):
        super().__init__()
        if not isinstance(config, ModelConfig):
            raise ConfigError(f"{type(self).__name__}: config must be a ModelConfig, got {type(config).__name__}")
        if config.architecture != self.architecture:
            raise ConfigError(
                f"{type(self).__name__}: config architecture={config.architecture!r}, expected {self.architecture!r}"
            )
        self.config = config
        self.anchors = anchors
        self.frame_encoder = RegressionFrameEncoder(config, load_pretrained=load_pretrained)
        self.frame_pos = nn.Parameter(torch.randn(config.history, config.hidden) * 0.02)
        self.goal_mlp = mlp(self.goal_features, config.hidden, config.hidden)
        self.encoder = transformer_encoder(config)

    goal_features = 3

    def goal_input(self, goal: torch.Tensor) -> torch.Tensor:
        return goal * torch.tensor(GOAL_SCALE, device=goal.device, dtype=goal.dtype)

    def forward(
        self,
        batch: dict[str, torch.Tensor],
        generator: torch.Generator | None = None,
        mask_tokens: bool | None = None,
        all_layers: bool = True,
        token_mask: torch.Tensor | None = None,
    ) -> RegressionOutput:
        """Batch -> :class:`RegressionOutput`. ``generator``, ``mask_tokens``, ``all_layers`` and
        ``token_mask`` are accepted for the MIMIC policy's signature (no token masking, one output),
        so a distributed run steps either kind alike."""
        self.check_batch(batch)
        if FEATURE_KEYS[0] in batch:
            coarse = self.frame_encoder.coarse_proj(batch[FEATURE_KEYS[0]])
        else:
            images = batch["images"]
            b, t = images.shape[:2]
            coarse = self.frame_encoder(images.reshape(b * t, *images.shape[2:]))[0].reshape(b, t, -1)
        return self.decode(coarse, None, batch["frame_dt"], batch["ego"], batch["goal"], batch["camera"])

    def decode(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor | None,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
        token_mask: torch.Tensor | None = None,
        all_layers: bool = True,
    ) -> RegressionOutput:  # pragma: no cover - each baseline has its own
        raise NotImplementedError

    def final_modes(self, output: RegressionOutput) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The one trajectory as the final mode: trajs (B, 1, T, 3), scores (B, 1) = 1, idx (B, 1) = -1."""
        trajs = output.trajs.unsqueeze(1)
        b = trajs.shape[0]
        return (
            trajs,
            torch.ones((b, 1), dtype=trajs.dtype, device=trajs.device),
            torch.full((b, 1), -1, dtype=torch.long, device=trajs.device),
        )

    def parameter_counts(self) -> dict[str, int]:
        backbone = sum(p.numel() for p in self.frame_encoder.backbone.parameters())
        return {
            "backbone": backbone,
            "total": self.num_parameters(),
            "trainable": self.num_parameters(trainable_only=True),
        }


class ViNTPolicy(RegressionPolicy):
    """Frame tokens + a goal token -> transformer encoder -> flattened -> MLP -> T waypoints."""

    architecture = "vint"

    def __init__(self, config: ModelConfig, anchors: Anchors | None = None, load_pretrained: bool = True):
        super().__init__(config, anchors, load_pretrained)
        d, t = config.hidden, config.future_steps
        self.goal_pos = nn.Parameter(torch.randn(d) * 0.02)
        self.head = mlp((config.history + 1) * d, 2 * d, 3 * t)
        self.register_buffer(
            "step_scale", STEP_SCALE_M * torch.arange(1, t + 1, dtype=torch.float32).unsqueeze(-1), persistent=False
        )

    def decode(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor | None,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
        token_mask: torch.Tensor | None = None,
        all_layers: bool = True,
    ) -> RegressionOutput:
        """coarse (B, T_h, D) frame tokens, goal (B, 3) -> trajs (B, T, 3); the rest unused."""
        b = coarse.shape[0]
        goal_tok = (self.goal_mlp(self.goal_input(goal)) + self.goal_pos).unsqueeze(1)
        tokens = self.encoder(torch.cat([coarse + self.frame_pos, goal_tok], dim=1))
        raw = self.head(tokens.reshape(b, -1)).reshape(b, -1, 3)
        return RegressionOutput(raw * self.step_scale)  # waypoint k ~ k steps at the nominal speed


class CityWalkerPolicy(RegressionPolicy):
    """Frame tokens + polar past-position tokens + a polar goal token + an action token ->
    transformer encoder -> waypoint deltas (summed) and an arrival logit."""

    architecture = "citywalker"
    goal_features = 2 + 2 * POLAR_FREQUENCIES

    def __init__(self, config: ModelConfig, anchors: Anchors | None = None, load_pretrained: bool = True):
        super().__init__(config, anchors, load_pretrained)
        d, t = config.hidden, config.future_steps
        self.position_mlp = mlp(self.goal_features, d, d)
        self.position_pos = nn.Parameter(torch.randn(config.history, d) * 0.02)
        self.action_token = nn.Parameter(torch.randn(d) * 0.02)
        self.type_embed = nn.Parameter(torch.randn(4, d) * 0.02)  # frame, position, goal, action
        self.waypoint_head = mlp(d, 2 * d, 3 * t)
        self.arrival_head = mlp(d, d, 1)

    def goal_input(self, goal: torch.Tensor) -> torch.Tensor:
        return polar_features(goal[:, 0], goal[:, 1], goal[:, 2])

    def decode(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor | None,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
        token_mask: torch.Tensor | None = None,
        all_layers: bool = True,
    ) -> RegressionOutput:
        """coarse (B, T_h, D) frame tokens, ego (B, T_h, 4) (x, y of each history frame used),
        goal (B, 3) -> trajs (B, T, 3) (cumsum of the deltas), arrival (B,) logits."""
        b = coarse.shape[0]
        te = self.type_embed
        frames = coarse + self.frame_pos + te[0]
        positions = self.position_mlp(polar_of_xy(ego[..., 2:4])) + self.position_pos + te[1]
        goal_tok = (self.goal_mlp(self.goal_input(goal)) + te[2]).unsqueeze(1)
        action = (self.action_token + te[3]).expand(b, 1, -1)
        out = self.encoder(torch.cat([frames, positions, goal_tok, action], dim=1))[:, -1]
        deltas = self.waypoint_head(out).reshape(b, -1, 3) * STEP_SCALE_M
        return RegressionOutput(torch.cumsum(deltas, dim=1), self.arrival_head(out).squeeze(-1))


def arrival_targets(future: torch.Tensor, valid: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """1.0 where a valid ground-truth step (B, T) lies within :data:`ARRIVAL_RADIUS_M` of the goal
    (``goal (B, 3)`` = d, cos, sin in the ego frame), or the goal is already that close; else 0.0."""
    goal_xy = goal[:, :1] * goal[:, 1:3]
    near = torch.linalg.vector_norm(future[..., :2] - goal_xy.unsqueeze(1), dim=-1) < ARRIVAL_RADIUS_M
    return ((near & valid).any(dim=1) | (goal[:, 0] < ARRIVAL_RADIUS_M)).to(future.dtype)


def regression_loss(
    output: RegressionOutput, batch: dict[str, torch.Tensor], config: ModelConfig
) -> tuple[torch.Tensor, dict[str, float]]:
    """``(loss, parts)``: the sample-weighted smooth L1 over the valid steps (``reg``), plus for
    CityWalker ``ARRIVAL_LOSS_WEIGHT`` x the arrival BCE (``arrival``); ``loss`` and ``loss_last``."""
    future, valid, weight = loss_targets(batch)
    steps = output.trajs.shape[1]
    reg = weighted_mean(
        trajectory_error(output.trajs, future[:, :steps], valid[:, :steps], config.smooth_l1_beta),
        weight,
        valid[:, :steps].any(dim=1),
    )
    loss = reg
    parts = {"reg": float(reg.detach())}
    if output.arrival is not None:
        target = arrival_targets(future[:, :steps], valid[:, :steps], batch["goal"])
        bce = F.binary_cross_entropy_with_logits(output.arrival, target, reduction="none")
        bce = weighted_mean(bce, weight, torch.ones_like(target, dtype=torch.bool))
        loss = loss + ARRIVAL_LOSS_WEIGHT * bce
        parts["arrival"] = float(bce.detach())
    parts["loss"] = parts["loss_last"] = float(loss.detach())
    return loss, parts


def arrival_probability(output: RegressionOutput) -> torch.Tensor | None:
    """(B,) sigmoid of the arrival logit, or None for a policy without one."""
    return None if output.arrival is None else torch.sigmoid(output.arrival)


__all__ = [
    "ARRIVAL_RADIUS_M",
    "CityWalkerPolicy",
    "RegressionOutput",
    "RegressionPolicy",
    "ViNTPolicy",
    "arrival_probability",
    "arrival_targets",
    "polar_features",
    "regression_loss",
]
