"""`mimic report`: one self-contained HTML page about a fleet index (and a policy's errors over it)."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "report",
        help="Write one HTML page about a fleet index (mimic index) that opens from disk with no network "
        "(plotly.js embedded once): logs, hours and km; hours and km per tag split by lighting (day, dusk, "
        "night); the tags' co-occurrence; speed and curvature distributions; the catalog's abnormal segments. "
        "With --per-sample (a policy's errors, mimic eval --per-sample): the error and failure rate per tag and "
        "each tag's worst samples with the mimic view command that opens each (logs found where they were "
        "indexed, or under --logs). With --closed-loop (an index of mimic closed-loop --save-logs drives): the "
        "failure rate per tag, the failures at each tag (within --at-window seconds after it) and the failed "
        "drives.\n\n"
        "Example: mimic report runs/fleet --per-sample runs/errors.parquet --out runs/fleet.html",
    )(report)


def report(
    fleet_dir: Path = typer.Argument(..., metavar="FLEET_DIR", help="A fleet index folder (mimic index --out)."),
    out: Path = typer.Option(..., "--out", metavar="REPORT.html", help="The HTML file to write."),
    per_sample: Path | None = typer.Option(
        None, "--per-sample", metavar="ERRORS.parquet", help="A policy's per-sample errors (mimic eval --per-sample)."
    ),
    metric: str = typer.Option("minADE_1s", "--metric", help="The error of --per-sample (metres)."),
    fail_above: float = typer.Option(
        1.0, "--fail-above", min=0.0, help="A sample whose error is above this (m) is a failure."
    ),
    logs: list[Path] = typer.Option(
        None, "--logs", metavar="DIR", help="Where the logs are now, if moved since indexed (repeatable)."
    ),
    closed_loop: bool = typer.Option(
        False, "--closed-loop", help="The failure rate per tag of the index's closed-loop drives (--save-logs)."
    ),
    at_window: float = typer.Option(
        3.0, "--at-window", min=0.0, help="--closed-loop: a failure is at a tag up to this long after it (s)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print what the page holds as JSON."),
) -> None:
    from mimic_viz.fleet_report import build_report

    done = build_report(
        fleet_dir,
        out,
        per_sample=per_sample,
        metric=metric,
        fail_above=fail_above,
        logs=list(logs) if logs else None,
        closed_loop=closed_loop,
        at_window_s=at_window,
    )
    if as_json:
        print_json(done)
    else:
        print(
            f"wrote {out}: {done['figures']} figures over {done['logs']} logs, "
            f"{done['hours']:.2f} h, {done['km']:.2f} km"
        )
