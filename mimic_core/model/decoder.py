"""The multi-scale decoder with deep supervision.

Per layer: self-attention over the context (a pre-norm transformer block), then
the anchor queries of all four horizons cross-attend to that context (one
shared block; a learned horizon embedding tells the horizons apart), then each
horizon's own head reads its queries: a score logit per anchor and a
trajectory as a residual to the anchor. The query-free head (QF) regresses one
``qf_steps`` trajectory from the context alone (its mean over tokens, through
an MLP), with no anchor and no query. Every layer has its own heads and returns
its outputs, so the loss supervises every layer.

Queries start as an MLP embedding of their anchor (plus the horizon embedding)
and are carried from layer to layer; the anchor embedding is also added to the
queries before each cross-attention (as DETR adds query positions).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from .config import HEAD_NAMES, ModelConfig
from .encoder import mlp, score_prior_bias

ANCHOR_XY_SCALE = 0.1  # anchors enter the query embedding as x/10 m, y/10 m, psi rad


@dataclass
class LayerOutput:
    """One decoder layer's predictions. ``scores[h]``: (B, K) logits; ``trajs[h]``: (B, K, T_h, 3)
    x, y (m), psi (rad), ego frame; ``qf``: (B, qf_steps, 3)."""

    scores: dict[str, torch.Tensor]
    trajs: dict[str, torch.Tensor]
    qf: torch.Tensor


@dataclass
class PolicyOutput:
    """Outputs of every decoder layer (``layers[-1]`` is the final one)."""

    layers: list[LayerOutput]

    @property
    def last(self) -> LayerOutput:
        return self.layers[-1]


class Attention(nn.Module):
    """Multi-head attention on scaled_dot_product_attention (exports to ONNX as plain ops)."""

    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(d, d)
        self.k = nn.Linear(d, d)
        self.v = nn.Linear(d, d)
        self.out = nn.Linear(d, d)
        self.dropout = dropout

    def forward(self, query: torch.Tensor, key: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        b, nq, d = query.shape
        nk = key.shape[1]
        h = self.heads

        def split(x: torch.Tensor, n: int) -> torch.Tensor:
            return x.reshape(b, n, h, d // h).transpose(1, 2)

        out = F.scaled_dot_product_attention(split(self.q(query), nq), split(self.k(key), nk), split(self.v(value), nk),
                                             dropout_p=self.dropout if self.training else 0.0)
        return self.out(out.transpose(1, 2).reshape(b, nq, d))


class FeedForward(nn.Module):
    def __init__(self, d: int, mult: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d, mult * d), nn.GELU(), nn.Dropout(dropout), nn.Linear(mult * d, d))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ContextBlock(nn.Module):
    """Pre-norm self-attention + feed-forward over the context ``(B, N, D)``."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.hidden
        self.norm1 = nn.LayerNorm(d)
        self.attn = Attention(d, config.heads, config.dropout)
        self.norm2 = nn.LayerNorm(d)
        self.ffn = FeedForward(d, config.ffn_mult, config.dropout)
        self.drop = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.norm1(x)
        x = x + self.drop(self.attn(y, y, y))
        return x + self.drop(self.ffn(self.norm2(x)))


