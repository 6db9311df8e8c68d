"""Training-step speed of ``cpu-small`` on cached backbone features, against the bare modules.

What ``mimic train`` does per step for ``cpu-small`` (frozen efficientnet-lite0,
``TrainConfig.backbone_cache=True``): the next batch from the training loader
(:class:`~mimic_core.train.data.StepSampler` + ``collate`` over the feature
cache, no worker processes), the learning rate set, then
:func:`mimic_core.train.loop.train_step` (forward with token masking, loss,
backward, gradient clipping, AdamW step). Timed for torch threads 1 and 2, at
``--batch-size`` (32), median over ``--steps`` steps after ``--warmup``.

The reference, measured in the same run at the same thread count, its steps
timed in turn with the full ones: the forward + backward of the bare modules
(the context encoder and the decoder, training mode) on random tensors of the
same shapes, with a plain sum of every output as the "loss" — what the step
would cost if batch assembly, loss and optimizer were free (the full step can
come in under it: its loss reads, so computes, 1 of the K trajectories per
head). Goal: <= 100 ms per step at batch 32 on one thread. The machine is
shared: compare ``ratio_to_reference`` across runs rather than raw times; each
figure also carries its minimum, the process CPU time per step (``cpu_ms``,
less sensitive to other jobs at one thread) and the load average when it was
measured. ``train.step.matmul_floor_ms``
puts the step's matrix-product FLOPs (forward and backward) at this machine's
best float32 matmul rate, measured in the same run: the floor no step can beat.

The data are made here (so the script runs on a fresh machine): two 30 s
simulated logs at 240 x 135, curated into a temporary folder, their frame and
feature caches built outside the timing.

    python benchmarks/bench_train.py [--batch-size 32] [--steps 30] [--threads 1 2] [--profile]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from _common import figure, timer


def sample_catalog(folder: Path, logs: int, seconds: float) -> Path:
    """``logs`` simulated logs of ``seconds`` at 240 x 135, curated: ``folder/catalog.parquet``."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    simulate_logs(folder / "logs", logs, seconds, seed=5, size=(240, 135))
    curate([folder / "logs"], folder / "catalog.parquet")
    return folder / "catalog.parquet"


def setup(catalog: Path):
    """(policy in train mode, training dataset with backbone features attached, model config)."""
    import torch

    from mimic_core.model import build_policy
    from mimic_core.train.data import DataConfig, PolicyDataset
    from mimic_core.train.loop import TrainConfig, attach_backbone_features, training_anchors

    cfg = TrainConfig(catalog=str(catalog), out="-")
    model_cfg = cfg.model_config()
    ds = PolicyDataset(
        catalog, "train", DataConfig.for_model(model_cfg.history, model_cfg.image_size, model_cfg.future_steps)
    )
    anchors = training_anchors(ds, model_cfg.anchors_per_horizon, model_cfg.horizons)
    torch.manual_seed(0)
    policy = build_policy(model_cfg, anchors)
    policy.train()
    attach_backbone_features(policy, [ds])
    return cfg, policy, ds


def full_step_fn(cfg, policy, ds, batch_size: int, steps: int):
    """A function running the next full training step as the loop runs it: the next batch from the
    loader (batch assembly from the feature cache), the learning rate, :func:`train_step`."""
    import torch
    from torch.utils.data import DataLoader

    from mimic_core.train.data import StepSampler, collate
    from mimic_core.train.loop import get_batch, get_lr, make_optimizer, train_step

    opt = make_optimizer(policy, cfg)
    mask_gen = torch.Generator().manual_seed(1)
    sampler = StepSampler(ds.n_regular, ds.n_corrective, batch_size, seed=0, steps=steps)
    loader = iter(DataLoader(ds, batch_sampler=sampler, collate_fn=collate, num_workers=0))
    device = torch.device("cpu")
    step = 0

    def run() -> None:
        nonlocal step
        lr = get_lr(step, cfg)
        for group in opt.param_groups:
            group["lr"] = lr
        train_step(policy, get_batch(loader, device), policy.anchors, policy.config, opt, mask_gen, cfg.grad_clip)
        step += 1

    return run


def bare_inputs(config, batch_size: int, seed: int = 0):
    """Random inputs of the context encoder at the batch's shapes (features already projected)."""
    import torch

    from mimic_core.model.encoder import draw_token_mask

    g = torch.Generator().manual_seed(seed)
    b, th, d = batch_size, config.history, config.hidden
    return (
        torch.randn(b, th, d, generator=g),
        torch.randn(b, config.fine_tokens, d, generator=g),
        -0.2 * torch.arange(th - 1, -1, -1, dtype=torch.float32).expand(b, th).contiguous(),
        torch.randn(b, th, 4, generator=g),
        torch.randn(b, 3, generator=g),
        torch.randn(b, 16, generator=g),
        draw_token_mask(b, config, g),
    )


def bare_step_fn(policy, batch_size: int):
    """A function running forward + backward of the context encoder and decoder alone on random
    tensors (the sum of their outputs as the loss), in training mode (dropout on) as the step runs them."""
    inputs = bare_inputs(policy.config, batch_size)
    anchors = policy.anchor_tensors()
    params = [p for m in (policy.context_encoder, policy.decoder) for p in m.parameters()]

    def run() -> None:
        layers = policy.decoder(policy.context_encoder(*inputs), anchors)
        total = sum(o.sum() for lay in layers for o in (*lay.scores.values(), *lay.trajs.values(), lay.qf))
        for p in params:
            p.grad = None
        total.backward()

    return run


