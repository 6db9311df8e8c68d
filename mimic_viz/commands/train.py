"""`mimic train`: train the MIMIC policy on a curated catalog (and corrective expansions)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from mimic_core.train.config import TRAIN_DEFAULTS, TrainConfig
from mimic_core.train.launch import check_ddp, launch_ddp
from mimic_viz.commands._common import print_json, progress_display, state, warn


def register(app: typer.Typer) -> None:
    app.command(
        "train",
        help="Train the policy on a catalog's train split (validation on its val split): AdamW, cosine "
        "schedule, TensorBoard + CSV scalars, safetensors checkpoints; --resume continues an interrupted "
        "run from its last checkpoint. Frames come from a per-log cache built on first use. --ddp N trains "
        "data-parallel in N processes (torchrun; --batch-size is the global batch).\n\n"
        "--arch vint|citywalker trains the ViNT- or CityWalker-shaped regression baseline instead.\n\n"
        "Example: mimic train --preset cpu-small --catalog recordings/catalog.parquet --out runs/cpu "
        "--max-steps 1500",
    )(train_cmd)


#: the defaults of TrainConfig's fields, the defaults of the options below (tests/cli/test_cli_train.py checks
#: every field has an option of its name and default)
D = TRAIN_DEFAULTS


def train_cmd(
    catalog: Path = typer.Option(..., "--catalog", help="Catalog parquet from `mimic curate`."),
    out: Path = typer.Option(..., "--out", metavar="RUN_DIR", help="Run directory (checkpoints, metrics, tb/)."),
    preset: str = typer.Option(
        D["preset"],
        "--preset",
        help="Model preset: paper, cpu-small, cpu-small-hg (cpu-small whose history frames keep a 4x4 grid), "
        "cpu-small-hg8 (the same grid, 8 channels a cell) or tiny.",
    ),
    arch: str = typer.Option(
        "mimic",
        "--arch",
        help="mimic, or a single-mode regression baseline on the preset's "
        "backbone and sizes: vint (ViNT-shaped) or citywalker (CityWalker-shaped).",
    ),
    model: list[str] = typer.Option(
        None,
        "--model",
        metavar="FIELD=VALUE",
        help="Override a field of the preset's model config, e.g. --model dropout=0.3 (repeatable; values are JSON).",
    ),
    expansions: Path = typer.Option(
        D["expansions"], "--expansions", metavar="DIR", help="`mimic expand` output to mix in."
    ),
    corrective_ratio: float = typer.Option(
        D["corrective_ratio"], "--corrective-ratio", help="Share of corrective samples per batch (with --expansions)."
    ),
    online: list[Path] = typer.Option(
        D["online"],
        "--online",
        metavar="DIR",
        help="`mimic collect-online` output to mix in: the policy's own closed-loop states, labelled by the "
        "privileged expert (DAgger-style; repeatable: the rounds' drives together).",
    ),
    online_ratio: float = typer.Option(
        D["online_ratio"], "--online-ratio", help="Share of online-correction samples per batch (with --online)."
    ),
    yield_weight_max: float = typer.Option(
        D["yield_weight_max"],
        "--yield-weight-max",
        min=1.0,
        max=100.0,
        help="Online samples where the expert yields to someone weigh as much as the others together, "
        "each at most this many times another online sample (with --online).",
    ),
    init_from: Path = typer.Option(
        D["init_from"],
        "--init-from",
        metavar="RUN_DIR",
        help="Start from this run's newest checkpoint (or a checkpoint directory): its weights and anchors.",
    ),
    relight: bool = typer.Option(D["relight"], "--relight", help="Sensor augmentation: relight history frames."),
    sample_weights: str = typer.Option(
        D["sample_weights"],
        "--sample-weights",
        help="Loss weight per sample: catalog (its class-balancing weight) or uniform.",
    ),
    max_steps: int = typer.Option(D["max_steps"], "--max-steps", min=1, help="Training steps."),
    batch_size: int = typer.Option(D["batch_size"], "--batch-size", min=1, help="Samples per step."),
    lr: float = typer.Option(D["lr"], "--lr", help="Peak learning rate (cosine decay to --min-lr-ratio times it)."),
    min_lr_ratio: float = typer.Option(
        D["min_lr_ratio"], "--min-lr-ratio", min=0.0, max=1.0, help="Learning rate at --max-steps, as a share of --lr."
    ),
    weight_decay: float = typer.Option(
        D["weight_decay"], "--weight-decay", min=0.0, help="AdamW weight decay (weights only)."
    ),
    grad_clip: float = typer.Option(
        D["grad_clip"], "--grad-clip", min=0.0, help="Clip the gradient norm to this (0: no clipping)."
    ),
    warmup_steps: int = typer.Option(
        D["warmup_steps"], "--warmup-steps", "--warmup", min=0, help="Linear warmup steps."
    ),
    eval_interval: int = typer.Option(D["eval_interval"], "--eval-interval", min=1, help="Validate every N steps."),
    eval_samples: int = typer.Option(
        D["eval_samples"], "--eval-samples", min=1, help="Validation samples (drawn once from the val split)."
    ),
    ckpt_interval: int = typer.Option(D["ckpt_interval"], "--ckpt-interval", min=1, help="Checkpoint every N steps."),
    keep_checkpoints: int = typer.Option(
        D["keep_checkpoints"], "--keep-checkpoints", min=1, help="Checkpoints kept (the newest)."
    ),
    log_interval: int = typer.Option(
        D["log_interval"], "--log-interval", min=1, help="Write the training loss to the metrics every N steps."
    ),
    anchors: Path = typer.Option(
        D["anchors"], "--anchors", help="Anchors file (default: computed from the train split)."
    ),
    logs: list[Path] = typer.Option(
        D["logs"],
        "--logs",
        help="Where the catalog's logs are (default: where they were curated from, then its folder).",
    ),
    cache_dir: Path = typer.Option(
        D["cache_dir"], "--cache-dir", help="Frame cache folder (default: cache/ beside the catalog)."
    ),
    backbone_cache: bool = typer.Option(
        D["backbone_cache"],
        "--backbone-cache/--no-backbone-cache",
        help="With a frozen backbone, train on its cached outputs (the same outputs, much faster steps).",
    ),
    workers: int = typer.Option(
        D["workers"], "--workers", min=0, help="Data loader worker processes (0 keeps up on a CPU; more for a GPU)."
    ),
    threads: int = typer.Option(D["threads"], "--threads", min=1, help="torch CPU threads (default: torch's)."),
    device: str = typer.Option(D["device"], "--device", help="cpu, cuda or auto."),
    seed: int = typer.Option(D["seed"], "--seed", min=0, help="Seed of weights, batches and masking."),
    ddp: int = typer.Option(
        None,
        "--ddp",
        min=1,
        metavar="N",
        help="Train in N processes on this machine with DistributedDataParallel (launched "
        "by torchrun; gloo on a CPU, nccl with --device cuda); the same results as one "
        "process for the same --batch-size, which must divide by N.",
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="Continue the run in RUN_DIR with its saved settings "
        "(only --max-steps, --workers, --threads, --device may change).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end (no progress bar)."),
) -> None:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from mimic_core.train.loop import train

    def absolute(p: Path | None) -> str | None:  # run.json keeps paths that work from any folder on --resume
        return None if p is None else str(p.resolve())

    overrides = _overrides(model or [])
    if arch != "mimic":
        overrides["architecture"] = arch
    cfg = TrainConfig(
        catalog=absolute(catalog),
        out=str(out),
        preset=preset,
        model=overrides,
        expansions=absolute(expansions),
        corrective_ratio=corrective_ratio,
        online=tuple(str(absolute(p)) for p in online) if online else None,
        online_ratio=online_ratio,
        yield_weight_max=yield_weight_max,
        init_from=absolute(init_from),
        relight=relight,
        sample_weights=sample_weights,
        logs=tuple(absolute(p) for p in logs) if logs else None,
        cache_dir=absolute(cache_dir),
        anchors=absolute(anchors),
        max_steps=max_steps,
        batch_size=batch_size,
        lr=lr,
        min_lr_ratio=min_lr_ratio,
        warmup_steps=warmup_steps,
        weight_decay=weight_decay,
        grad_clip=grad_clip,
        eval_interval=eval_interval,
        eval_samples=eval_samples,
        ckpt_interval=ckpt_interval,
        keep_checkpoints=keep_checkpoints,
        log_interval=log_interval,
        seed=seed,
        workers=workers,
        threads=threads,
        device=device,
        backbone_cache=backbone_cache,
    )
    cfg.model_config()  # a bad preset fails before any work
    if ddp is not None:
        check_ddp(cfg, ddp)
    with progress_display(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        transient=True,
        disable=as_json,
    ) as bar:
        tasks: dict[str, int] = {}

        def on_cache(name: str, done: int, total: int) -> None:
            key = f"cache {name}"
            if key not in tasks:
                tasks[key] = bar.add_task(key, total=total, info="frames")
            bar.update(tasks[key], completed=done)

        def on_progress(m: dict) -> None:
            if "train" not in tasks:
                tasks["train"] = bar.add_task("training", total=m["max_steps"], info="")
            info = f"loss {m['loss']:.3f}"
            if m.get("val_loss") is not None:
                info += f"  val {m['val_loss']:.3f}  minADE_1s {m['val_minade_1s']:.3f} m"
            if m.get("samples_per_s"):
                info += f"  {m['samples_per_s']:.1f} samples/s"
            bar.update(tasks["train"], completed=m["step"], info=info)

        if ddp is not None:
            echo = (lambda line: print(line, file=sys.stderr)) if state.debug else None
            summary = launch_ddp(
                cfg, ddp, resume=resume, progress=on_progress, cache_progress=on_cache, warn=warn, echo=echo
            )
        else:
            res = train(cfg, resume=resume, progress=on_progress, cache_progress=on_cache)
            summary = {
                "run_dir": str(res.run_dir),
                "step": res.step,
                "checkpoint": str(res.checkpoint),
                "wall_s": round(res.wall_s, 1),
                **{k: v for k, v in res.metrics.items() if k not in ("max_steps",)},
            }
    if as_json:
        print_json(summary)
        return
    val = (
        f", val loss {summary['val_loss']:.4f}, val minADE_1s {summary['val_minade_1s']:.3f} m"
        if summary.get("val_loss") is not None
        else ""
    )
    procs = f", {ddp} processes" if ddp is not None else ""
    print(
        f"{summary['run_dir']}: step {summary['step']}, train loss {summary.get('loss', float('nan')):.4f}{val}; "
        f"checkpoint {summary['checkpoint']} ({summary['wall_s']:.0f} s{procs})"
    )


def _overrides(pairs: list[str]) -> dict:
    """``["dropout=0.3", ...]`` -> ``{"dropout": 0.3}`` (values parsed as JSON, else kept as text)."""
    out = {}
    for p in pairs:
        key, sep, value = p.partition("=")
        if not sep or not key.strip():
            raise typer.BadParameter(f"expected FIELD=VALUE, got {p!r}", param_hint="--model")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out
