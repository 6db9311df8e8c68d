"""Data-parallel training under torchrun: the process group, a per-rank sampler, the DDP step, reductions.

``torchrun --nproc-per-node N -m mimic_core.train ...`` starts N processes
with ``RANK``/``WORLD_SIZE``/``LOCAL_RANK`` set; :func:`setup` reads them and
joins the process group (gloo on a CPU, nccl on CUDA). Outside torchrun,
:func:`setup` returns :data:`SINGLE` and every helper here is a no-op, so the
loop reads the same either way.

A DDP step computes what one process computes for the same global batch:

- each rank takes its share of the step's global batch
  (:class:`DistributedStepSampler`: positions ``rank, rank + W, ...`` of
  :class:`~mimic_core.train.data.StepSampler`'s batch, as torch's
  ``DistributedSampler`` shards an epoch), so batch size must divide by W;
- the token masks are drawn for the whole batch on every rank (one shared
  generator state) and each rank uses its rows;
- the loss is the global sample-weighted mean: rank r's weighted mean times
  ``S_r / S`` (its share of the batch's weight, ``S`` summed over ranks),
  times W to undo DDP's gradient averaging. This is exact while every sample
  has a valid future (what curation keeps); a sample with none is excluded
  from its rank's mean only, a small difference;
- reductions are ``all_reduce(SUM)`` then a division (gloo's AVG is not
  reliable).

Dropout draws from torch's global RNG, reseeded per (seed, step, rank), so
ranks differ from each other and from a single process there (dropout is
random anyway), and a resumed run redraws exactly what it would have drawn.

Only rank 0 writes (checkpoints, metrics, run.json); work that writes shared
caches runs on rank 0 first (:func:`main_first`), then on the others, which
find it done.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.utils.data import Sampler

from mimic_core.errors import ConfigError

if TYPE_CHECKING:
    from mimic_core.model.anchors import Anchors
    from mimic_core.model.build import PolicyNet
    from mimic_core.model.config import ModelConfig


@dataclass(frozen=True)
class DistContext:
    """This process's place in the run: ``rank`` of ``world`` processes, ``local_rank`` on its machine."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


SINGLE = DistContext()


def env_context() -> DistContext:
    """The context torchrun describes in the environment (``SINGLE`` outside torchrun)."""
    try:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        rank = int(os.environ.get("RANK", "0"))
        local = int(os.environ.get("LOCAL_RANK", "0"))
    except ValueError as e:
        raise ConfigError(f"torchrun environment: {e}") from None
    return DistContext(rank, world, local) if world > 1 else SINGLE


def setup(device: str) -> DistContext:
    """Join the process group torchrun set up (gloo for ``cpu``, nccl for ``cuda``); ``SINGLE`` outside it."""
    import torch.distributed as dist

    ctx = env_context()
    if not ctx.enabled:
        return ctx
    if device == "cuda":
        torch.cuda.set_device(ctx.local_rank)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    return ctx


def teardown(ctx: DistContext) -> None:
    import torch.distributed as dist

    if ctx.enabled and dist.is_initialized():
        dist.destroy_process_group()


def device_of(ctx: DistContext, device: torch.device) -> torch.device:
    """A CUDA run's device on this rank (``cuda:LOCAL_RANK``); a CPU stays a CPU."""
    return torch.device("cuda", ctx.local_rank) if ctx.enabled and device.type == "cuda" else device


def barrier(ctx: DistContext) -> None:
    if ctx.enabled:
        import torch.distributed as dist

        dist.barrier()


@contextlib.contextmanager
def main_first(ctx: DistContext) -> Iterator[None]:
    """Run the block on rank 0, then on the other ranks (rank 0's shared outputs, e.g. caches, are then there).

    A failure on rank 0 stops it before the barrier; the others then fail at their next collective
    (torchrun stops them all and reports the first error).
    """
    if ctx.enabled and not ctx.is_main:
        barrier(ctx)
    yield
    if ctx.enabled and ctx.is_main:
        barrier(ctx)


def all_reduce_sum(ctx: DistContext, t: torch.Tensor) -> torch.Tensor:
    """The sum over ranks of ``t`` (in place; ``t`` itself outside a distributed run)."""
    if ctx.enabled:
        import torch.distributed as dist

        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t