def interleaved(fns: dict, steps: int, warmup: int) -> dict[str, tuple[list[float], list[float]]]:
    """Name -> (wall seconds, process CPU seconds) of each timed call, the functions called in turn
    (so that each sees the same load on a shared machine)."""
    out = {name: ([], []) for name in fns}
    for i in range(warmup + steps):
        for name, fn in fns.items():
            t, c = timer(), time.process_time()
            fn()
            if i >= warmup:
                out[name][0].append(timer() - t)
                out[name][1].append(time.process_time() - c)
    return out


def step_gflop(cfg, policy, ds, batch_size: int) -> float:
    """GFLOP of one full training step (matrix products of forward and backward, torch's flop counter)."""
    from torch.utils.flop_counter import FlopCounterMode

    step = full_step_fn(cfg, policy, ds, batch_size, 1)
    counter = FlopCounterMode(display=False)
    with counter:
        step()
    return counter.get_total_flops() / 1e9


def sgemm_gflops(repeats: int = 20) -> float:
    """This machine's float32 matrix-product rate now, at torch's thread count: the best of
    ``repeats`` (4096 x 128) @ (128 x 256) products (the decoder's feed-forward shape)."""
    import torch

    a, b = torch.randn(4096, 128), torch.randn(128, 256)
    best = float("inf")
    for _ in range(repeats + 1):
        t = timer()
        a @ b
        best = min(best, timer() - t)
    return 2 * 4096 * 128 * 256 / best / 1e9


def profile_steps(cfg, policy, ds, batch_size: int, steps: int, rows: int = 30) -> None:
    """torch.profiler table of ``steps`` full steps (after two warm-up ones), on stdout."""
    from torch.profiler import ProfilerActivity, profile

    step = full_step_fn(cfg, policy, ds, batch_size, steps + 2)
    step(), step()  # warm-up
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--steps", type=int, default=30, help="steps timed (after the warm-up)")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--logs", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=30.0, help="length of each simulated log")
    ap.add_argument("--catalog", type=Path, help="a curated catalog to use instead of simulated logs")
    ap.add_argument("--profile", action="store_true", help="also print a torch.profiler table (1 thread)")
    args = ap.parse_args()

    import torch

    warnings.simplefilter("ignore")
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        t = timer()
        catalog = args.catalog or sample_catalog(Path(tmp), args.logs, args.seconds)
        cfg, policy, ds = setup(catalog)
        figure(
            "train.step.setup_s",
            timer() - t,
            "s",
            what="simulate + curate + frame and feature caches (one-off)",
            train_samples=ds.n_regular,
            batch_size=args.batch_size,
            load_avg_1min=round(load, 2),
        )
        for threads in args.threads:
            torch.set_num_threads(threads)
            timed = interleaved(
                {
                    "bare": bare_step_fn(policy, args.batch_size),
                    "full": full_step_fn(cfg, policy, ds, args.batch_size, args.warmup + args.steps),
                },
                args.steps,
                args.warmup,
            )
            (bare, bare_cpu), (full, full_cpu) = timed["bare"], timed["full"]
            ref_ms, step_ms = statistics.median(bare) * 1e3, statistics.median(full) * 1e3
            common = {
                "threads": threads,
                "batch_size": args.batch_size,
                "steps": args.steps,
                "load_avg_1min": round(os.getloadavg()[0], 2),
            }
            figure(
                "train.step.ms",
                step_ms,
                "ms",
                min_ms=round(min(full) * 1e3, 2),
                cpu_ms=round(statistics.median(full_cpu) * 1e3, 2),
                ratio_to_reference=round(step_ms / ref_ms, 2),
                goal_ms=100.0,
                **common,
            )
            figure(
                "train.step.ms.reference",
                ref_ms,
                "ms",
                min_ms=round(min(bare) * 1e3, 2),
                cpu_ms=round(statistics.median(bare_cpu) * 1e3, 2),
                what="forward + backward of the context encoder and decoder alone on random tensors "
                "of the same shapes (sum of outputs as loss), timed in turn with the full steps",
                **common,
            )
            gflop, rate = step_gflop(cfg, policy, ds, args.batch_size), sgemm_gflops()
            figure(
                "train.step.matmul_floor_ms",
                gflop / rate * 1e3,
                "ms",
                gflop=round(gflop, 2),
                sgemm_gflops=round(rate, 1),
                what="the step's matrix-product FLOPs at this machine's best float32 matmul rate, "
                "measured now: no step at this thread count can be faster",
                **common,
            )
            figure("train.step.samples_per_s", args.batch_size / (step_ms / 1e3), "samples/s", **common)
            figure(
                "train.step.samples_per_s.reference",
                args.batch_size / (ref_ms / 1e3),
                "samples/s",
                what="the bare modules' forward + backward, as train.step.ms.reference",
                **common,
            )
        if args.profile:
            torch.set_num_threads(1)
            profile_steps(cfg, policy, ds, args.batch_size, min(args.steps, 10))


if __name__ == "__main__":
    main()