class QueryBlock(nn.Module):
    """Pre-norm cross-attention of queries ``(B, Q, D)`` to the context, then feed-forward."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.hidden
        self.norm_q = nn.LayerNorm(d)
        self.norm_kv = nn.LayerNorm(d)
        self.attn = Attention(d, config.heads, config.dropout)
        self.norm2 = nn.LayerNorm(d)
        self.ffn = FeedForward(d, config.ffn_mult, config.dropout)
        self.drop = nn.Dropout(config.dropout)

    def forward(self, q: torch.Tensor, pos: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        kv = self.norm_kv(context)
        q = q + self.drop(self.attn(self.norm_q(q) + pos, kv, kv))
        return q + self.drop(self.ffn(self.norm2(q)))


class AnchorHead(nn.Module):
    """One horizon's head: queries (B, K, D) -> score logits (B, K) and trajectories
    (B, K, T_i, 3) = anchor + a predicted residual."""

    def __init__(self, config: ModelConfig, steps: int):
        super().__init__()
        d = config.hidden
        self.steps = steps
        self.norm = nn.LayerNorm(d)
        self.score = nn.Linear(d, 1)
        self.traj = mlp(d, d, steps * 3)
        nn.init.constant_(self.score.bias, score_prior_bias(config.anchors_per_horizon))
        # Start close to the anchors: a small (not zero) residual keeps every path in use.
        with torch.no_grad():
            self.traj[-1].weight.mul_(0.1)
            self.traj[-1].bias.zero_()

    def forward(self, q: torch.Tensor, anchors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b, k, _ = q.shape
        y = self.norm(q)
        scores = self.score(y).squeeze(-1)
        trajs = anchors.unsqueeze(0) + self.traj(y).reshape(b, k, self.steps, 3)
        return scores, trajs


class QueryFreeHead(nn.Module):
    """The context alone -> one trajectory (B, qf_steps, 3): mean over tokens, LayerNorm, MLP."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.hidden
        self.steps = config.qf_steps
        self.norm = nn.LayerNorm(d)
        self.mlp = mlp(d, d, config.qf_steps * 3)

    def forward(self, context: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.norm(context.mean(dim=1))).reshape(context.shape[0], self.steps, 3)


class DecoderLayer(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        self.context_block = ContextBlock(config)
        self.query_block = QueryBlock(config)
        self.heads = nn.ModuleDict({name: AnchorHead(config, steps) for name, steps in config.head_steps.items()})
        self.qf_head = QueryFreeHead(config)


class Decoder(nn.Module):
    """``context (B, N, D)`` + anchors -> one :class:`LayerOutput` per layer."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        d = config.hidden
        self.anchor_embed = nn.ModuleDict({name: mlp(steps * 3, d, d) for name, steps in config.head_steps.items()})
        self.horizon_embed = nn.Parameter(torch.randn(len(HEAD_NAMES), d) * 0.02)
        self.layers = nn.ModuleList([DecoderLayer(config) for _ in range(config.decoder_layers)])

    def query_embedding(self, anchors: dict[str, torch.Tensor]) -> torch.Tensor:
        """Anchors -> ``(4K, D)`` query embeddings (heads in I, S, M, L order)."""
        parts = []
        for i, name in enumerate(HEAD_NAMES):
            a = anchors[name]
            scaled = torch.cat([a[..., :2] * ANCHOR_XY_SCALE, a[..., 2:]], dim=-1).reshape(a.shape[0], -1)
            parts.append(self.anchor_embed[name](scaled) + self.horizon_embed[i])
        return torch.cat(parts, dim=0)

    def forward(self, context: torch.Tensor, anchors: dict[str, torch.Tensor],
                all_layers: bool = True) -> list[LayerOutput]:
        """``all_layers=False`` runs the heads of the last layer only (inference: the earlier
        layers' outputs exist for deep supervision) and returns a one-element list."""
        b = context.shape[0]
        k = anchors[HEAD_NAMES[0]].shape[0]
        pos = self.query_embedding(anchors).unsqueeze(0).expand(b, -1, -1)
        q = pos
        outputs = []
        for i, layer in enumerate(self.layers):
            context = layer.context_block(context)
            q = layer.query_block(q, pos, context)
            if not all_layers and i < len(self.layers) - 1:
                continue
            scores, trajs = {}, {}
            for i, name in enumerate(HEAD_NAMES):
                scores[name], trajs[name] = layer.heads[name](q[:, i * k:(i + 1) * k], anchors[name])
            outputs.append(LayerOutput(scores=scores, trajs=trajs, qf=layer.qf_head(context)))
        return outputs
