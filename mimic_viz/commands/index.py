"""`mimic index`: logs -> a fleet index (every frame measured and tagged), optionally audited against truth."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer

from mimic_viz.commands._common import fail_if_every_log_failed, per_log_progress, print_json, stdout_console, warn
from mimic_viz.commands._ray import RAY_HELP, WORKERS_HELP, per_log_backend


def register(app: typer.Typer) -> None:
    app.command(
        "index",
        help="Index logs into a fleet index: one row per camera frame (motion, GPS, brightness, people, "
        "crosswalks, curbs, obstacles and free width from depth and semantics) and one Boolean column per "
        "scenario tag. Re-running skips logs unchanged; the index holds the logs given.\n\n"
        "Example: mimic index recordings/fleet --out recordings/fleet-index --workers 2 --audit",
    )(index_cmd)


def index_cmd(
    inputs: list[Path] = typer.Argument(
        ..., metavar="LOGS_OR_DIRS...", help="MCAP files or folders of them (searched recursively)."
    ),
    out: Path = typer.Option(..., "--out", help="The fleet index's folder (FLEET_DIR)."),
    catalog: list[Path] = typer.Option(
        None, "--catalog", help="A catalog of mimic curate to join (behaviour, abnormal); repeatable."
    ),
    workers: int = typer.Option(None, "--workers", min=1, help=WORKERS_HELP),
    ray: str = typer.Option(None, "--ray", metavar="[ADDRESS]", help=RAY_HELP),
    audit: bool = typer.Option(
        False, "--audit", help="Score the tags of simulated logs against the simulator's truth."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    from mimic_core.fleet.index import build_index
    from mimic_core.io.discover import find_logs

    total = len(find_logs(inputs))
    with (
        per_log_backend(ray, workers) as (backend, n_workers),
        per_log_progress("indexing", disable=as_json) as prog,
    ):
        task = prog.add_task("", total=total)
        res = build_index(
            inputs,
            out,
            catalogs=catalog or (),
            workers=n_workers,
            backend=backend,
            progress=lambda key: prog.update(task, advance=1, description=key),
        )
    if res.nothing_indexed:
        fail_if_every_log_failed(res.failed, out, "indexed")
    for key, why in res.failed:
        warn(f"skipped {key}: {why}")
    summary = {
        "index": str(res.fleet_dir),
        "indexed": len(res.indexed),
        "skipped_unchanged": len(res.skipped),
        "catalog_rejoined": len(res.rejoined),
        "removed": res.removed,
        "failed": [{"log": k, "error": e} for k, e in res.failed],
        "warnings": res.warnings,
        "frames": res.frames,
        "hours": round(res.hours, 4),
        "closed_loop_drives": res.drives,
        "tags": {k: {"events": v["events"], "hours": round(v["hours"], 4)} for k, v in res.tags.items()},
    }
    if audit:
        from mimic_core.fleet.audit import audit_index

        summary["audit"] = audit_index(out, misses=as_json)
    if as_json:
        print_json(summary)
        return
    print(
        f"index {res.fleet_dir}: {res.frames} frames, {res.hours:.2f} h; {len(res.indexed)} logs indexed, "
        f"{len(res.skipped)} unchanged, {len(res.rejoined)} catalog re-joined, {len(res.failed)} failed"
        + (f", {len(res.removed)} no longer given removed" if res.removed else "")
    )
    _print_tags(summary["tags"])
    if res.drives:
        print(
            f"{res.drives} closed-loop drive(s): their failures per tag with "
            f"mimic query {shlex.quote(str(res.fleet_dir))} true --closed-loop"
        )
    if audit:
        _print_audit(summary["audit"])


def _print_tags(tags: dict) -> None:
    from rich.table import Table

    t = Table(title="tags", title_justify="left")
    t.add_column("tag")
    t.add_column("events", justify="right")
    t.add_column("hours", justify="right")
    for name, v in tags.items():
        t.add_row(name, str(v["events"]), f"{v['hours']:.3f}")
    stdout_console().print(t)


def _print_audit(a: dict) -> None:
    from rich.table import Table

    con = stdout_console()
    if not a.get("logs"):
        con.print("audit: no simulator truth in these logs")
        return

    def pct(x) -> str:
        return "-" if x is None else f"{x:.3f}"

    con.print(
        f"audit over {a['logs']} simulated logs, {a['frames']} frames (event level): the tags' events against "
        "the simulator's truth; found events that match a true one (precision), true events found (recall)"
    )
    t = Table()
    for col in ("tag", "found", "of them true", "true", "of them found", "precision", "recall"):
        t.add_column(col, justify="left" if col == "tag" else "right")
    for name, r in a["tags"].items():
        t.add_row(
            name,
            str(r["found"]),
            str(r["found_true"]),
            str(r["truth"]),
            str(r["truth_found"]),
            pct(r["precision"]),
            pct(r["recall"]),
        )
    con.print(t)
