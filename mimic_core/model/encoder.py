"""The encoder: images and robot state -> the decoder's context tokens.

Two halves, split where streaming inference caches:

- :class:`FrameEncoder` (per frame, no time dependence): backbone -> the frame's
  coarse embedding ``(D,)`` (global embedding, LayerNorm, linear; with
  ``coarse_grid`` g > 0 plus the patch grid average-pooled to ``g x g``, each
  cell squeezed to ``coarse_grid_channels`` channels where that is > 0,
  flattened, LayerNorm, linear) and its fine tokens ``(G*G, D)`` (patch grid
  average-pooled to ``G x G``, LayerNorm, linear). A history frame's coarse
  embedding does not change as time moves on, so a stream encodes each frame
  once.
- :class:`ContextEncoder` (per step): FiLM of each history frame's coarse
  embedding by its time offset (``e * (1 + gamma(dt)) + beta(dt)``), the current
  frame's fine tokens plus a learned grid position, MLP tokens for the goal, the
  camera vector and the ego-state history, a learned type embedding per token
  kind, and token masking.

Context layout, ``N = T_h + G*G + 3`` tokens: ``[coarse_0 .. coarse_{T_h-1},
fine_0 .. fine_{G*G-1}, goal, camera, ego]``.

Token masking (training only): a masked token's content is replaced by a
learned mask embedding (its type and position embeddings stay), so the model
learns to act without it; the goal with ``goal_mask_p``, every other token
independently with ``token_mask_p``.
"""

from __future__ import annotations

import math
from typing import Self

import torch
from torch import nn

from .backbones import build_backbone, pool_patch_grid
from .config import ModelConfig

# Fixed input scales so the MLPs see values of order one: v/2 m/s, w rad/s, x/10 m, y/10 m.
EGO_SCALE = (0.5, 1.0, 0.1, 0.1)
GOAL_SCALE = (0.1, 1.0, 1.0)  # d/10 m, cos phi, sin phi
FRAME_PERIOD_S = 0.2  # 5 Hz history

TOKEN_TYPES = ("coarse", "fine", "goal", "camera", "ego")


def mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))


