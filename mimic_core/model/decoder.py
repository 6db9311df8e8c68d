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

What a CPU training step costs here, and what keeps it down (the same outputs,
loss and gradients, to float rounding): the first layer's queries are the same
for every sample, so they are projected once and broadcast; dropout draws its
masks with :func:`dropout_noise` (torch's CPU ``bernoulli_`` draws one element
at a time) and attention with dropout runs :func:`attention_with_dropout`
(``scaled_dot_product_attention`` falls back to a slower path on a CPU when it
has a dropout); with ``lazy_trajectories`` a layer's trajectories are computed
only where they are read (:class:`HeadTrajectories`: the loss reads 1 of K).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .config import HEAD_NAMES, ModelConfig
from .encoder import mlp, score_prior_bias

ANCHOR_XY_SCALE = 0.1  # anchors enter the query embedding as x/10 m, y/10 m, psi rad


@dataclass
class LayerOutput:
    """One decoder layer's predictions. ``scores[h]``: (B, K) logits; ``trajs[h]``: (B, K, T_h, 3)
    x, y (m), psi (rad), ego frame (a dict, or :class:`HeadTrajectories` that computes them when
    read); ``qf``: (B, qf_steps, 3)."""

    scores: dict[str, torch.Tensor]
    trajs: Mapping[str, torch.Tensor]
    qf: torch.Tensor


@dataclass
class PolicyOutput:
    """Outputs of every decoder layer (``layers[-1]`` is the final one)."""

    layers: list[LayerOutput]

    @property
    def last(self) -> LayerOutput:
        return self.layers[-1]


