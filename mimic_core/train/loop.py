"""Training the policy (``mimic train``): one loop that reads top to bottom.

``train(TrainConfig)`` builds the training and validation datasets over a
catalog (+ optional ``mimic expand`` outputs), computes the anchors from the
training futures (or loads ``anchors``), and runs AdamW with linear warmup and
cosine decay. Every ``eval_interval`` steps it measures the validation loss and
minADE_1s of the final modes; every ``ckpt_interval`` steps it saves a
checkpoint. A run directory::

    RUN_DIR/run.json                     the TrainConfig, the data (counts, split scheme), the model config
    RUN_DIR/anchors.safetensors          the anchors the run uses
    RUN_DIR/metrics.csv                  step, elapsed_s, lr, train_loss, val_loss, val_minade_1s, samples_per_s
    RUN_DIR/tb/events.out.tfevents.*     the same scalars for TensorBoard
    RUN_DIR/checkpoints/step_000400/     model.safetensors, config.json, anchors.safetensors (the model's
                                         checkpoint) + train_state.safetensors / train_state.json
                                         (AdamW moments, torch RNG states, step; no pickle)
    RUN_DIR/checkpoints/latest           the name of the newest complete checkpoint

Resuming (``resume=True``) loads the newest checkpoint and continues; an
interruption loses at most one checkpoint interval. Runs are deterministic for
a seed on a CPU: batch s is a pure function of (seed, s) (:class:`~.data.StepSampler`),
the weights start from ``torch.manual_seed(seed)``, token masking draws from its
own generator, and both RNG states travel in the checkpoint, so a resumed run
ends with the same weights as an uninterrupted one. The learning-rate schedule
is a function of the step (:func:`get_lr`), so it needs no saved state.

With a frozen backbone (``cpu-small``) the run trains on the backbone's cached
outputs (:mod:`.feature_cache`, computed once per log, per relighting style
when relighting, and once for the corrective samples' views): the same
outputs, about 25x faster steps on a CPU.

Under torchrun (``torchrun --nproc-per-node N -m mimic_core.train``) the same
loop trains data-parallel (:mod:`.distributed`): each process takes its share
of every global batch, gradients are averaged by DistributedDataParallel,
only rank 0 writes the run directory, and the weights match a single
process's for the same global batch (``batch_size`` is the global batch).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import torch
from torch.utils.data import DataLoader

from mimic_core.errors import ConfigError
from mimic_core.io.atomic import atomic_write_text
from mimic_core.train import distributed as dist_
from mimic_core.train.config import TrainConfig
from mimic_core.train.errors import TrainError
from mimic_core.train.feature_cache import (
    backbone_key,
    ensure_corrective_features,
    ensure_features,
    ensure_online_features,
)
from mimic_core.train.metrics import min_ade

if TYPE_CHECKING:
    from mimic_core.model.anchors import Anchors
    from mimic_core.model.build import PolicyNet
    from mimic_core.model.config import ModelConfig
    from mimic_core.train.data import DataConfig, PolicyDataset

#: what a loader yields: (batch of tensors as the model reads them, per-sample metadata) (:func:`~.data.collate`)
Batch: TypeAlias = tuple[dict[str, torch.Tensor], list[dict]]

#: settings a resumed run may change (how it runs, not what it computes; another device or thread
#: count can change the floating-point results, so determinism holds only when they are kept)
RUNTIME_FIELDS = ("max_steps", "workers", "threads", "device")
CSV_COLUMNS = ("step", "elapsed_s", "lr", "train_loss", "val_loss", "val_minade_1s", "samples_per_s")
STATE_TENSORS = "train_state.safetensors"
STATE_JSON = "train_state.json"


# -- small named helpers -------------------------------------------------------------------------


def get_lr(step: int, cfg: TrainConfig) -> float:
    """Linear warmup to ``lr`` over ``warmup_steps``, then cosine decay to ``lr * min_lr_ratio`` at ``max_steps``."""
    min_lr = cfg.lr * cfg.min_lr_ratio
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / (cfg.warmup_steps + 1)
    span = max(cfg.max_steps - cfg.warmup_steps, 1)
    u = min(max((step - cfg.warmup_steps) / span, 0.0), 1.0)
    return min_lr + 0.5 * (1.0 + math.cos(math.pi * u)) * (cfg.lr - min_lr)


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def get_batch(loader: Iterator[Batch], device: torch.device) -> dict[str, torch.Tensor]:
    """The next training batch (the loader's sampler fixes which samples step s gets)."""
    batch, _meta = next(loader)
    return to_device(batch, device)


def train_step(
    policy: PolicyNet,
    batch: dict[str, torch.Tensor],
    anchors: Anchors,
    model_cfg: ModelConfig,
    opt: torch.optim.Optimizer,
    mask_gen: torch.Generator,
    grad_clip: float,
) -> float:
    """Forward (tokens masked from ``mask_gen``), loss, backward, clip, AdamW step; returns the loss.

    The MIMIC policy computes only the trajectories the loss reads (the positive anchors', see
    :meth:`~mimic_core.model.MimicPolicy.forward`): the same loss and gradients."""
    from mimic_core.model import MimicPolicy, policy_loss

    lazy = {"lazy_trajectories": True} if isinstance(policy, MimicPolicy) else {}
    out = policy(batch, generator=mask_gen, **lazy)
    loss, _parts = policy_loss(out, batch, anchors, model_cfg)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_([p for p in policy.parameters() if p.requires_grad], grad_clip)
    opt.step()
    return float(loss.detach())


def make_optimizer(policy: torch.nn.Module, cfg: TrainConfig) -> torch.optim.AdamW:
    """AdamW over the trainable parameters; no weight decay on biases, norms and embeddings (1-D).

    The fused implementation where the parameters' device has one (CPU, CUDA): the same update as
    the default per-parameter loop (to float rounding), in one kernel instead of ~10 small ops per
    parameter tensor."""
    params = [p for p in policy.parameters() if p.requires_grad]
    decay = [p for p in params if p.ndim >= 2]
    no_decay = [p for p in params if p.ndim < 2]
    fused = bool(params) and all(p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
        lr=cfg.lr,
        betas=(0.9, 0.95),
        fused=fused or None,
    )


@torch.no_grad()
def estimate_loss(
    policy: PolicyNet, loader: Iterable[Batch], anchors: Anchors, model_cfg: ModelConfig, device: torch.device
) -> dict[str, float]:
    """Validation loss (sample-weighted) and minADE_1s of the final modes, in eval mode; RNG untouched."""
    from mimic_core.model import policy_loss

    was_training = policy.training
    policy.eval()
    total, weight, ades = 0.0, 0.0, []
    with torch.random.fork_rng(devices=[]):
        for batch, _meta in loader:
            batch = to_device(batch, device)
            out = policy(batch, mask_tokens=False)
            loss, _ = policy_loss(out, batch, anchors, model_cfg)
            w = float(batch["weight"].sum())
            total += float(loss) * w
            weight += w
            modes, _, _ = policy.final_modes(out)
            ades.append(min_ade(modes.cpu().numpy(), batch["future"].cpu().numpy(), batch["valid"].cpu().numpy()))
    policy.train(was_training)
    ade = np.concatenate(ades) if ades else np.zeros(0)
    return {
        "val_loss": total / weight if weight > 0 else float("nan"),
        "val_minade_1s": float(np.nanmean(ade)) if np.isfinite(ade).any() else float("nan"),
    }


def optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """The optimizer's state as flat tensors ``state.<param>.<key>`` + its JSON-able param groups."""
    sd = opt.state_dict()
    tensors = {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            t = v if torch.is_tensor(v) else torch.tensor(v)
            tensors[f"state.{pid}.{k}"] = t.detach().cpu().contiguous().clone()
    return tensors, {"param_groups": sd["param_groups"]}


def load_optimizer_tensors(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], groups: dict) -> None:
    state: dict[int, dict] = {}
    for key, t in tensors.items():
        if not key.startswith("state."):
            continue
        _, pid, name = key.split(".", 2)
        state.setdefault(int(pid), {})[name] = t
    opt.load_state_dict({"state": state, "param_groups": groups["param_groups"]})


def save_state(
    ckpt_root: Path,
    step: int,
    policy: PolicyNet,
    anchors: Anchors,
    opt: torch.optim.Optimizer,
    mask_gen: torch.Generator,
    extra: dict,
    keep: int,
    log_window: tuple[float, int] = (0.0, 0),
) -> Path:
    """Checkpoint of step ``step``: the model (``save_checkpoint``) + optimizer and RNG states (and the
    running train-loss sum and count since the last metrics row), written into a temporary folder
    renamed into place, then ``latest`` updated; older ones beyond ``keep`` removed."""
    from safetensors.torch import save_file

    from mimic_core.model import save_checkpoint

    ckpt_root.mkdir(parents=True, exist_ok=True)
    final = ckpt_root / f"step_{step:06d}"
    tmp = Path(tempfile.mkdtemp(dir=ckpt_root, prefix=".tmp-"))
    try:
        save_checkpoint(tmp, policy, anchors, extra)
        tensors, groups = optimizer_tensors(opt)
        tensors["rng.torch"] = torch.get_rng_state()
        tensors["rng.mask"] = mask_gen.get_state()
        save_file(tensors, str(tmp / STATE_TENSORS))
        (tmp / STATE_JSON).write_text(
            json.dumps({"step": step, "optimizer": groups, "log_window": list(log_window)}, indent=1)
        )
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    atomic_write_text(ckpt_root / "latest", final.name + "\n")
    done = sorted(p for p in ckpt_root.glob("step_*") if p.is_dir())
    for old in done[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    """The newest complete checkpoint of a run directory, or None."""
    root = Path(run_dir) / "checkpoints"
    try:
        name = (root / "latest").read_text().strip()
    except OSError:
        return None
    p = root / name
    return p if (p / "config.json").is_file() and (p / STATE_JSON).is_file() else None


def load_state(
    ckpt: Path, policy: torch.nn.Module, opt: torch.optim.Optimizer, mask_gen: torch.Generator
) -> tuple[int, tuple[float, int]]:
    """Restore weights, optimizer and RNG states from a checkpoint; returns (its step, its log window)."""
    from safetensors.torch import load_file

    from mimic_core.model.checkpoint import MODEL_FILE, load_weights

    state = load_file(str(ckpt / MODEL_FILE))
    # strict: a renamed layer must not resume from random weights
    load_weights(policy, state, ckpt / MODEL_FILE, against="the run's model")
    tensors = load_file(str(ckpt / STATE_TENSORS))
    meta = json.loads((ckpt / STATE_JSON).read_text())
    load_optimizer_tensors(opt, tensors, meta["optimizer"])
    torch.set_rng_state(tensors["rng.torch"])
    mask_gen.set_state(tensors["rng.mask"])
    loss_sum, n = meta.get("log_window", (0.0, 0))
    return int(meta["step"]), (float(loss_sum), int(n))


class MetricsLog:
    """metrics.csv (rows after a resumed step are dropped first) + TensorBoard scalars."""

    def __init__(self, run_dir: Path, start_step: int):
        from torch.utils.tensorboard import SummaryWriter

        self.path = run_dir / "metrics.csv"
        rows = []
        if start_step > 0 and self.path.is_file():
            with open(self.path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= start_step]
        buf = io.StringIO()
        w = csv.DictWriter(buf, CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(self.path, buf.getvalue())
        self._file = open(self.path, "a", newline="")  # noqa: SIM115 - appended to until close()
        self._csv = csv.DictWriter(self._file, CSV_COLUMNS)
        self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=start_step if start_step > 0 else None)

    def write(self, row: dict) -> None:
        self._csv.writerow({k: ("" if row.get(k) is None else row[k]) for k in CSV_COLUMNS})
        self._file.flush()
        for k, v in row.items():
            if k != "step" and v is not None and k != "elapsed_s":
                self.tb.add_scalar(k.replace("_", "/", 1) if k.startswith(("train_", "val_")) else k, v, row["step"])
        self.tb.flush()

    def close(self) -> None:
        self._file.close()
        self.tb.close()


def training_anchors(train_ds: PolicyDataset, k: int, horizons: tuple[int, ...], seed: int = 0) -> Anchors:
    """K-means anchors (``mimic_core.model.compute_anchors``) over a dataset's regular futures."""
    from mimic_core.model import AnchorError, compute_anchors

    fut, valid = train_ds.regular_futures()
    try:
        return compute_anchors(fut, valid, k=k, seed=seed, horizons=horizons)
    except AnchorError as e:
        raise TrainError(f"{train_ds.split} split of the catalog: {e}") from None


def use_backbone_cache(cfg: TrainConfig, model_cfg: ModelConfig, train_ds: PolicyDataset) -> bool:
    """Whether the run trains on cached backbone outputs: a frozen backbone (relit frames and corrective
    views get caches of their own, :mod:`.feature_cache`)."""
    return bool(cfg.backbone_cache and model_cfg.freeze_backbone)


def attach_backbone_features(
    policy: PolicyNet, datasets: Iterable[PolicyDataset], progress: Callable[[str, int, int], None] | None = None
) -> None:
    """Compute (or reuse) the cached backbone outputs each dataset serves: every log's frames, each
    relighting style's relit frames when the dataset relights, its corrective samples' views and its
    online-correction frames."""
    from mimic_core.expansion.relight import Relighting

    key = backbone_key(policy)
    relighting = Relighting()

    def report(what: str):
        return None if progress is None else (lambda d, t: progress(what, d, t))

    for ds in datasets:
        sidecars, relit, frames = {}, {}, {}  # frames: each log's frame cache (checked to be there)
        for name, ld in ds.logs.items():
            if ld.sidecar is None:
                raise TrainError(f"{name}: opened without images, so it has no frames to cache features of")
            frames[name] = ld.sidecar
            sidecars[name] = ensure_features(ld.sidecar, policy, key, progress=report(f"{name} features"))[0]
        if ds.cfg.relight:
            # First every relit cache no other process is building (runs trained at once share the work),
            # then, waiting, those that were being built elsewhere.
            pending = [(name, style) for name in sidecars for style in ds.cfg.relight_styles]
            for wait in (False, True):
                later = []
                for name, style in pending:
                    side, built = ensure_features(
                        frames[name],
                        policy,
                        key,
                        progress=report(f"{name} features, {style}"),
                        style=style,
                        relighting=relighting,
                        wait=wait,
                    )
                    if built is None:
                        later.append((name, style))
                    else:
                        relit.setdefault(style, {})[name] = side
                pending = later
        corrective = (
            ensure_corrective_features(ds, policy, key, progress=report("corrective features"))[0]
            if ds.n_corrective
            else None
        )
        online = ensure_online_features(ds, policy, key, progress=report("online features"))[0] if ds.n_online else None
        history_patches = policy.config.coarse_grid > 0  # the baselines' configs have it too, always 0
        ds.attach_features(sidecars, relit or None, corrective, online, history_patches=history_patches)


def init_weights(policy: PolicyNet, source: str | os.PathLike[str]) -> Path:
    """Start ``policy`` from the weights of a run's newest checkpoint (or a checkpoint directory), strictly
    (the same architecture); returns the checkpoint used."""
    from mimic_core.model.checkpoint import load_checkpoint, load_weights
    from mimic_core.train.predict import resolve_checkpoint

    ckpt = resolve_checkpoint(source)
    trained, _anchors, _extra = load_checkpoint(ckpt)
    load_weights(policy, trained.state_dict(), ckpt, against="the run's model (init_from)")
    return ckpt


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train config: device='cuda' but no CUDA device is available")
    return torch.device(name)


@dataclass
class TrainResult:
    run_dir: Path
    step: int
    checkpoint: Path
    metrics: dict
    wall_s: float


# -- the loop's steps -------------------------------------------------------------------------------


def _due(step: int, interval: int, max_steps: int) -> bool:
    """Whether an every-``interval``-steps event (a metrics row, validation, a checkpoint) falls on
    ``step``; the last step always has one."""
    return step % interval == 0 or step == max_steps


def resolve_run(cfg: TrainConfig, resume: bool) -> tuple[TrainConfig, Path | None]:
    """The settings the run trains with and the checkpoint it resumes from (None for a new run).

    A resumed run keeps the settings saved in ``run.json`` except :data:`RUNTIME_FIELDS`; a new run
    refuses a directory that already holds one."""
    run_dir = Path(cfg.out)
    previous = latest_checkpoint(run_dir)
    if resume:
        if previous is None:
            raise TrainError(f"{run_dir}: nothing to resume (no complete checkpoint)")
        saved = TrainConfig.from_dict(json.loads((run_dir / "run.json").read_text())["train_config"])
        # a resumed run keeps its settings; where it lives is where it was asked to resume
        return replace(saved, out=cfg.out, **{f: getattr(cfg, f) for f in RUNTIME_FIELDS}), previous
    if previous is not None:
        raise TrainError(f"{run_dir}: already holds a run (pass --resume to continue it, or another --out)")
    return cfg, None


def build_datasets(
    cfg: TrainConfig,
    model_cfg: ModelConfig,
    ctx: dist_.DistContext,
    cache_progress: Callable[[str, int, int], None] | None = None,
) -> tuple[DataConfig, PolicyDataset, PolicyDataset]:
    """(data config, training dataset, validation dataset) over the catalog's train and val splits.

    Rank 0 builds the per-log frame caches first, the other processes then read them. Validation takes
    ``eval_samples`` regular samples (a seeded draw), never relit, corrective nor online."""
    from mimic_core.train.data import DataConfig, PolicyDataset

    data_cfg = DataConfig.for_model(
        model_cfg.history,
        model_cfg.image_size,
        model_cfg.future_steps,
        corrective_ratio=cfg.corrective_ratio if cfg.expansions else 0.0,
        online_ratio=cfg.online_ratio if cfg.online else 0.0,
        yield_weight_max=cfg.yield_weight_max,
        relight=cfg.relight,
        sample_weights=cfg.sample_weights,
    )
    common: dict[str, Any] = {"logs": cfg.logs, "cache_dir": cfg.cache_dir, "progress": cache_progress}
    with dist_.main_first(ctx):
        train_ds = PolicyDataset(cfg.catalog, "train", data_cfg, expansions=cfg.expansions, online=cfg.online, **common)
        val_ds = PolicyDataset(
            cfg.catalog,
            "val",
            replace(data_cfg, relight=False, corrective_ratio=0.0, online_ratio=0.0),
            rows=lambda df: df.sample(min(df.height, cfg.eval_samples), seed=cfg.seed).sort("log", "t_ns"),
            **common,
        )
    if train_ds.n_regular == 0:
        raise TrainError(f"{cfg.catalog}: the train split has no kept samples")
    return data_cfg, train_ds, val_ds


def run_anchors(cfg: TrainConfig, model_cfg: ModelConfig, train_ds: PolicyDataset, previous: Path | None) -> Anchors:
    """The run's anchors, fixed for the run: the resumed checkpoint's, the ``init_from`` checkpoint's,
    ``cfg.anchors``, or K-means over the training futures."""
    from mimic_core.model import Anchors

    if previous is not None:
        return Anchors.load(previous / "anchors.safetensors")
    if cfg.init_from:
        from mimic_core.train.predict import resolve_checkpoint

        return Anchors.load(resolve_checkpoint(cfg.init_from) / "anchors.safetensors")
    if cfg.anchors:
        return Anchors.load(cfg.anchors)
    return training_anchors(train_ds, model_cfg.anchors_per_horizon, model_cfg.horizons, cfg.seed)


def write_run_record(
    run_dir: Path,
    cfg: TrainConfig,
    model_cfg: ModelConfig,
    train_ds: PolicyDataset,
    val_ds: PolicyDataset,
    anchors: Anchors,
    features: bool,
    ctx: dist_.DistContext,
) -> None:
    """A new run's ``anchors.safetensors`` and ``run.json`` (settings, model config, data, processes)."""
    anchors.save(run_dir / "anchors.safetensors")
    record = {
        "train_config": cfg.to_dict(),
        "model_config": model_cfg.to_dict(),
        "config_hash": model_cfg.config_hash(),
        "train_data": train_ds.describe(),
        "val_data": val_ds.describe(),
        "backbone_features_cached": features,
        "processes": ctx.world,
    }
    atomic_write_text(run_dir / "run.json", json.dumps(record, indent=1, default=str))


def train_batches(
    cfg: TrainConfig, train_ds: PolicyDataset, corrective_ratio: float, ctx: dist_.DistContext, start_step: int
) -> Iterator[Batch]:
    """An iterator over the training batches of steps ``start_step .. max_steps - 1`` (this process's
    share of each under torchrun), each (batch, meta)."""
    from mimic_core.train.data import StepSampler, collate

    sampler = StepSampler(
        train_ds.n_regular,
        train_ds.n_corrective,
        cfg.batch_size,
        corrective_ratio=corrective_ratio,
        n_online=train_ds.n_online,
        online_ratio=train_ds.cfg.online_ratio,
        seed=cfg.seed,
        start_step=start_step,
        steps=cfg.max_steps - start_step,
    )
    batches = dist_.DistributedStepSampler(sampler, ctx) if ctx.enabled else sampler
    loader = DataLoader(
        train_ds,
        batch_sampler=batches,
        collate_fn=collate,
        num_workers=cfg.workers,
        persistent_workers=cfg.workers > 0,
        generator=torch.Generator().manual_seed(0),
    )
    return iter(loader)


class _Window:
    """What a metrics row reports since the last one: the mean train loss (its sum and count travel in a
    checkpoint, so a resumed run's first row matches), and the throughput over the steps this process
    timed (validation time excluded)."""

    def __init__(self, loss_sum: float, n: int, batch_size: int, t_start: float):
        self.loss_sum, self.n, self.batch_size, self.t_start = loss_sum, n, batch_size, t_start
        self.restart_clock()

    def restart_clock(self) -> None:
        self.t, self.steps = time.perf_counter(), 0

    def add(self, loss: float) -> None:
        self.loss_sum += loss
        self.n += 1
        self.steps += 1

    def head(self, step: int, lr: float) -> dict:
        return {"step": step, "elapsed_s": round(time.perf_counter() - self.t_start, 3), "lr": lr}

    def take_row(self, step: int, lr: float) -> dict:
        """The training part of a metrics row; starts the next window."""
        now = time.perf_counter()
        row = {
            "step": step,
            "elapsed_s": round(now - self.t_start, 3),
            "lr": lr,
            "train_loss": self.loss_sum / self.n,
            "samples_per_s": self.steps * self.batch_size / max(now - self.t, 1e-9),
        }
        self.loss_sum, self.n = 0.0, 0
        self.t, self.steps = now, 0
        return row


# -- the loop ---------------------------------------------------------------------------------------


def train(
    cfg: TrainConfig,
    *,
    resume: bool = False,
    progress: Callable[[dict], None] | None = None,
    on_step: Callable[[int], None] | None = None,
    cache_progress: Callable[[str, int, int], None] | None = None,
) -> TrainResult:
    """Run (or resume) training; see the module docstring. A resumed run keeps the settings saved in
    ``run.json`` except :data:`RUNTIME_FIELDS`, taken from ``cfg``.

    progress(dict) after every step: step, max_steps, loss, lr, samples_per_s, and val_loss /
    val_minade_1s once known. on_step(step) after every step (after any checkpoint of that step).
    cache_progress(log name, frames done, total) while a frame cache is built.
    """
    from mimic_core.model import build_policy

    t_start = time.perf_counter()
    cfg, previous = resolve_run(cfg, resume)
    run_dir, ckpt_root = Path(cfg.out), Path(cfg.out) / "checkpoints"
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = resolve_device(cfg.device)
    ctx = dist_.setup(device.type)  # a single process outside torchrun
    device = dist_.device_of(ctx, device)
    dist_.check_batch_size(ctx, cfg.batch_size)
    model_cfg = cfg.model_config()

    data_cfg, train_ds, val_ds = build_datasets(cfg, model_cfg, ctx, cache_progress)
    anchors = run_anchors(cfg, model_cfg, train_ds, previous)
    dist_.broadcast_anchors(ctx, anchors)

    # model and optimizer, seeded (a resumed run then loads its weights, moments and RNG states)
    torch.manual_seed(cfg.seed)
    policy = build_policy(model_cfg, anchors).to(device)  # MIMIC or a regression baseline
    policy.train()
    opt = make_optimizer(policy, cfg)
    mask_gen = torch.Generator().manual_seed(cfg.seed + 1)
    step, (loss_sum, loss_n) = load_state(previous, policy, opt, mask_gen) if previous else (0, (0.0, 0))
    if previous is None and cfg.init_from:
        init_weights(policy, cfg.init_from)
    features = use_backbone_cache(cfg, model_cfg, train_ds)
    if features:
        with dist_.main_first(ctx):
            attach_backbone_features(policy, (train_ds, val_ds), cache_progress)
    model = dist_.wrap_model(ctx, policy, device)  # DDP under torchrun; ``policy`` is what is saved

    run_dir.mkdir(parents=True, exist_ok=True)
    if previous is None and ctx.is_main:
        write_run_record(run_dir, cfg, model_cfg, train_ds, val_ds, anchors, features, ctx)
    log = MetricsLog(run_dir, step) if ctx.is_main else None
    extra = {
        "split_info": train_ds.split_info.to_dict(),
        "catalog_hash": train_ds.catalog_hash,
        "data_config": data_cfg.to_dict(),
        "train_config": cfg.to_dict(),
    }
    loader = train_batches(cfg, train_ds, data_cfg.corrective_ratio, ctx, step)
    val_loader = _val_loader(cfg, val_ds)

    def one_step(batch: dict[str, torch.Tensor], step: int) -> float:
        if not ctx.enabled:
            return train_step(policy, batch, anchors, model_cfg, opt, mask_gen, cfg.grad_clip)
        args = (anchors, model_cfg, opt, mask_gen, cfg.grad_clip, step, cfg.seed, cfg.batch_size)
        return dist_.ddp_train_step(ctx, model, policy, batch, *args)

    last_ckpt = previous
    metrics: dict = {}
    window = _Window(loss_sum, loss_n, cfg.batch_size, t_start)
    try:
        while step < cfg.max_steps:
            lr = get_lr(step, cfg)
            for group in opt.param_groups:
                group["lr"] = lr
            loss = one_step(get_batch(loader, device), step)
            step += 1
            window.add(loss)
            metrics.update(step=step, max_steps=cfg.max_steps, loss=loss, lr=lr)

            row = window.take_row(step, lr) if _due(step, cfg.log_interval, cfg.max_steps) else None
            if row is not None:
                metrics["samples_per_s"] = row["samples_per_s"]
            if ctx.is_main and len(val_ds) and _due(step, cfg.eval_interval, cfg.max_steps):
                val = estimate_loss(policy, val_loader, anchors, model_cfg, device)
                metrics.update(val)
                row = {**(row or window.head(step, lr)), **val}
                window.restart_clock()  # validation time is not training throughput
            if row is not None and log is not None:
                log.write(row)

            if _due(step, cfg.ckpt_interval, cfg.max_steps):
                if ctx.is_main:
                    state = {**extra, "step": step, "metrics": _finite(metrics)}
                    window_state = (window.loss_sum, window.n)
                    last_ckpt = save_state(
                        ckpt_root, step, policy, anchors, opt, mask_gen, state, cfg.keep_checkpoints, window_state
                    )
                else:
                    last_ckpt = ckpt_root / f"step_{step:06d}"  # written by rank 0
            if progress is not None:
                progress(dict(metrics))
            if on_step is not None:
                on_step(step)
    finally:
        if log is not None:
            log.close()
    dist_.barrier(ctx)  # every rank returns once rank 0's last checkpoint is complete
    return TrainResult(run_dir, step, last_ckpt, _finite(metrics), time.perf_counter() - t_start)


def _val_loader(cfg: TrainConfig, val_ds):

    from mimic_core.train.data import collate

    return DataLoader(val_ds, batch_size=cfg.batch_size, shuffle=False, collate_fn=collate, num_workers=0)


def _finite(d: dict) -> dict:
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in d.items()}


__all__ = [
    "CSV_COLUMNS",
    "TrainConfig",
    "TrainResult",
    "estimate_loss",
    "get_batch",
    "get_lr",
    "init_weights",
    "latest_checkpoint",
    "load_state",
    "make_optimizer",
    "save_state",
    "train",
    "train_step",
    "training_anchors",
]
