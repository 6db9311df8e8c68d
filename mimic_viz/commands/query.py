"""`mimic query`: frames or events of a fleet index by a tag condition or SQL; a policy's errors per tag;
closed-loop drives' failure rate per tag."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import typer

from mimic_viz.commands._common import print_json, stdout_console, warn

#: rows a table shows without --top (--json and --out hold them all)
SHOWN = 40
#: events a recording holds at most (--top N for fewer)
VIEW_MAX = 50
#: frame columns shown beside the tags for a condition's hits
HIT_COLUMNS = ("speed", "person_ahead_m", "brightness")


def register(app: typer.Typer) -> None:
    app.command(
        "query",
        help="Query a fleet index (mimic index): a condition on the frames' tags and columns ('crossing_street "
        "and night', 'person_ahead_m < 2 and not night'; SQL: and / or / not, comparisons, is null) gives the "
        "frames it holds on; a query starting with SELECT or WITH is full SQL over the table 'frames' "
        "(polars SQL). --events: the runs of hit frames per log (merged over --merge-gap, peak frame where "
        "--peak is smallest) instead. --per-sample (a policy's errors, mimic eval --per-sample): the error and "
        "failure rate per tag over the query's hits, with the hours and km of the fleet that carry each tag; "
        "with --events, each event's error, worst first. --closed-loop (an index of mimic closed-loop --save-logs "
        "drives): per tag the drives that met it over the query's hits, how many failed, and the failures at the "
        "tag (the failure within one of its events or --at-window seconds after), by kind ('mimic query "
        "runs/cl_fleet true --closed-loop'). --view writes one Rerun recording of the events, "
        "--window seconds either side of each peak, one after another on the 'hits' timeline; logs are found "
        "where they were indexed, or under --logs.\n\n"
        'Example: mimic query runs/fleet "crossing_street and night" --events --top 10 --view runs/hits.rrd',
    )(query)


def query(
    fleet_dir: Path = typer.Argument(..., metavar="FLEET_DIR", help="A fleet index folder (mimic index --out)."),
    text: str = typer.Argument(..., metavar="QUERY", help="A condition on a frame, or SQL (SELECT/WITH)."),
    as_events: bool = typer.Option(False, "--events", help="Merged runs of hit frames per log, not frames."),
    as_json: bool = typer.Option(False, "--json", help="Print the rows as one JSON object."),
    out: Path | None = typer.Option(None, "--out", metavar="HITS.parquet", help="Write the rows to a parquet file."),
    view: Path | None = typer.Option(None, "--view", metavar="OUT.rrd", help="A Rerun recording of the events."),
    top: int | None = typer.Option(
        None,
        "--top",
        min=1,
        help="The first N frames, the N longest events, or with --per-sample and --events the N worst.",
    ),
    per_sample: Path | None = typer.Option(
        None, "--per-sample", metavar="ERRORS.parquet", help="A policy's per-sample errors (mimic eval --per-sample)."
    ),
    metric: str = typer.Option("minADE_1s", "--metric", help="The error of --per-sample (metres)."),
    fail_above: float = typer.Option(
        1.0, "--fail-above", min=0.0, help="A sample whose error is above this (m) is a failure."
    ),
    closed_loop: bool = typer.Option(
        False, "--closed-loop", help="Failure rate per tag of the index's closed-loop drives (--save-logs)."
    ),
    at_window: float = typer.Option(
        3.0, "--at-window", min=0.0, help="--closed-loop: a failure is at a tag up to this long after it (s)."
    ),
    merge_gap: float = typer.Option(1.0, "--merge-gap", min=0.0, help="Events: merge runs this close (s)."),
    min_duration: float = typer.Option(0.0, "--min-duration", min=0.0, help="Events: drop shorter ones (s)."),
    peak: str | None = typer.Option(
        None, "--peak", metavar="EXPR", help="Events: the peak frame is where this is smallest ('person_ahead_m')."
    ),
    window: float = typer.Option(3.0, "--window", min=0.1, help="--view: seconds either side of each peak."),
    logs: list[Path] = typer.Option(
        None, "--logs", metavar="DIR", help="Where the logs are now, if moved since indexed (repeatable)."
    ),
    layers: str | None = typer.Option(None, "--layers", metavar="L1,L2", help="--view: the layers (mimic view's)."),
) -> None:
    import polars as pl

    from mimic_core.fleet import query as q

    frames = q.open_frames(fleet_dir)  # not an index: one line
    q.run_query(fleet_dir, text, frames=frames)  # a bad query: one line, before any file is read
    if closed_loop:
        for flag, given in (("--per-sample", per_sample is not None), ("--events", as_events), ("--view", view)):
            if given:
                raise typer.BadParameter(f"not with {flag}", param_hint="--closed-loop")
        _closed_loop(fleet_dir, text, frames, at_window, as_json, out)
        return
    table_kind = "frames"
    info: dict = {}
    errors = None
    if per_sample is not None:
        from mimic_core.eval.per_sample import read_per_sample

        errors = read_per_sample(per_sample)
    ev = None
    if as_events or view is not None:
        ev = q.query_events(
            fleet_dir,
            text,
            merge_gap_s=merge_gap,
            min_duration_s=min_duration,
            peak=peak,
            top=None if errors is not None else top,
        )
    if errors is not None:
        per_tag, placed, info = q.errors_by_tag(
            fleet_dir, errors, query=text, metric=metric, fail_above=fail_above, frames=frames
        )
        _warn_unplaced(info, per_sample)
        if as_events:
            assert ev is not None
            ev = q.events_with_errors(ev, placed, metric)
            if top is not None:
                ev = ev.head(top)
            rows, table_kind = ev, "events"
        else:
            rows, table_kind = per_tag, "tags"
    elif as_events:
        assert ev is not None
        rows, table_kind = ev, "events"
    else:
        rows = q.query_hits(fleet_dir, text, top=top)
    starts = q.log_first_frames(frames, rows["log"].unique().to_list()) if "log" in rows.columns else {}
    if out is not None:
        from mimic_core.io.atomic import atomic_write

        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(out) as tmp:
            rows.write_parquet(tmp)
    clips = []
    if view is not None:
        assert ev is not None
        clips = _view(fleet_dir, rows if table_kind == "events" else ev, view, window, logs, layers, quiet=as_json)
    paths = q.log_paths(fleet_dir, rows["log"].unique().to_list(), logs) if table_kind == "events" else {}
    if as_json:
        doc: dict = {"query": text, "kind": table_kind, "rows": _json_rows(rows, table_kind, starts, paths, window)}
        if info:
            doc["placed"] = {k: v for k, v in info.items() if k != "tags"}
        if view is not None:
            doc["recording"] = str(view)
            doc["clips"] = [{"label": c.label, "start_s": c.start_s, "end_s": c.end_s} for c in clips]
        print_json(doc)
        return
    _print(rows, table_kind, text, starts, paths, window, metric, fail_above, info, frames, pl)
    if out is not None:
        print(f"wrote {rows.height} rows to {out}")
    if view is not None:
        print(f"wrote {view} ({len(clips)} hits on the 'hits' timeline) - open with: rerun {view}")


def _closed_loop(fleet_dir: Path, text: str, frames, at_window: float, as_json: bool, out: Path | None) -> None:
    from rich.table import Table

    from mimic_core.fleet.closed_loop import FAILURE_KINDS, failures_by_tag
    from mimic_core.fleet.query import ALL_ROW

    table, drives, info = failures_by_tag(fleet_dir, query=text, window_s=at_window, frames=frames)
    if info["logs_not_drives"]:
        names = info["logs_not_drives"]
        warn(f"{fleet_dir}: {len(names)} log(s) are not closed-loop drives, left out: {', '.join(names[:3])}")
    if out is not None:
        from mimic_core.io.atomic import atomic_write

        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(out) as tmp:
            table.write_parquet(tmp)
    if as_json:
        print_json(
            {
                "query": text,
                "kind": "closed_loop",
                "window_s": at_window,
                "rows": table.to_dicts(),
                "drives": drives.to_dicts(),
                "logs_not_drives": info["logs_not_drives"],
            }
        )
        return
    con = stdout_console()
    t = Table(title=f"closed-loop failures per tag over the hits of {text!r} ({info['drives']} drives)")
    for c in ("tag", "drives", "failed", "failure rate", "failed at tag", "at rate", "at tag, by kind"):
        t.add_column(c, justify="left" if c in ("tag", "at tag, by kind") else "right", no_wrap=True)
    for r in table.iter_rows(named=True):
        kinds = ", ".join(f"{k} {r[f'at_{k}']}" for k in FAILURE_KINDS if r[f"at_{k}"])
        t.add_row(
            r["tag"],
            str(r["drives"]),
            str(r["failed"]),
            "-" if r["failure_rate"] is None else f"{100 * r['failure_rate']:.0f}%",
            str(r["failed_at"]),
            "-" if r["at_rate"] is None else f"{100 * r['at_rate']:.0f}%",
            kinds or "-",
            style="bold" if r["tag"] == ALL_ROW else None,
        )
    con.print(t)
    con.print(
        "a drive counts for every tag one of its hit frames carries; failed: its outcome is not reached; "
        f"failed at tag: it failed within one of the tag's events or up to {at_window:g} s after it"
    )
    if out is not None:
        print(f"wrote {table.height} rows to {out}")


def _warn_unplaced(info: dict, per_sample: Path) -> None:
    if info["logs_not_found"]:
        names = info["logs_not_found"]
        warn(f"{per_sample}: {len(names)} log(s) not in the index: {', '.join(map(str, names[:3]))}")
    if info["ambiguous"]:
        warn(f"{per_sample}: {info['ambiguous']} sample(s) left out: their log's name fits two logs at that time")
    rest = info["unplaced"]
    if rest:
        warn(f"{per_sample}: {rest} sample(s) have no indexed frame near their time")


def _view(fleet_dir, ev, save: Path, window: float, logs, layers, quiet: bool) -> list:
    from mimic_core.fleet.query import log_paths
    from mimic_viz.rerun.hits import record_hits

    if ev.height > VIEW_MAX:
        warn(f"--view: the first {VIEW_MAX} of {ev.height} events (--top N for fewer)")
        ev = ev.head(VIEW_MAX)
    if ev.is_empty():
        warn("--view: no hits, nothing to record")
        return []
    paths = log_paths(fleet_dir, ev["log"].unique().to_list(), logs or None)

    def said(clip) -> None:
        if not quiet:
            rows = ", ".join(f"{k} {v}" for k, v in clip.rows.items())
            print(f"{clip.label}: {rows}", file=sys.stderr)

    return record_hits(ev.to_dicts(), paths, save, window_s=window, layers=layers, progress=said)


def _json_rows(rows, kind: str, starts: dict, paths: dict, window: float) -> list[dict]:
    from mimic_viz.fleet_report import view_command

    out = []
    for r in rows.iter_rows(named=True):
        r = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        if kind == "events" and r.get("log") in starts:
            peak_s = (r["peak_ns"] - starts[r["log"]]) / 1e9
            r["peak_s"] = peak_s
            r["start_s"] = (r["start_ns"] - starts[r["log"]]) / 1e9
            if r["log"] in paths:
                r["view"] = view_command(paths[r["log"]], peak_s, window)
        elif kind == "frames" and r.get("log") in starts and r.get("t_ns") is not None:
            r["time_s"] = (r["t_ns"] - starts[r["log"]]) / 1e9
        out.append(r)
    return out


def _fmt(v, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    if isinstance(v, list):
        return ", ".join(map(str, v))
    return str(v)


def _print(rows, kind, text, starts, paths, window, metric, fail_above, info, frames, pl) -> None:
    from rich.table import Table

    from mimic_core.fleet.query import ALL_ROW, is_sql, tag_names
    from mimic_viz.fleet_report import view_command

    con = stdout_console()
    shown = rows.head(SHOWN)
    if kind == "tags":
        t = Table(title=f"{metric} per tag over the hits of {text!r} (failure: above {fail_above:g} m)")
        for c in ("tag", "samples", "mean m", "median m", "p90 m", "failure rate", "fleet hours", "fleet km"):
            t.add_column(c, justify="left" if c == "tag" else "right", no_wrap=True)
        for r in rows.iter_rows(named=True):
            rate = "-" if r["failure_rate"] is None else f"{100 * r['failure_rate']:.1f}%"
            t.add_row(
                r["tag"],
                str(r["samples"]),
                _fmt(r["mean"]),
                _fmt(r["median"]),
                _fmt(r["p90"]),
                rate,
                f"{r['fleet_hours']:.2f}",
                f"{r['fleet_km']:.1f}",
                style="bold" if r["tag"] == ALL_ROW else None,
            )
        con.print(t)
        con.print(
            f"{info['in_query']} of {info['samples']} samples in the query's hits; a sample counts for every tag of "
            "its nearest frame; hours and km: the hit frames of the fleet that carry the tag"
        )
        return
    if kind == "events":
        t = Table(title=f"{rows.height} event(s) of {text!r}")
        cols = ["#", "log", "start s", "duration s", "peak s", "peak frame", "frames"]
        extra = [c for c in rows.columns if c.startswith(("mean_", "max_"))] + (
            ["samples"] if "samples" in rows.columns else []
        )
        for c in cols + extra:
            t.add_column(c, justify="left" if c == "log" else "right", no_wrap=True)
        for i, r in enumerate(shown.iter_rows(named=True), 1):
            s0 = starts.get(r["log"], r["start_ns"])
            t.add_row(
                str(i),
                r["log"],
                f"{(r['start_ns'] - s0) / 1e9:.1f}",
                f"{r['duration_s']:.1f}",
                f"{(r['peak_ns'] - s0) / 1e9:.1f}",
                str(r["peak_frame"]),
                str(r["frames"]),
                *(_fmt(r[c]) for c in extra),
            )
        con.print(t)
        if rows.height > SHOWN:
            con.print(f"... {rows.height - SHOWN} more (--top N, --json or --out for all)")
        first = rows.row(0, named=True) if rows.height else None
        if first is not None and first["log"] in paths:
            peak_s = (first["peak_ns"] - starts.get(first["log"], first["start_ns"])) / 1e9
            con.print(f"open #1: {view_command(paths[first['log']], peak_s, window)}", soft_wrap=True)
        return
    if is_sql(text):
        t = Table(title=f"{rows.height} row(s)")
        for c in rows.columns:
            t.add_column(c, no_wrap=True)
        for r in shown.iter_rows():
            t.add_row(*(_fmt(v, 3) for v in r))
        con.print(t)
    else:
        tags = tag_names(frames.collect_schema())
        t = Table(title=f"{rows.height} frame(s) where {text}")
        for c in ("log", "frame", "time s", *HIT_COLUMNS, "tags"):
            t.add_column(c, justify="left" if c in ("log", "tags") else "right", no_wrap=c != "tags")
        for r in shown.iter_rows(named=True):
            on = [g for g in tags if r.get(g)]
            t.add_row(
                r["log"],
                str(r["frame"]),
                f"{(r['t_ns'] - starts.get(r['log'], r['t_ns'])) / 1e9:.1f}",
                *(_fmt(r.get(c)) for c in HIT_COLUMNS),
                ", ".join(on),
            )
        con.print(t)
    if rows.height > SHOWN:
        con.print(f"... {rows.height - SHOWN} more (--top N, --json or --out for all)")