class BackboneModule(nn.Module):
    """The config's backbone (``self.backbone``), frozen when the config says so: then it keeps its
    BatchNorm statistics, skips dropout and runs without gradients. The frame encoders of MIMIC and of
    the regression baselines build their projections on it."""

    def __init__(self, config: ModelConfig, load_pretrained: bool = True):
        super().__init__()
        self.backbone = build_backbone(config, load_pretrained=load_pretrained)
        self.frozen = config.freeze_backbone
        if self.frozen:
            self.backbone.requires_grad_(False)

    def train(self, mode: bool = True) -> Self:
        super().train(mode)
        if self.frozen:  # a frozen backbone keeps its BatchNorm statistics and skips dropout
            self.backbone.eval()
        return self

    def run_backbone(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.frozen:
            with torch.no_grad():
                return self.backbone(images)
        return self.backbone(images)


class FrameEncoder(BackboneModule):
    """``images (N, 3, H, W) uint8 -> coarse (N, D), fine (N, G*G, D)`` float32."""

    def __init__(self, config: ModelConfig, load_pretrained: bool = True):
        super().__init__(config, load_pretrained=load_pretrained)
        self.config = config
        d = config.hidden
        self.coarse_proj = nn.Sequential(nn.LayerNorm(self.backbone.global_dim), nn.Linear(self.backbone.global_dim, d))
        self.fine_proj = nn.Sequential(nn.LayerNorm(self.backbone.patch_dim), nn.Linear(self.backbone.patch_dim, d))
        g = config.coarse_grid
        if g:
            # The global embedding pools away where things are; a small grid keeps it, so that the
            # history shows how a person moved. Zero-initialised: training starts from the global one.
            ch = config.coarse_grid_channels
            pd = self.backbone.patch_dim
            self.coarse_grid_cell: nn.Module = (
                nn.Sequential(nn.LayerNorm(pd), nn.Linear(pd, ch)) if ch else nn.Identity()
            )
            n = (ch or pd) * g * g
            self.coarse_grid_proj = nn.Sequential(nn.LayerNorm(n), nn.Linear(n, d))
            nn.init.zeros_(self.coarse_grid_proj[-1].weight)
            nn.init.zeros_(self.coarse_grid_proj[-1].bias)

    def forward(self, images: torch.Tensor, fine: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        glob, patches = self.run_backbone(images)
        coarse = self.encode_coarse(glob, patches)
        if not fine:
            return coarse, None
        return coarse, self.pool_fine(patches)

    def encode_coarse(self, glob: torch.Tensor, patches: torch.Tensor | None) -> torch.Tensor:
        """``glob (N, Dg)``, ``patches (N, Dp, h, w)`` (read only with ``coarse_grid``) -> coarse (N, D)."""
        coarse = self.coarse_proj(glob)
        c = self.config
        if not c.coarse_grid:
            return coarse
        assert patches is not None, "coarse_grid needs every frame's patch grid"
        grid = pool_patch_grid(patches, c.coarse_grid, c.image_size // c.patch_stride)
        return coarse + self.coarse_grid_proj(self.coarse_grid_cell(grid).flatten(1))

    def pool_fine(self, patches: torch.Tensor) -> torch.Tensor:
        """Patch grid (N, Dp, h, w) -> fine tokens (N, G*G, D)."""
        c = self.config
        return self.fine_proj(pool_patch_grid(patches, c.fine_grid, c.image_size // c.patch_stride))


def draw_token_mask(
    batch: int, config: ModelConfig, generator: torch.Generator | None = None, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """``(B, N)`` bool, True = masked: goal with ``goal_mask_p``, others with ``token_mask_p``."""
    n = config.context_tokens
    u = torch.rand((batch, n), generator=generator, device=device)
    p = torch.full((n,), config.token_mask_p, device=device)
    p[goal_index(config)] = config.goal_mask_p
    return u < p


def goal_index(config: ModelConfig) -> int:
    return config.history + config.fine_tokens


class ContextEncoder(nn.Module):
    """Per-step context assembly (see the module docstring); all weights here are small."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        d = config.hidden
        self.film = mlp(1, d, 2 * d)
        nn.init.zeros_(self.film[-1].weight)  # FiLM starts as the identity
        nn.init.zeros_(self.film[-1].bias)
        self.fine_pos = nn.Parameter(torch.randn(config.fine_tokens, d) * 0.02)
        self.goal_mlp = mlp(3, d, d)
        self.camera_mlp = mlp(16, d, d)
        self.ego_mlp = mlp(config.history * 4, d, d)
        self.type_embed = nn.Parameter(torch.randn(len(TOKEN_TYPES), d) * 0.02)
        self.mask_embed = nn.Parameter(torch.randn(d) * 0.02)
        self.register_buffer("ego_scale", torch.tensor(EGO_SCALE), persistent=False)
        self.register_buffer("goal_scale", torch.tensor(GOAL_SCALE), persistent=False)
        types = [0] * config.history + [1] * config.fine_tokens + [2, 3, 4]
        self.register_buffer("token_types", torch.tensor(types), persistent=False)
        self.time_scale = 1.0 / (FRAME_PERIOD_S * config.history)

    def forward(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
        token_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """coarse (B, T_h, D), fine (B, G*G, D), frame_dt (B, T_h) s, ego (B, T_h, 4), goal (B, 3),
        camera (B, 16), token_mask (B, N) bool or None -> context (B, N, D)."""
        b = coarse.shape[0]
        gamma, beta = self.film((frame_dt * self.time_scale).unsqueeze(-1)).chunk(2, dim=-1)
        coarse = coarse * (1.0 + gamma) + beta
        fine = fine + self.fine_pos
        goal_tok = self.goal_mlp(goal * self.goal_scale).unsqueeze(1)
        camera_tok = self.camera_mlp(camera).unsqueeze(1)
        ego_tok = self.ego_mlp((ego * self.ego_scale).reshape(b, -1)).unsqueeze(1)
        tokens = torch.cat([coarse, fine, goal_tok, camera_tok, ego_tok], dim=1)
        if token_mask is not None:
            tokens = torch.where(token_mask.unsqueeze(-1), self.mask_embed.expand_as(tokens), tokens)
        return tokens + self.type_embed[self.token_types]


def context_token_count(config: ModelConfig) -> int:
    return config.context_tokens


def score_prior_bias(k: int) -> float:
    """Logit of 1/k: each of k anchors starts at the prior probability of being the positive."""
    return -math.log(max(k - 1, 1))
