"""`mimic failures`: a policy's worst samples as a table; with --out a figure and a recording of each."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, progress_display, stdout_console, warn
from mimic_viz.rerun.options import AnchorsOpt, PredictionsOpt, SamplesOpt


def register(app: typer.Typer) -> None:
    app.command(
        "failures",
        help="The worst samples of a policy by one error of the per-sample file (mimic eval --per-sample): "
        "sample, log, time, behaviour, subset and its errors, worst first. With --out, for each a figure of its "
        "camera frame with the ground truth and the predicted final modes (best green; needs --predictions and "
        "--samples) and a Rerun recording of the log 4 s either side with the policy layers. Logs are found by "
        "name under --logs (default: the folders mimic predict found the catalog's logs in, as the files record, "
        "then the folders of the per-sample and SAMPLES files). Given a mimic closed-loop "
        "folder instead (its results.json), the routes that did not reach their goal, and with --out a bird's-eye "
        "figure route_NNN.png and a recording route_NNN.rrd of each from its saved log (OUT/logs/).\n\n"
        "Example: mimic failures runs/errors.parquet --metric minFDE_1s --top 10 --predictions "
        "runs/PREDICTIONS.parquet --samples runs/SAMPLES.parquet --logs recordings/sample --out runs/failures",
    )(failures)


def failures(
    per_sample: Path = typer.Argument(
        ...,
        metavar="PER_SAMPLE.parquet|CLOSED_LOOP_DIR",
        help="Per-sample errors, as mimic eval --per-sample writes them; or a "
        "mimic closed-loop --out folder (with --save-logs or --failures logs).",
    ),
    metric: str = typer.Option(
        "minFDE_1s",
        "--metric",
        help="Rank by this error: minADE_1s, minFDE_1s, L2_1s, L2_2s, L2_4s or L2_8s (larger is worse).",
    ),
    top: int = typer.Option(20, "--top", min=1, help="How many failures."),
    out: Path = typer.Option(None, "--out", metavar="DIR", help="Write <rank>_<sample>.png and .rrd per failure."),
    predictions: PredictionsOpt = None,
    samples: SamplesOpt = None,
    anchors: AnchorsOpt = None,
    logs: list[Path] = typer.Option(None, "--logs", metavar="DIR", help="Folder(s) holding the logs (repeatable)."),
    window: float = typer.Option(4.0, "--window", min=0.5, help="Seconds of log either side of a failure (--out)."),
    as_json: bool = typer.Option(False, "--json", help="Print the failures (and files written) as JSON."),
) -> None:
    if per_sample.is_dir():
        _closed_loop(per_sample, out, as_json)
        return
    from mimic_core.eval.per_sample import read_per_sample
    from mimic_viz.failures import check_logs_found, default_log_folders, worst_failures
    from mimic_viz.predictions import PolicyData, PolicyInputs

    inputs = PolicyInputs(predictions or (), samples or (), per_sample, anchors)
    table = read_per_sample(per_sample)
    folders = list(dict.fromkeys(logs)) if logs else default_log_folders(per_sample, inputs.samples, inputs.predictions)
    worst = worst_failures(table, metric, top, folders)
    written = []
    if out is not None and worst.height:
        check_logs_found(worst, folders)  # before anything is written
        written = _write(worst, out, metric, PolicyData(inputs), window, quiet=as_json)
    if as_json:
        files = {f.rank: f for f in written}
        print_json(
            [
                {
                    **{k: _clean(v) for k, v in row.items()},
                    **(
                        {
                            "figure": files[row["rank"]].figure,
                            "recording": files[row["rank"]].recording,
                            "frame": files[row["rank"]].frame,
                        }
                        if row["rank"] in files
                        else {}
                    ),
                }
                for row in worst.iter_rows(named=True)
            ]
        )
        return
    _print(worst, metric, per_sample, folders)
    for f in written:
        print(f"wrote {f.figure} and {f.recording} (the failure: frame {f.frame}, marked on text/marks)")


def _write(worst, out: Path, metric: str, policy, window: float, quiet: bool) -> list:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    from mimic_viz.failures import write_failures

    if not policy.has_predictions:
        warn("no --predictions and --samples: the figures show the ground truth only, the recordings no modes")
    with progress_display(
        TextColumn("failures"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=True, disable=quiet
    ) as prog:
        task = prog.add_task("failures", total=worst.height)
        files = write_failures(
            worst, out, metric=metric, policy=policy, window_s=window, progress=lambda f: prog.update(task, advance=1)
        )
    if policy.has_predictions:
        for f in files:
            if not f.modes:
                warn(f"{f.sample_id}: not in the SAMPLES given; its figure shows no modes")
    return files


def _closed_loop(folder: Path, out: Path | None, as_json: bool) -> None:
    """A closed-loop run's failed routes: a table, and with ``out`` a figure and a recording of each."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    from mimic_viz.closed_loop import failed_routes, read_results
    from mimic_viz.failures import closed_loop_failures

    doc = read_results(folder)  # a folder that is not a closed-loop run: one line
    failed = failed_routes(folder)
    written = {}
    if out is not None and failed:
        with progress_display(
            TextColumn("failures"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            transient=True,
            disable=as_json,
        ) as prog:
            task = prog.add_task("failures", total=len(failed))
            written = {
                f.index: f for f in closed_loop_failures(folder, out, progress=lambda f: prog.update(task, advance=1))
            }
    if as_json:
        print_json(
            [
                {
                    "route": f["index"],
                    "kind": f["kind"],
                    "outcome": f["outcome"],
                    "detail": f["detail"],
                    "time_s": f["time_s"],
                    "text": f["text"],
                    "log": f["log"],
                    **(
                        {"figure": written[f["index"]].figure, "recording": written[f["index"]].recording}
                        if f["index"] in written
                        else {}
                    ),
                }
                for f in failed
            ]
        )
        return
    from rich.table import Table

    # the title is a line of its own: a table's title is folded to the table's width
    title = f"{folder}: {len(failed)} of {len(doc.get('routes', []))} routes not reached (policy {doc.get('policy')})"
    table = Table()
    for c in ("route", "kind", "outcome", "detail", "time s", "log"):
        table.add_column(c, justify="right" if c in ("route", "time s") else "left", no_wrap=True)
    for f in failed:
        table.add_row(
            f"{f['index']:03d}",
            str(f["kind"]),
            str(f["outcome"]),
            str(f["detail"] or ""),
            _fmt(f["time_s"], 1),
            f["log"].name if f["log"] else "not saved",
        )
    con = stdout_console()
    need = (
        40
        + max((len(str(f["kind"])) + len(str(f["outcome"])) + len(str(f["detail"] or "")) for f in failed), default=0)
        + 16
    )
    if con.width < need:
        con = stdout_console(need)
    con.print(title)
    con.print(table)
    if failed and any(f["log"] is None for f in failed):
        con.print("log not saved: rerun mimic closed-loop with --save-logs or --failures to draw those routes")
    for f in written.values():
        print(f"wrote {f.figure} and {f.recording}")


def _clean(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def _fmt(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.{digits}f}"


def _print(worst, metric: str, per_sample: Path, folders) -> None:
    from rich.table import Table

    from mimic_viz.failures import ERROR_COLUMNS

    title = f"{per_sample}: the {worst.height} worst samples by {metric}"  # a line of its own, never folded
    table = Table()
    others = [c for c in ERROR_COLUMNS if c != metric]
    names = ["rank", "sample_id", "log", "time s", "behavior", "subset", metric, *others]
    for c in names:
        table.add_column(
            c,
            justify="left" if c in ("sample_id", "log", "behavior", "subset") else "right",
            no_wrap=True,
            style="bold" if c == metric else None,
        )
    for row in worst.iter_rows(named=True):
        table.add_row(
            str(row["rank"]),
            str(row["sample_id"]),
            str(row["log"]),
            _fmt(row["time_s"], 1),
            str(row["behavior"] or ""),
            str(row["subset"] or ""),
            _fmt(row[metric]),
            *(_fmt(row[c]) for c in others),
        )
    con = stdout_console()
    need = 4 + sum(max(len(c), 8) + 3 for c in names) + max((len(str(s)) for s in worst["sample_id"]), default=0)
    if con.width < need:
        con = stdout_console(need)
    con.print(title)
    con.print(table)
    note = "metres; tp_1s: a mode within 1 m of the ground truth at 1 s; n/a: no valid ground truth"
    if worst["time_s"].null_count():
        note += f"; time n/a: log not found under {', '.join(map(str, folders))} (--logs DIR)"
    con.print(note)
