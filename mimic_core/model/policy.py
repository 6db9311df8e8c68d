"""``MimicPolicy``: the multi-scale imitation policy (encoder + anchor decoder).

Batch in (``dict[str, Tensor]``, see the train data contract): ``images``
(B, T_h, 3, H, W) uint8 oldest first, ``frame_dt`` (B, T_h) s, ``ego``
(B, T_h, 4), ``goal`` (B, 3), ``camera`` (B, 16); the loss also reads
``future`` (B, T, 3), ``valid`` (B, T) and ``weight`` (B,).

Out: a :class:`~mimic_core.model.decoder.PolicyOutput` with every decoder
layer's scores, trajectories (per head I, S, M, L) and query-free trajectory;
:meth:`MimicPolicy.final_modes` turns the last layer's head L into the top
modes after NMS.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import torch
from torch import nn

from ..errors import ConfigError, ShapeError
from .anchors import Anchors
from .config import HEAD_NAMES, ModelConfig
from .decoder import Decoder, PolicyOutput
from .encoder import BackboneModule, ContextEncoder, FrameEncoder, draw_token_mask
from .nms import greedy_nms

INPUT_KEYS = ("images", "frame_dt", "ego", "goal", "camera")
FEATURE_KEYS = ("backbone_global", "backbone_patches")  # a frozen backbone's cached outputs


class FrameInputs:
    """What every policy over per-frame backbone features shares (the MIMIC policy and the
    regression baselines): the frozen backbone's per-frame outputs for a feature cache and the
    check of a batch's keys and shapes. Needs ``self.config`` and ``self.frame_encoder`` (with
    ``backbone`` and ``run_backbone``)."""

    if TYPE_CHECKING:  # what the classes it is mixed into (with nn.Module) give it
        config: ModelConfig
        frame_encoder: BackboneModule

        def parameters(self, recurse: bool = True) -> Iterator[nn.Parameter]: ...

    @torch.no_grad()
    def backbone_features(self, images: torch.Tensor, chunk: int = 64) -> tuple[torch.Tensor, torch.Tensor]:
        """``images (N, 3, H, W)`` uint8 -> the frozen backbone's ``global (N, Dg)``, ``patches
        (N, Dp, h, w)`` float32, for a per-frame cache (see :meth:`forward`); ``chunk`` frames
        at a time. Always in eval mode, as a frozen backbone runs in training too."""
        if not self.config.freeze_backbone:
            raise ConfigError("policy: backbone features can be cached only with freeze_backbone=true")
        parts = [self.frame_encoder.run_backbone(images[i : i + chunk]) for i in range(0, images.shape[0], chunk)]
        return torch.cat([g for g, _ in parts]), torch.cat([p for _, p in parts])

    @property
    def backbone_feature_shapes(self) -> tuple[tuple[int], tuple[int, int, int]]:
        """Per-frame shapes of :meth:`backbone_features`: ``((Dg,), (Dp, h, w))``."""
        bb = self.frame_encoder.backbone
        g = self.config.image_size // self.config.patch_stride
        return (bb.global_dim,), (bb.patch_dim, g, g)

    def check_batch(self, batch: dict[str, torch.Tensor]) -> None:
        c = self.config
        cached = FEATURE_KEYS[0] in batch
        keys = (FEATURE_KEYS + INPUT_KEYS[1:]) if cached else INPUT_KEYS
        missing = [k for k in keys if k not in batch]
        if missing:
            raise ShapeError(f"policy batch: missing key(s) {', '.join(missing)}")
        if cached:
            if not c.freeze_backbone:
                raise ConfigError("policy batch: backbone features given but freeze_backbone is false")
            (dg,), (dp, h, w) = self.backbone_feature_shapes
            b = batch[FEATURE_KEYS[0]].shape[0]
            patches = (b, c.history, dp, h, w) if c.coarse_grid else (b, dp, h, w)
            want: dict[str, tuple[int, ...]] = {FEATURE_KEYS[0]: (b, c.history, dg), FEATURE_KEYS[1]: patches}
        else:
            images = batch["images"]
            if images.ndim != 5 or tuple(images.shape[1:]) != (c.history, 3, c.image_size, c.image_size):
                raise ShapeError(
                    f"policy batch: images expected (B, {c.history}, 3, {c.image_size}, "
                    f"{c.image_size}), got {tuple(images.shape)}"
                )
            if images.dtype != torch.uint8:
                raise ShapeError(f"policy batch: images expected uint8, got {images.dtype}")
            b = images.shape[0]
            want = {}
        want.update({"frame_dt": (b, c.history), "ego": (b, c.history, 4), "goal": (b, 3), "camera": (b, 16)})
        for key, shape in want.items():
            if tuple(batch[key].shape) != shape:
                raise ShapeError(f"policy batch: {key} expected {shape}, got {tuple(batch[key].shape)}")

    def num_parameters(self, trainable_only: bool = False) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)


class MimicPolicy(FrameInputs, nn.Module):
    """``MimicPolicy(config, anchors)``; ``load_pretrained=False`` skips reading pretrained
    backbone weights (used when a checkpoint's weights follow)."""

    def __init__(self, config: ModelConfig, anchors: Anchors, load_pretrained: bool = True):
        super().__init__()
        if not isinstance(config, ModelConfig):
            raise ConfigError(f"MimicPolicy: config must be a ModelConfig, got {type(config).__name__}")
        if not anchors.matches(config.anchors_per_horizon, config.horizons):
            raise ConfigError(
                f"MimicPolicy: anchors have k={anchors.k}, horizons={anchors.horizons} but the "
                f"config has anchors_per_horizon={config.anchors_per_horizon!r}, "
                f"horizons={config.horizons!r}"
            )
        self.config = config
        self.anchors = anchors
        for name in HEAD_NAMES:  # buffers so they follow .to(device); saved in anchors.safetensors
            self.register_buffer(f"anchor_{name}", anchors[name].clone(), persistent=False)
        self.frame_encoder = FrameEncoder(config, load_pretrained=load_pretrained)
        self.context_encoder = ContextEncoder(config)
        self.decoder = Decoder(config)

    # -- pieces (also used by streaming and ONNX export) -----------------------------------------

    def anchor_tensors(self) -> dict[str, torch.Tensor]:
        return {name: getattr(self, f"anchor_{name}") for name in HEAD_NAMES}

    def encode_history(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``images (B, T_h, 3, H, W)`` uint8 -> coarse (B, T_h, D), fine tokens of the last frame (B, G*G, D)."""
        b, t = images.shape[:2]
        glob, patches = self.frame_encoder.run_backbone(images.reshape(b * t, *images.shape[2:]))
        patches = patches.reshape(b, t, *patches.shape[1:])
        return self.encode_backbone_features(
            glob.reshape(b, t, -1), patches if self.config.coarse_grid else patches[:, -1]
        )

    def encode_backbone_features(self, glob: torch.Tensor, patches: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Backbone outputs -> tokens: ``glob (B, T_h, Dg)`` of every history frame and ``patches``
        of the current one ``(B, Dp, h, w)`` (with ``coarse_grid``: of every history frame, ``(B, T_h,
        Dp, h, w)``) -> coarse (B, T_h, D), fine (B, G*G, D)."""
        fe = self.frame_encoder
        if not self.config.coarse_grid:
            return fe.coarse_proj(glob), fe.pool_fine(patches)
        b, t = glob.shape[:2]
        flat = patches.reshape(b * t, *patches.shape[2:])
        coarse = fe.encode_coarse(glob.reshape(b * t, -1), flat).reshape(b, t, -1)
        return coarse, fe.pool_fine(patches[:, -1])

    def decode(
        self,
        coarse: torch.Tensor,
        fine: torch.Tensor,
        frame_dt: torch.Tensor,
        ego: torch.Tensor,
        goal: torch.Tensor,
        camera: torch.Tensor,
        token_mask: torch.Tensor | None = None,
        all_layers: bool = True,
        lazy_trajectories: bool = False,
    ) -> PolicyOutput:
        """Per-frame features + state -> outputs of every decoder layer (shapes: see ContextEncoder);
        ``all_layers=False``: the last layer's only (what inference needs); ``lazy_trajectories``:
        see :meth:`forward`."""
        context = self.context_encoder(coarse, fine, frame_dt, ego, goal, camera, token_mask)
        return PolicyOutput(
            self.decoder(context, self.anchor_tensors(), all_layers=all_layers, lazy_trajectories=lazy_trajectories)
        )

    # -- the model ---------------------------------------------------------------------------------

    def forward(
        self,
        batch: dict[str, torch.Tensor],
        generator: torch.Generator | None = None,
        mask_tokens: bool | None = None,
        all_layers: bool = True,
        token_mask: torch.Tensor | None = None,
        lazy_trajectories: bool = False,
    ) -> PolicyOutput:
        """Batch -> :class:`PolicyOutput`. Tokens are masked when ``mask_tokens`` (default: in
        training mode), drawn from ``generator`` (default: torch's global RNG), unless the caller
        hands the ``token_mask`` (B, N) bool itself (a distributed run draws the whole batch's on
        every rank and gives each rank its rows, so the masks are a single process's).

        With a frozen backbone the batch may carry the backbone's outputs instead of images
        (``backbone_global`` (B, T_h, Dg) and ``backbone_patches`` (B, Dp, h, w) of the current
        frame, with ``coarse_grid`` (B, T_h, Dp, h, w) of every history frame, from
        :meth:`backbone_features`), so a training loop can cache them per frame.
        ``all_layers=False``: only the last decoder layer's heads run (inference).
        ``lazy_trajectories``: each layer's ``trajs`` are computed when read
        (:class:`~mimic_core.model.decoder.HeadTrajectories`), so a training step, whose loss reads
        only the positive anchors' (1 of K per head), computes only those; read them before an
        optimizer step changes the weights."""
        self.check_batch(batch)
        if FEATURE_KEYS[0] in batch:
            coarse, fine = self.encode_backbone_features(batch[FEATURE_KEYS[0]], batch[FEATURE_KEYS[1]])
        else:
            coarse, fine = self.encode_history(batch["images"])
        if mask_tokens is None:
            mask_tokens = self.training
        if token_mask is None and mask_tokens and (self.config.goal_mask_p > 0 or self.config.token_mask_p > 0):
            token_mask = draw_token_mask(coarse.shape[0], self.config, generator, device=coarse.device)
        return self.decode(
            coarse,
            fine,
            batch["frame_dt"],
            batch["ego"],
            batch["goal"],
            batch["camera"],
            token_mask,
            all_layers=all_layers,
            lazy_trajectories=lazy_trajectories,
        )

    def final_modes(self, output: PolicyOutput) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Last layer, head L, greedy NMS on endpoints -> trajs (B, M, T, 3), scores (B, M)
        sigmoid probabilities, anchor indices (B, M) long; best first."""
        return final_modes(
            output.last.scores["L"], output.last.trajs["L"], self.config.final_modes, self.config.nms_threshold_m
        )

    def parameter_counts(self) -> dict[str, int]:
        """Parameters per part: backbone, frame projections, context encoder, decoder, total."""
        fe = self.frame_encoder
        backbone = sum(p.numel() for p in fe.backbone.parameters())
        return {
            "backbone": backbone,
            "frame_projection": sum(p.numel() for p in fe.parameters()) - backbone,
            "context_encoder": sum(p.numel() for p in self.context_encoder.parameters()),
            "decoder": sum(p.numel() for p in self.decoder.parameters()),
            "total": self.num_parameters(),
            "trainable": self.num_parameters(trainable_only=True),
        }


def final_modes(
    scores_l: torch.Tensor, trajs_l: torch.Tensor, m: int, threshold_m: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """scores (B, K) logits, trajs (B, K, T, 3) -> (trajs (B, m, T, 3), probs (B, m), idx (B, m))."""
    probs = torch.sigmoid(scores_l)
    idx = greedy_nms(trajs_l[:, :, -1, :2], probs, m, threshold_m)
    trajs = torch.gather(trajs_l, 1, idx[:, :, None, None].expand(-1, -1, trajs_l.shape[2], trajs_l.shape[3]))
    return trajs, torch.gather(probs, 1, idx), idx
