"""`mimic closed-loop`: a policy drives the simulated robot along seeded routes; goal reaching, SPL, ..."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.parsing import parse_size
from mimic_viz.commands._common import print_json, progress_display


def register(app: typer.Typer) -> None:
    app.command(
        "closed-loop",
        help="Closed-loop evaluation in the simulated world: the policy (a run or checkpoint directory, or cv, "
        "goal-line, oracle, expert, expert-observed, straight, stationary) drives the simulated robot along N seeded "
        "routes, each frame rendered from where its actions took it; writes OUT/table.md and OUT/results.json "
        "(goal-reaching rate, pedestrian-avoidance rate, SPL, interventions per route, outcomes), and with "
        "--save-logs every drive as OUT/logs/route_NNN.mcap (with each frame's depth and semantics, so mimic "
        "index measures and tags it and mimic query FLEET true --closed-loop gives the failures per tag). With "
        "--failures DIR, for every route not reached a bird's-eye figure DIR/route_NNN.png and a Rerun recording "
        "DIR/route_NNN.rrd (its log is kept under OUT/logs/).\n\n"
        "Example: mimic closed-loop goal-line --routes 5 --length short --seed 0 --pedestrians --out runs/closed_loop "
        "--failures runs/closed_loop/failures",
    )(closed_loop)


def closed_loop(
    policy: str = typer.Argument(
        ...,
        metavar="RUN_DIR_OR_BASELINE",
        help="A run or checkpoint directory, or cv, goal-line, oracle, expert, expert-observed, straight, stationary.",
    ),
    routes: int = typer.Option(20, "--routes", min=1, help="Number of routes."),
    length: str = typer.Option("short", "--length", help="short (~20 m, a turn or a crossing) or long (~400 m)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the routes and their worlds (same seed, same routes)."),
    pedestrians: bool = typer.Option(False, "--pedestrians", help="People walking along and across the routes."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Where table.md, results.json (and logs/) go."),
    save_logs: bool = typer.Option(False, "--save-logs", help="Write every drive as an MCAP log under DIR/logs/."),
    failures: Path = typer.Option(
        None,
        "--failures",
        metavar="DIR",
        help="For every route not reached: "
        "DIR/route_NNN.png (bird's-eye figure) and DIR/route_NNN.rrd (Rerun recording); "
        "keeps the logs of the failed routes under OUT/logs/.",
    ),
    size: str = typer.Option(
        "480x270", "--size", help="Rendered camera size WIDTHxHEIGHT (then resized to the policy's input)."
    ),
    threads: int = typer.Option(1, "--threads", min=1, help="Torch threads for a trained policy."),
    speed_from: str = typer.Option(
        None,
        "--speed-from",
        metavar="HEAD",
        help="A trained MIMIC policy's near-term speed from a shorter head (I, S or M: 1, 2 or 4 s): every final "
        "mode keeps its path and goes along it, over that head's horizon, as far as the head's best anchor goes.",
    ),
    cautious: float = typer.Option(
        None,
        "--cautious",
        metavar="R",
        min=0.0,
        max=1.0,
        help="A trained policy's followed mode driven at the pace of the slowest final mode (by distance in 2 s) "
        "scoring at least R times the best (0 < R <= 1): a stop it predicts but scores second is taken.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    from mimic_core.eval.closed_loop import evaluate

    if length not in ("short", "long"):
        raise typer.BadParameter(f"expected short or long, got {length!r}", param_hint="--length")
    wh = parse_size(size, what="--size")
    with progress_display(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
    ) as bar:
        task = bar.add_task("routes", total=routes)

        def progress(done: int, total: int, last) -> None:
            bar.update(task, completed=done, description=f"routes ({last.outcome})" if last is not None else "routes")

        doc = evaluate(
            policy,
            out,
            routes=routes,
            length=length,
            seed=seed,
            pedestrians=pedestrians,
            save_logs=save_logs or failures is not None,
            size=wh,
            threads=threads,
            progress=progress,
            speed_head=speed_from,
            caution=cautious,
        )
        written = []
        if failures is not None:
            from mimic_viz.closed_loop import keep_failed_logs
            from mimic_viz.failures import closed_loop_failures

            if not save_logs:
                keep_failed_logs(doc, out / "logs")  # --failures alone keeps the logs it draws from
            n_failed = sum(r["outcome"] != "reached" for r in doc["routes"])
            task = bar.add_task("failures", total=n_failed)
            written = closed_loop_failures(
                out,
                failures,
                progress=lambda f: bar.update(task, advance=1, description=f"failures (route {f.index:03d})"),
            )
    if as_json:
        print_json(
            {
                "policy": doc["policy"],
                "settings": doc["settings"],
                "summary": doc["summary"],
                "table": str(out / "table.md"),
                "results": str(out / "results.json"),
                **(
                    {
                        "failures": [
                            {
                                "route": f.index,
                                "kind": f.kind,
                                "outcome": f.outcome,
                                "detail": f.text,
                                "log": f.log,
                                "figure": f.figure,
                                "recording": f.recording,
                            }
                            for f in written
                        ]
                    }
                    if failures is not None
                    else {}
                ),
            }
        )
        return
    print((out / "table.md").read_text().split("\n\n")[1])
    print(f"wrote {out / 'table.md'} and {out / 'results.json'}" + (f"; logs in {out / 'logs'}" if save_logs else ""))
    if failures is not None:
        kept = "" if save_logs else f" (their logs in {out / 'logs'})"
        print(
            f"{len(written)} failed route(s): figures and recordings in {failures}{kept}"
            if written
            else f"no failed route: nothing written to {failures}"
        )
        for f in written:
            print(f"  route {f.index:03d} ({f.kind}): {f.text} -> {f.figure.name}, {f.recording.name}")