def dropout_noise(shape: torch.Size, p: float) -> torch.Tensor:
    """``F.dropout``'s multiplier: float32 of ``shape``, each element ``1 / (1 - p)`` (as float32
    arithmetic gives it) with probability ``1 - p`` (to 2^-32), else 0.

    The draws are 32-bit words of NumPy's SFC64 generator seeded from torch's global RNG, so
    ``torch.manual_seed`` (and the RNG state a checkpoint saves) fixes them as it fixes
    ``F.dropout``'s; about 3x cheaper than torch's CPU ``rand`` and 5x than its ``bernoulli_``."""
    n = math.prod(shape)
    seed = int(torch.randint(0, 2**62, (1,)))
    words = np.random.SFC64(seed).random_raw((n + 1) // 2).view(np.uint32)[:n]
    noise = np.empty(n, np.float32)
    np.greater_equal(words, np.uint32(min(round(p * 2**32), 2**32 - 1)), out=noise)  # 1 = kept
    noise *= np.float32(1.0) / np.float32(1.0 - p)
    return torch.from_numpy(noise).reshape(shape)


def dropout(x: torch.Tensor, p: float, training: bool) -> torch.Tensor:
    """Inverted dropout, as ``F.dropout``: each element kept with probability ``1 - p`` and scaled by
    ``1 / (1 - p)``; any shape.

    On a CPU in float32 the multiplier is :func:`dropout_noise`: the same Bernoulli distribution
    as ``F.dropout``'s, from the same RNG, but not the same draws (its CPU ``bernoulli_`` draws one
    double at a time, a large part of a ``cpu-small`` training step). Otherwise (a GPU's fused
    kernel, another dtype, ``p >= 1``) it is ``F.dropout``."""
    if not training or p == 0.0:
        return x
    if x.device.type != "cpu" or x.dtype != torch.float32 or p >= 1.0:
        return F.dropout(x, p, True)
    return x * dropout_noise(x.shape, p)


class Dropout(nn.Dropout):
    """``nn.Dropout`` on :func:`dropout` (the same distribution, a cheaper mask on a CPU)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return dropout(x, self.p, self.training)


def attention_with_dropout(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, p: float) -> torch.Tensor:
    """``softmax(q k^T / sqrt(dh))`` with dropout ``p`` on the weights, times ``v``: what
    ``F.scaled_dot_product_attention(q, k, v, dropout_p=p)`` computes (its CPU kernels run a
    dropout through the math path, with a "safe" softmax and ``bernoulli_`` masks).

    q (B or 1, h, Nq, dh), k and v (B, h, Nk, dh) -> (B, h, Nq, dh)."""
    scores = torch.matmul(q * (q.shape[-1] ** -0.5), k.transpose(-2, -1))  # (B, h, Nq, Nk)
    return torch.matmul(dropout(scores.softmax(dim=-1), p, True), v)


class Attention(nn.Module):
    """Multi-head attention on scaled_dot_product_attention (exports to ONNX as plain ops); in
    training with dropout on a CPU, :func:`attention_with_dropout` (the same, faster there)."""

    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(d, d)
        self.k = nn.Linear(d, d)
        self.v = nn.Linear(d, d)
        self.out = nn.Linear(d, d)
        self.dropout = dropout

    def forward(self, query: torch.Tensor, key: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        """query (B or 1, Nq, D), key and value (B, Nk, D) -> (B, Nq, D). A query batch of 1 (the
        same queries for every sample) is projected once and broadcast over the keys' batch."""
        bq, nq, d = query.shape
        b, nk = key.shape[:2]
        h = self.heads

        def split(x: torch.Tensor, batch: int, n: int) -> torch.Tensor:
            return x.reshape(batch, n, h, d // h).transpose(1, 2)

        q, k, v = split(self.q(query), bq, nq), split(self.k(key), b, nk), split(self.v(value), b, nk)
        if self.training and self.dropout > 0 and query.device.type == "cpu":
            out = attention_with_dropout(q, k, v, self.dropout)
        else:
            out = F.scaled_dot_product_attention(
                q.expand(b, -1, -1, -1), k, v, dropout_p=self.dropout if self.training else 0.0
            )
        return self.out(out.transpose(1, 2).reshape(b, nq, d))


class FeedForward(nn.Module):
    def __init__(self, d: int, mult: int, dropout: float):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d, mult * d), nn.GELU(), Dropout(dropout), nn.Linear(mult * d, d))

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
        self.drop = Dropout(config.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.norm1(x)
        x = x + self.drop(self.attn(y, y, y))
        return x + self.drop(self.ffn(self.norm2(x)))


class QueryBlock(nn.Module):
    """Pre-norm cross-attention of queries ``(B, Q, D)`` to the context, then feed-forward. The
    queries and their positions ``pos`` may have a batch of 1 (the first layer's, the same for
    every sample); the output has the context's batch."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.hidden
        self.norm_q = nn.LayerNorm(d)
        self.norm_kv = nn.LayerNorm(d)
        self.attn = Attention(d, config.heads, config.dropout)
        self.norm2 = nn.LayerNorm(d)
        self.ffn = FeedForward(d, config.ffn_mult, config.dropout)
        self.drop = Dropout(config.dropout)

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
        y = self.norm(q)
        return self.scores(y), self.trajectories(y, anchors)

    def scores(self, y: torch.Tensor) -> torch.Tensor:
        """Normalised queries ``y (B, K, D)`` -> score logits (B, K)."""
        return self.score(y).squeeze(-1)

    def trajectories(self, y: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
        """Normalised queries ``y (..., D)`` and their anchors ``(..., T_i, 3)`` (broadcast against
        ``y``'s leading dims) -> trajectories ``(..., T_i, 3)``."""
        return anchors + self.traj(y).reshape(*y.shape[:-1], self.steps, 3)


class HeadTrajectories(Mapping):
    """One layer's trajectories per head (``name -> (B, K, T_i, 3)``), each computed when first read.

    The loss needs only the positive anchor's trajectory of each sample (:meth:`gather`), 1 of K,
    so a training step skips the other K - 1 (their gradient is zero). Computed with the weights
    at the time of reading, and with the grad mode of the forward pass: read them before an
    optimizer step changes the weights. Assigning a head's tensor replaces it, as in a dict."""

    def __init__(self, heads: nn.ModuleDict, features: dict[str, torch.Tensor], anchors: dict[str, torch.Tensor]):
        self._heads, self._features, self._anchors = heads, features, anchors
        self._grad = torch.is_grad_enabled()
        self._done: dict[str, torch.Tensor] = {}

    def __getitem__(self, name: str) -> torch.Tensor:
        if name not in self._done:
            with torch.set_grad_enabled(self._grad):
                self._done[name] = self._heads[name].trajectories(self._features[name], self._anchors[name])
        return self._done[name]

    def __setitem__(self, name: str, value: torch.Tensor) -> None:
        if name not in self._features:
            raise KeyError(name)
        self._done[name] = value

    def __iter__(self):
        return iter(self._features)

    def __len__(self) -> int:
        return len(self._features)

    def gather(self, name: str, index: torch.Tensor) -> torch.Tensor:
        """Anchor ``index[b]``'s trajectory of each sample b: ``index (B,)`` long -> (B, T_i, 3)."""
        if name in self._done:
            return gather_anchor(self._done[name], index)
        y = self._features[name]
        with torch.set_grad_enabled(self._grad):
            return self._heads[name].trajectories(
                y[torch.arange(y.shape[0], device=y.device), index], self._anchors[name][index]
            )


def gather_anchor(trajs: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``trajs (B, K, T, 3)``, ``index (B,)`` long -> anchor ``index[b]``'s trajectory of each sample, (B, T, 3)."""
    return trajs[torch.arange(trajs.shape[0], device=trajs.device), index]


def anchor_trajectories(layer: LayerOutput, name: str, index: torch.Tensor) -> torch.Tensor:
    """One head's trajectory of anchor ``index[b]`` for each sample b, (B, T_i, 3), from a layer's
    outputs (computing only those where its trajectories are :class:`HeadTrajectories`)."""
    if isinstance(layer.trajs, HeadTrajectories):
        return layer.trajs.gather(name, index)
    return gather_anchor(layer.trajs[name], index)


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

    def forward(
        self,
        context: torch.Tensor,
        anchors: dict[str, torch.Tensor],
        all_layers: bool = True,
        lazy_trajectories: bool = False,
    ) -> list[LayerOutput]:
        """``all_layers=False`` runs the heads of the last layer only (inference: the earlier
        layers' outputs exist for deep supervision) and returns a one-element list.
        ``lazy_trajectories``: each layer's ``trajs`` are :class:`HeadTrajectories`, computed when
        read (a training step reads only the positive anchors')."""
        # (1, 4K, D): the same for every sample, and so are the first layer's queries until its
        # cross-attention, which is where they get the context's batch
        pos = self.query_embedding(anchors).unsqueeze(0)
        q = pos
        outputs = []
        for i, layer in enumerate(self.layers):
            context = layer.context_block(context)
            q = layer.query_block(q, pos, context)
            if not all_layers and i < len(self.layers) - 1:
                continue
            outputs.append(self.layer_output(layer, q, context, anchors, lazy_trajectories))
        return outputs

    @staticmethod
    def layer_output(
        layer: DecoderLayer,
        q: torch.Tensor,
        context: torch.Tensor,
        anchors: dict[str, torch.Tensor],
        lazy_trajectories: bool,
    ) -> LayerOutput:
        """A layer's heads on its queries ``q (B, 4K, D)`` (heads in I, S, M, L order) and context."""
        k = anchors[HEAD_NAMES[0]].shape[0]
        features = {name: layer.heads[name].norm(q[:, i * k : (i + 1) * k]) for i, name in enumerate(HEAD_NAMES)}
        scores = {name: layer.heads[name].scores(y) for name, y in features.items()}
        if lazy_trajectories:
            trajs = HeadTrajectories(layer.heads, features, anchors)
        else:
            trajs = {name: layer.heads[name].trajectories(y, anchors[name]) for name, y in features.items()}
        return LayerOutput(scores=scores, trajs=trajs, qf=layer.qf_head(context))
