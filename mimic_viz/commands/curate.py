"""`mimic curate`: logs -> dataset catalog (parquet), optionally audited against simulator truth."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import (
    camera_option,
    fail_if_every_log_failed,
    per_log_progress,
    print_json,
    stdout_console,
    warn,
)
from mimic_viz.commands._ray import RAY_HELP, WORKERS_HELP, per_log_backend


def register(app: typer.Typer) -> None:
    app.command(
        "curate",
        help="Curate logs into a catalog with one row per 5 Hz sample: behaviour class, abnormal flags, "
        "goals, balancing, split. Re-running skips logs already in the catalog unchanged.\n\n"
        "Example: mimic curate recordings/sample --out recordings/catalog.parquet --workers 2 --audit",
    )(curate_cmd)


def curate_cmd(
    inputs: list[Path] = typer.Argument(
        ..., metavar="LOGS_OR_DIRS...", help="MCAP files or folders of them (searched recursively)."
    ),
    out: Path = typer.Option(..., "--out", help="Catalog to write (parquet)."),
    workers: int = typer.Option(None, "--workers", min=1, help=WORKERS_HELP),
    ray: str = typer.Option(None, "--ray", metavar="[ADDRESS]", help=RAY_HELP),
    straight_keep: float = typer.Option(0.35, "--straight-keep", help="Fraction of straight samples kept."),
    seed: int = typer.Option(0, "--seed", help="Seed of goals, balancing and splits."),
    audit: bool = typer.Option(False, "--audit", help="Score labels against the simulator's /sim/truth."),
    camera: str = camera_option(),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.curation import CurationConfig, curate, scan_catalog
    from mimic_core.curation.audit import audit_labels
    from mimic_core.io.discover import find_logs

    cfg = CurationConfig(straight_keep=straight_keep, seed=seed, camera=camera)
    total = len(find_logs(inputs))
    with (
        per_log_backend(ray, workers) as (backend, n_workers),
        per_log_progress("curating", disable=as_json) as prog,
    ):
        task = prog.add_task("", total=total)
        res = curate(
            inputs,
            out,
            cfg,
            workers=n_workers,
            backend=backend,
            progress=lambda name: prog.update(task, advance=1, description=name),
        )
    fail_if_nothing_curated(res, out)
    for name, why in res.failed:
        warn(f"skipped {name}: {why}")
    summary = {
        "catalog": str(res.catalog),
        "rows": res.rows,
        "processed": len(res.processed),
        "skipped_unchanged": len(res.skipped),
        "failed": [{"log": n, "error": e} for n, e in res.failed],
        "issues": res.issues,
    }
    if audit:
        summary["audit"] = audit_labels(scan_catalog(out))
    if as_json:
        print_json(summary)
        return
    print(
        f"catalog {res.catalog}: {res.rows} samples; {len(res.processed)} logs curated, "
        f"{len(res.skipped)} unchanged, {len(res.failed)} failed"
    )
    if audit:
        _print_audit(summary["audit"])


def fail_if_nothing_curated(res, where) -> None:
    """Every log failed (``res``: a :class:`~mimic_core.curation.CurateResult`; curate() then wrote nothing): an
    error, exit 1; the one log's own line, or a warning per log and one line naming ``where``."""
    if res.nothing_curated:
        fail_if_every_log_failed(res.failed, where, "curated")


def _print_audit(a: dict) -> None:
    from rich.table import Table

    con = stdout_console()
    if not a.get("samples"):
        con.print("audit: no simulator truth in these logs")
        return
    con.print(
        f"audit over {a['logs']} logs, {a['samples']} samples: behaviour accuracy "
        f"[bold]{a['behavior_accuracy']:.3f}[/bold] ({a['behavior_samples']} samples), abnormal recall "
        f"[bold]{a['abnormal_recall']:.3f}[/bold], precision [bold]{a['abnormal_precision']:.3f}[/bold] "
        f"({a['abnormal_truth_samples']} truly abnormal samples)"
    )
    t = Table(title="confusion (rows: truth, columns: curated)")
    classes = list(a["confusion"])
    t.add_column("truth")
    for c in classes:
        t.add_column(c, justify="right")
    for r in classes:
        t.add_row(r, *(str(a["confusion"][r].get(c, 0)) for c in classes))
    con.print(t)
    for kind, d in a["abnormal_by_kind"].items():
        con.print(f"  {kind}: recall {d['recall']:.3f} over {d['truth_samples']} samples")
