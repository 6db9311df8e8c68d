"""`mimic anchors`: K-means trajectory anchors from a catalog's training futures."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.errors import ConfigError
from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "anchors",
        help="Compute the policy's anchors alone: K-means over the train split's 8 s futures, per horizon "
        "(T/8, T/4, T/2, T), saved as safetensors (what `mimic train --anchors` reads).\n\n"
        "Example: mimic anchors recordings/catalog.parquet --out recordings/anchors.safetensors --k 64",
    )(anchors_cmd)


def anchors_cmd(
    catalog: Path = typer.Argument(..., metavar="CATALOG", help="Catalog parquet from `mimic curate`."),
    out: Path = typer.Option(..., "--out", help="Anchors file to write (.safetensors)."),
    k: int = typer.Option(None, "--k", min=1, help="Anchors per horizon (default: the preset's; paper 64)."),
    preset: str = typer.Option("paper", "--preset", help="Model preset whose horizons (and k) to use."),
    logs: list[Path] = typer.Option(
        None, "--logs", help="Where the catalog's logs are (default: where they were curated from, then its folder)."
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="K-means seed."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.model import preset as get_preset
    from mimic_core.train.data import DataConfig, PolicyDataset
    from mimic_core.train.loop import training_anchors

    if out.suffix != ".safetensors":
        raise ConfigError(f"{out}: the anchors file must end in .safetensors")
    cfg = get_preset(preset)
    k = k or cfg.anchors_per_horizon
    ds = PolicyDataset(
        catalog,
        "train",
        DataConfig.for_model(cfg.history, cfg.image_size, cfg.future_steps),
        logs=logs or None,
        with_images=False,
    )
    anchors = training_anchors(ds, k, cfg.horizons, seed)
    anchors.save(out)
    summary = {
        "anchors": str(out),
        "k": anchors.k,
        "horizons": list(anchors.horizons),
        "train_samples": ds.n_regular,
        "split_scheme": ds.split_info.scheme,
    }
    if as_json:
        print_json(summary)
    else:
        print(
            f"{out}: {anchors.k} anchors per horizon {list(anchors.horizons)} from {ds.n_regular} training "
            f"futures ({ds.split_info.scheme} split)"
        )
