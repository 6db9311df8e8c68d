"""`mimic stats`: dataset statistics of a catalog (or of logs, curated on the fly)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, stdout_console, warn
from mimic_viz.commands.curate import fail_if_nothing_curated


def register(app: typer.Typer) -> None:
    app.command(
        "stats",
        help="Dataset statistics: hours, km, speed distribution, class histogram before and after balancing, "
        "abnormal counts by kind, per-log table.\n\n"
        "Example: mimic stats recordings/catalog.parquet --json",
    )(stats_cmd)


def stats_cmd(
    inputs: list[Path] = typer.Argument(..., metavar="CATALOG_OR_LOGS...", help="A catalog .parquet, or logs/dirs."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
    plot: Path = typer.Option(None, "--plot", help="Also write curation plots to this image (png, pdf, svg)."),
) -> None:
    from mimic_core.curation import curate, scan_catalog
    from mimic_core.curation.stats import catalog_stats

    if len(inputs) == 1 and inputs[0].suffix == ".parquet":
        lf = scan_catalog(inputs[0])
        d = catalog_stats(lf)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            cat = Path(tmp) / "catalog.parquet"
            res = curate(inputs, cat)

            fail_if_nothing_curated(res, " ".join(map(str, inputs)))
            for name, why in res.failed:
                warn(f"skipped {name}: {why}")
            import polars as pl

            lf = pl.read_parquet(cat).lazy()
            d = catalog_stats(lf)
    if plot is not None:
        from mimic_viz.figures import plot_curation_stats  # polars and matplotlib

        plot_curation_stats(lf.collect(), plot)
        d["plot"] = str(plot)
    if as_json:
        print_json(d)
    else:
        _print(d)


def _print(d: dict) -> None:
    from rich.table import Table

    con = stdout_console()
    con.print(
        f"[bold]{d['logs']} logs[/bold], {d['hours']:.3f} h, {d['km']:.3f} km; {d['samples']} samples "
        f"(5 Hz), {d['kept']} kept, {d['abnormal']} abnormal"
    )
    sc = d["split_scheme"]
    # two lines: the reason is long, and a line wrapped after its "; " would end in the separator
    con.print(f"splits: [bold]{sc['scheme']}[/bold] ({sc['reason']})")
    con.print("kept samples " + ", ".join(f"{k} {v}" for k, v in sc["kept"].items()))
    s = d["speed_mps"]
    con.print(f"speed: mean {s['mean']:.2f}, median {s['median']:.2f}, p95 {s['p95']:.2f} m/s")
    h = Table(title="speed distribution")
    h.add_column("m/s")
    h.add_column("samples", justify="right")
    for b in s["histogram"]:
        h.add_row(
            f"{b['from_mps']:.2f}-{b['to_mps']:.2f}" if b["to_mps"] is not None else f">= {b['from_mps']:.2f}",
            str(b["samples"]),
        )
    con.print(h)
    t = Table(title="behaviour classes")
    t.add_column("class")
    t.add_column("before balancing", justify="right")
    t.add_column("after", justify="right")
    for c in sorted(set(d["classes_before_balancing"]) | set(d["classes_after_balancing"])):
        t.add_row(c, str(d["classes_before_balancing"].get(c, 0)), str(d["classes_after_balancing"].get(c, 0)))
    con.print(t)
    if d["abnormal_by_kind"]:
        con.print("abnormal: " + ", ".join(f"{k} {n}" for k, n in d["abnormal_by_kind"].items()))
    p = Table(title="per log")
    for c in ("log", "split", "duration_s", "distance_m", "samples", "kept", "abnormal"):
        p.add_column(c, justify="left" if c in ("log", "split") else "right")
    # under time blocks every log holds all three splits: its catalog split is not the one training uses
    blocks = sc["scheme"] == "time_blocks"
    for r in d["per_log"]:
        p.add_row(
            r["log"],
            "blocks" if blocks else r["split"],
            f"{r['duration_s']:.1f}",
            f"{r['distance_m']:.1f}",
            str(r["samples"]),
            str(r["kept"]),
            str(r["abnormal"]),
        )
    con.print(p)
    if d["logs_with_issues"]:
        con.print(f"recovered issues (as read when curated) in {d['logs_with_issues']} of {d['logs']} logs:")
        for r in d["per_log"]:
            if r["issues"]:  # one line per log, never wrapped
                con.print(f"  {r['log']}: " + "; ".join(r["issues"]), soft_wrap=True, markup=False, highlight=False)
