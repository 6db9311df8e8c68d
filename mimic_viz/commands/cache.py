"""`mimic cache`: build the per-log caches of resized 5 Hz frames that training reads."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.errors import LogError
from mimic_viz.commands._common import print_json, progress_display


def register(app: typer.Typer) -> None:
    app.command(
        "cache",
        help="Build (or check) the memory-mapped frame cache of every log of a catalog, or of logs: resized "
        "5 Hz frames, rebuilt when a log's content hash changes. `mimic train` builds missing caches itself.\n\n"
        "Example: mimic cache recordings/catalog.parquet --size 128",
    )(cache_cmd)


def cache_cmd(
    inputs: list[Path] = typer.Argument(..., metavar="CATALOG_OR_LOGS...", help="A catalog .parquet, or logs/dirs."),
    size: int = typer.Option(256, "--size", help="Square image size in pixels (the model's image_size)."),
    cache_dir: Path = typer.Option(
        None, "--cache-dir", help="Cache folder (default: cache/ beside the catalog, or beside each log)."
    ),
    logs: list[Path] = typer.Option(
        None, "--logs", help="Where a catalog's logs are (default: where they were curated from, then its folder)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    from mimic_core.train.frame_cache import default_cache_dir, ensure_cache

    jobs = _jobs(inputs, logs, cache_dir, default_cache_dir)
    done = []
    with progress_display(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        transient=True,
        disable=as_json,
    ) as bar:
        for path, folder, frames, key, camera in jobs:
            task = bar.add_task(key, total=None)
            cache, built = ensure_cache(
                path,
                size,
                folder,
                frames=frames,
                progress=lambda d, t, task=task: bar.update(task, completed=d, total=t),
                key=key,
                camera=camera,
            )
            bar.remove_task(task)
            done.append(
                {
                    "log": key,
                    "frames": len(cache),
                    "built": built,
                    "sidecar": str(cache.sidecar),
                    "foreground": cache.fg is not None,
                }
            )
    if as_json:
        print_json({"size": size, "logs": done})
        return
    for d in done:
        print(
            f"{d['log']}: {d['frames']} frames at {size}x{size} {'built' if d['built'] else 'up to date'} "
            f"({d['sidecar']})"
        )


def _jobs(inputs, logs, cache_dir, default_cache_dir):
    """(log path, cache folder, frames it must hold, key, camera) for each log to cache (a catalog's camera:
    the one its log was curated from, ``curate --camera``; None: the log's default)."""
    import polars as pl

    from mimic_core.curation import catalog_log_roots, scan_catalog
    from mimic_core.curation.catalog import catalog_cameras
    from mimic_core.expansion.dataset import find_log_paths
    from mimic_core.io.discover import find_logs

    if len(inputs) == 1 and inputs[0].suffix == ".parquet":
        catalog = inputs[0]
        lf = scan_catalog(catalog)
        df = lf.select("log", "frame", *(["camera"] if "camera" in lf.collect_schema().names() else [])).collect()
        cameras = catalog_cameras(df)
        names = df["log"].unique().sort().to_list()
        roots = list(logs) if logs else catalog_log_roots(catalog)
        paths = find_log_paths(names, roots)
        missing = [n for n in names if n not in paths]
        if missing:
            raise LogError(missing[0], f"log of {catalog} not found under {', '.join(map(str, roots))}")
        folder = Path(cache_dir) if cache_dir else default_cache_dir(catalog)
        return [(paths[n], folder, df.filter(pl.col("log") == n)["frame"].to_numpy(), n, cameras.get(n)) for n in names]
    found = find_logs(inputs)
    if not found:
        raise LogError(", ".join(map(str, inputs)), "no .mcap logs found")
    return [(p, Path(cache_dir) if cache_dir else p.resolve().parent / "cache", None, p.name, None) for p in found]
