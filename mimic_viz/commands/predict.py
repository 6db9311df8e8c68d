"""`mimic predict`: a trained policy's modes on a catalog split -> PREDICTIONS.parquet + SAMPLES.parquet."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, progress_display


def register(app: typer.Typer) -> None:
    app.command(
        "predict",
        help="Run a trained policy on a catalog split and write PREDICTIONS.parquet (one row per sample, head and "
        "mode) and SAMPLES.parquet beside it (ground truth); formats in docs/policy-files.md. --recovery adds "
        "the samples with a lateral perturbation applied to the observations (subset recovery).\n\n"
        "Example: mimic predict runs/cpu recordings/catalog.parquet --split test --out runs/cpu/PREDICTIONS.parquet",
    )(predict_cmd)


def predict_cmd(
    source: Path = typer.Argument(..., metavar="RUN_DIR_OR_CHECKPOINT", help="A run directory or a checkpoint."),
    catalog: Path = typer.Argument(..., metavar="CATALOG", help="Catalog parquet from `mimic curate`."),
    out: Path = typer.Option(..., "--out", help="PREDICTIONS.parquet to write (SAMPLES.parquet goes beside it)."),
    split: str = typer.Option("test", "--split", help="train, val or test."),
    recovery: bool = typer.Option(False, "--recovery", help="Also the perturbed (recovery) samples."),
    alpha: float = typer.Option(
        0.5, "--alpha", help="Lateral shift of the recovery samples, metres (+/- alternating)."
    ),
    logs: list[Path] = typer.Option(
        None, "--logs", help="Where the catalog's logs are (default: where they were curated from, then its folder)."
    ),
    cache_dir: Path = typer.Option(
        None, "--cache-dir", help="Frame cache folder (default: cache/ beside the catalog)."
    ),
    batch_size: int = typer.Option(32, "--batch-size", min=1, help="Samples per forward pass."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    from mimic_core.train.predict import predict

    with progress_display(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        transient=True,
        disable=as_json,
    ) as bar:
        tasks: dict[str, int] = {}

        def on_progress(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        res = predict(
            source,
            catalog,
            out,
            split=split,
            recovery=recovery,
            alpha=alpha,
            logs=logs or None,
            cache_dir=cache_dir,
            batch_size=batch_size,
            device=device,
            progress=on_progress,
        )
    summary = {
        "predictions": str(res.predictions),
        "samples": str(res.samples),
        "n_samples": res.n_samples,
        "n_recovery": res.n_recovery,
        "rows": res.rows,
        "checkpoint": str(res.checkpoint),
    }
    if as_json:
        print_json(summary)
        return
    rec = f" ({res.n_recovery} recovery)" if recovery else ""
    print(f"{res.predictions}: {res.rows} rows for {res.n_samples} samples{rec}; {res.samples}")
