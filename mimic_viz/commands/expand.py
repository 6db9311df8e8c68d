"""`mimic expand`: a curated catalog -> corrective (perturbed) and relit training samples."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.parsing import parse_list, parse_size
from mimic_viz.commands._common import per_log_progress, print_json, warn
from mimic_viz.commands._ray import RAY_HELP, WORKERS_HELP, per_log_backend


def register(app: typer.Typer) -> None:
    app.command(
        "expand",
        help="Expand a catalog's windows with corrective behaviour (history views re-rendered from laterally "
        "shifted poses, labels leading back to the recorded path) and relit variants. Writes one .npz per "
        "sample and OUT/index.parquet; re-running skips finished windows.\n\n"
        "Example: mimic expand recordings/catalog.parquet --out recordings/expanded --alpha -0.5,0.5 "
        "--relight none,dusk,night --workers 2",
    )(expand_cmd)


def expand_cmd(
    catalog: Path = typer.Argument(..., metavar="CATALOG", help="Catalog parquet from `mimic curate`."),
    out: Path = typer.Option(..., "--out", help="Output directory."),
    alpha: str = typer.Option(
        "-0.5,0.5",
        "--alpha",
        metavar="A1,A2,...",
        help="Lateral amplitudes in metres (+ left; 0 keeps the recorded window).",
    ),
    relight: str = typer.Option(
        "none",
        "--relight",
        metavar="STYLES",
        help="Relighting styles: none, night, dusk, overcast, low_sun, rain, warm, cool, "
        "temp:KELVIN (comma-separated; each is one variant).",
    ),
    profile: str = typer.Option("sin", "--profile", help="Shift profile: sin or raised_cosine."),
    longitudinal: float = typer.Option(0.0, "--longitudinal", help="Longitudinal amplitude, metres."),
    depth: str = typer.Option("auto", "--depth", help="Depth: auto, log, ground, or mono:PATH (local checkpoint)."),
    logs: list[Path] = typer.Option(
        None, "--logs", help="Where the catalog's logs are (default: where they were curated from, then its folder)."
    ),
    split: str = typer.Option(None, "--split", help="Only this split (train, val, test)."),
    every: int = typer.Option(1, "--every", min=1, help="Every Nth eligible window."),
    limit: int = typer.Option(None, "--limit", min=1, help="At most this many windows."),
    size: str = typer.Option("256x256", "--size", help="Output image size WxH."),
    no_fuse: bool = typer.Option(False, "--no-fuse", help="Do not fuse neighbour frames into disocclusions."),
    workers: int = typer.Option(None, "--workers", min=1, help=WORKERS_HELP + " One log each."),
    ray: str = typer.Option(None, "--ray", metavar="[ADDRESS]", help=RAY_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.expansion.dataset import ExpandConfig, eligible_rows, expand
    from mimic_core.expansion.synth import SynthConfig

    synth = SynthConfig(size=parse_size(size, what="--size"), depth=depth, **({"fuse": ()} if no_fuse else {}))
    cfg = ExpandConfig(
        alphas=parse_list(alpha, float, what="--alpha"),
        styles=parse_list(relight, what="--relight"),
        profile=profile,
        longitudinal=longitudinal,
        split=split,
        every=every,
        synth=synth,
    )
    rows = eligible_rows(catalog, cfg)  # only to size the progress bar (a lazy scan; expand() filters again)
    if limit is not None:
        rows = rows.head(int(limit))
    n_logs = rows["log"].n_unique() if len(rows) else 0
    with (
        per_log_backend(ray, workers) as (backend, n_workers),
        per_log_progress("expanding", disable=as_json) as prog,
    ):
        task = prog.add_task("", total=n_logs)
        res = expand(
            catalog,
            out,
            cfg,
            logs=logs or None,
            workers=n_workers,
            limit=limit,
            backend=backend,
            progress=lambda name, n: prog.update(task, advance=1, description=f"{name} ({n} windows)"),
        )
    for name, t, why in res.failed:
        warn(f"{name} t={t}: {why}")
    summary = {
        "index": str(res.index),
        "ok": res.ok,
        "skipped": res.skipped,
        "skip_reasons": res.reasons,
        "failed": [{"log": n, "t_ns": t, "error": e} for n, t, e in res.failed],
        "coverage": None if res.coverage != res.coverage else round(res.coverage, 4),
        "amplitudes": res.amplitudes,
    }
    if as_json:
        print_json(summary)
        return
    reasons = ", ".join(f"{k} {v}" for k, v in sorted(res.reasons.items())) or "none"
    print(f"index {res.index}: {res.ok} samples written, {res.skipped} skipped ({reasons}), {len(res.failed)} failed")
    if res.coverage == res.coverage:  # not NaN: some window was usable
        amps = (
            "; ".join(
                f"{a} m: {d['full']} full"
                + (
                    f", {d['limited']} limited (min {d['min_m']:.2f} m, median {d['median_m']:.2f} m)"
                    if d["limited"]
                    else ""
                )
                for a, d in res.amplitudes.items()
            )
            or "none"
        )
        print(f"coverage {100 * res.coverage:.1f}% of the usable windows' variants; amplitudes {amps}")