def broadcast_anchors(ctx: DistContext, anchors: Anchors) -> None:
    """Make every rank's anchors rank 0's (in place): they must agree bit for bit."""
    if not ctx.enabled:
        return
    import torch.distributed as dist

    for name in anchors:
        dist.broadcast(anchors[name], src=0)
        dist.broadcast(anchors.counts[name], src=0)


def check_batch_size(ctx: DistContext, batch_size: int) -> None:
    if ctx.enabled and batch_size % ctx.world:
        raise ConfigError(
            f"train config: batch_size={batch_size} must divide by the {ctx.world} processes "
            "(each takes an equal share of the global batch)"
        )


class DistributedStepSampler(Sampler):
    """This rank's share (positions ``rank, rank + W, ...``) of every batch of a :class:`~.data.StepSampler`."""

    def __init__(self, steps: Sampler, ctx: DistContext):
        self.steps, self.ctx = steps, ctx

    def __iter__(self):
        for batch in self.steps:
            yield batch[self.ctx.rank :: self.ctx.world]

    def __len__(self) -> int:
        return len(self.steps)


def wrap_model(ctx: DistContext, policy: torch.nn.Module, device: torch.device) -> torch.nn.Module:
    """``policy`` in DistributedDataParallel (``policy`` itself outside a distributed run).

    Parameters are broadcast from rank 0 when wrapped; BatchNorm layers that train become
    SyncBatchNorm on CUDA, so their statistics are the global batch's.
    """
    if not ctx.enabled:
        return policy
    from torch.nn.parallel import DistributedDataParallel

    if device.type == "cuda":
        policy = torch.nn.SyncBatchNorm.convert_sync_batchnorm(policy)
    # find_unused_parameters: a parameter may sit out a step (the mask embedding when no token is masked);
    # static_graph would assume the same set every step, and gave different weights from one process's
    return DistributedDataParallel(
        policy, device_ids=[device.index] if device.type == "cuda" else None, find_unused_parameters=True
    )


def step_seed(seed: int, step: int, rank: int) -> int:
    """Seed of torch's global RNG (dropout) at ``step`` on ``rank`` of a distributed run."""
    return int(np.random.SeedSequence([int(seed), int(step), int(rank), 0xDD9]).generate_state(1)[0])


def ddp_train_step(
    ctx: DistContext,
    model: torch.nn.Module,
    policy: PolicyNet,
    batch: dict[str, torch.Tensor],
    anchors: Anchors,
    model_cfg: ModelConfig,
    opt: torch.optim.Optimizer,
    mask_gen: torch.Generator,
    grad_clip: float,
    step: int,
    seed: int,
    global_batch: int,
) -> float:
    """:func:`~mimic_core.train.loop.train_step` on this rank's share of the global batch; returns the
    global batch's loss (the same on every rank). ``model``: the DDP wrapper of ``policy``."""
    from mimic_core.model import policy_loss
    from mimic_core.model.encoder import draw_token_mask

    torch.manual_seed(step_seed(seed, step, ctx.rank))
    device = batch["future"].device
    mask = None
    if policy.training and (model_cfg.goal_mask_p > 0 or model_cfg.token_mask_p > 0):
        mask = draw_token_mask(global_batch, model_cfg, mask_gen, device=mask_gen.device)
        mask = mask[ctx.rank :: ctx.world].to(device)
    out = model(batch, token_mask=mask)
    loss, _parts = policy_loss(out, batch, anchors, model_cfg)
    weight = batch.get("weight")
    local = (
        weight.to(torch.float64).sum()
        if weight is not None
        else torch.tensor(float(batch["future"].shape[0]), dtype=torch.float64)
    ).to(device)
    total = all_reduce_sum(ctx, local.clone())
    share = (local / total.clamp(min=1e-12)).to(loss.dtype)
    opt.zero_grad(set_to_none=True)
    (loss * share * ctx.world).backward()  # DDP averages the gradients over the ranks
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_([p for p in policy.parameters() if p.requires_grad], grad_clip)
    opt.step()
    return float(all_reduce_sum(ctx, (loss.detach() * share).to(torch.float64)))


__all__ = [
    "SINGLE",
    "DistContext",
    "DistributedStepSampler",
    "all_reduce_sum",
    "barrier",
    "broadcast_anchors",
    "check_batch_size",
    "ddp_train_step",
    "device_of",
    "env_context",
    "main_first",
    "setup",
    "step_seed",
    "teardown",
    "wrap_model",
]
