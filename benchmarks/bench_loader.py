"""Does the data loader keep up with training? Loader samples/s against what one cpu-small step consumes.

Runs on a catalog (``--catalog``; its frame caches are built first, outside the
timing) or, by default, on two 60 s simulated logs (480 x 270) curated into a
temporary folder. Measures, in the same run:

- the loader: a torch DataLoader over :class:`mimic_core.train.data.PolicyDataset`
  with the training sampler, 0 and 2 worker processes (relighting off and on),
  samples per second over ``--batches`` batches after the first;
- the reference: samples per second one ``cpu-small`` training step consumes
  (forward + backward + AdamW step on a batch of ``--batch-size``, median over
  ``--steps`` steps after a warm-up one).

Both again on the path ``mimic train`` takes for cpu-small without relighting or
expansions: the frozen backbone's cached per-frame outputs
(:mod:`mimic_core.train.feature_cache`) instead of images (a much faster step,
so the loader must be faster too). Goal: loader >= 5x the training step.
Prints one JSON object per line.

    python benchmarks/bench_loader.py [--catalog CATALOG] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
import warnings
from pathlib import Path


def emit(**d) -> None:
    print(json.dumps(d), flush=True)


def sample_catalog(folder: Path) -> Path:
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    simulate_logs(folder / "logs", 2, 60.0, seed=11)
    curate([folder / "logs"], folder / "catalog.parquet")
    return folder / "catalog.parquet"


def loader_rate(ds, batch_size: int, workers: int, batches: int, seed: int = 0) -> float:
    """Samples/s of the training loader over ``batches`` batches after the first (worker start-up excluded)."""
    import torch
    from torch.utils.data import DataLoader

    from mimic_core.train.data import StepSampler, collate

    sampler = StepSampler(ds.n_regular, ds.n_corrective, batch_size, seed=seed, steps=batches + 1)
    it = iter(
        DataLoader(
            ds,
            batch_sampler=sampler,
            collate_fn=collate,
            num_workers=workers,
            generator=torch.Generator().manual_seed(0),
        )
    )
    next(it)
    t = time.perf_counter()
    n = sum(len(meta) for _batch, meta in it)
    return n / (time.perf_counter() - t)


def make_policy(ds):
    import torch

    from mimic_core.model import MimicPolicy, preset
    from mimic_core.train.loop import training_anchors

    cfg = preset("cpu-small")
    torch.manual_seed(0)
    return MimicPolicy(cfg, training_anchors(ds, cfg.anchors_per_horizon, cfg.horizons))


def step_rate(policy, ds, batch_size: int, steps: int) -> tuple[float, float]:
    """(samples/s, median s per step) of training steps of ``policy`` on batches from ``ds``."""
    from mimic_core.model import policy_loss
    from mimic_core.train.data import StepSampler, collate
    from mimic_core.train.loop import TrainConfig, make_optimizer

    cfg, anchors = policy.config, policy.anchors
    policy.train()
    opt = make_optimizer(policy, TrainConfig(catalog="-", out="-"))
    sampler = StepSampler(ds.n_regular, 0, batch_size, seed=1)
    batches = [collate([ds[k] for k in sampler.batch(s)])[0] for s in range(steps + 1)]
    times = []
    for i, batch in enumerate(batches):
        t = time.perf_counter()
        out = policy(batch)
        loss, _ = policy_loss(out, batch, anchors, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i:  # the first step is a warm-up
            times.append(time.perf_counter() - t)
    med = statistics.median(times)
    return batch_size / med, med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--catalog", type=Path, help="a catalog (default: two simulated 60 s logs)")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--batches", type=int, default=20, help="loader batches timed")
    ap.add_argument("--steps", type=int, default=5, help="training steps timed")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the training step")
    args = ap.parse_args()

    import torch

    from mimic_core.model import preset
    from mimic_core.train.data import DataConfig, PolicyDataset
    from mimic_core.train.frame_cache import open_cache

    torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore")
    cfg = preset("cpu-small")
    with tempfile.TemporaryDirectory() as tmp:
        catalog = args.catalog or sample_catalog(Path(tmp))
        data = {
            relight: PolicyDataset(
                catalog, "train", DataConfig.for_model(cfg.history, cfg.image_size, relight=relight, relight_p=0.5)
            )
            for relight in (False, True)
        }
        ds = data[False]
        emit(
            figure="train.loader.setup",
            catalog=str(catalog),
            train_samples=ds.n_regular,
            history=cfg.history,
            image_size=cfg.image_size,
            batch_size=args.batch_size,
            threads=args.threads,
        )
        policy = make_policy(ds)
        ref, med = step_rate(policy, ds, args.batch_size, args.steps)
        emit(
            figure="train.loader.samples_per_s.reference",
            value=round(ref, 2),
            unit="samples/s",
            what=f"one cpu-small training step on images (forward + backward + AdamW) at batch "
            f"{args.batch_size}, {args.threads} torch thread(s); median {med * 1000:.0f} ms per step",
        )
        for relight in (False, True):
            for workers in (0, 2):
                rate = loader_rate(data[relight], args.batch_size, workers, args.batches)
                emit(
                    figure="train.loader.samples_per_s",
                    value=round(rate, 1),
                    unit="samples/s",
                    workers=workers,
                    relight=relight,
                    ratio_to_step=round(rate / ref, 1),
                    goal_ratio=5.0,
                )
        # the cached-backbone path (what mimic train uses for cpu-small without relighting/expansions)
        from mimic_core.train.loop import attach_backbone_features

        feats = PolicyDataset(catalog, "train", DataConfig.for_model(cfg.history, cfg.image_size))
        t = time.perf_counter()
        attach_backbone_features(policy, [feats])
        emit(
            figure="train.loader.backbone_cache_build_s",
            value=round(time.perf_counter() - t, 1),
            unit="s",
            frames=sum(len(open_cache(ld.sidecar)) for ld in feats.logs.values()),
            what="one-off: the frozen backbone over every cached frame (0 when already cached)",
        )
        ref_f, med_f = step_rate(policy, feats, args.batch_size, max(args.steps, 10))
        emit(
            figure="train.loader.features.samples_per_s.reference",
            value=round(ref_f, 2),
            unit="samples/s",
            what=f"one cpu-small training step on cached backbone outputs at batch {args.batch_size}, "
            f"{args.threads} torch thread(s); median {med_f * 1000:.0f} ms per step",
        )
        for workers in (0, 2):
            rate = loader_rate(feats, args.batch_size, workers, args.batches)
            emit(
                figure="train.loader.features.samples_per_s",
                value=round(rate, 1),
                unit="samples/s",
                workers=workers,
                ratio_to_step=round(rate / ref_f, 1),
                goal_ratio=5.0,
            )


if __name__ == "__main__":
    main()
