"""`mimic closed-loop`: a policy drives the simulated robot along seeded routes; goal reaching, SPL, ..."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "closed-loop",
        help="Closed-loop evaluation in the simulated world: the policy (a run or checkpoint directory, or cv, "
        "goal-line, oracle, straight, stationary) drives the simulated robot along N seeded routes, each frame "
        "rendered from where its actions took it; writes OUT/table.md and OUT/results.json (goal-reaching rate, "
        "pedestrian-avoidance rate, SPL, interventions per route, outcomes), and with --save-logs every drive "
        "as OUT/logs/route_NNN.mcap.\n\n"
        "Example: mimic closed-loop goal-line --routes 5 --length short --seed 0 --pedestrians --out runs/closed_loop",
    )(closed_loop)


def closed_loop(
    policy: str = typer.Argument(..., metavar="RUN_DIR_OR_BASELINE",
                                 help="A run or checkpoint directory, or cv, goal-line, oracle, straight, stationary."),
    routes: int = typer.Option(20, "--routes", min=1, help="Number of routes."),
    length: str = typer.Option("short", "--length", help="short (~20 m, a turn or a crossing) or long (~400 m)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the routes and their worlds (same seed, same routes)."),
    pedestrians: bool = typer.Option(False, "--pedestrians", help="People walking along and across the routes."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Where table.md, results.json (and logs/) go."),
    save_logs: bool = typer.Option(False, "--save-logs", help="Write every drive as an MCAP log under DIR/logs/."),
    size: str = typer.Option("480x270", "--size", help="Rendered camera size WIDTHxHEIGHT (then resized to the "
                             "policy's input)."),
    threads: int = typer.Option(1, "--threads", min=1, help="Torch threads for a trained policy."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from mimic_core.eval.closed_loop import evaluate
    from mimic_core.parsing import parse_size

    if length not in ("short", "long"):
        raise typer.BadParameter(f"expected short or long, got {length!r}", param_hint="--length")
    wh = parse_size(size, what="--size")
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  transient=True) as bar:
        task = bar.add_task("routes", total=routes)

        def progress(done: int, total: int, last) -> None:
            bar.update(task, completed=done, description=f"routes ({last.outcome})" if last is not None else "routes")

        doc = evaluate(policy, out, routes=routes, length=length, seed=seed, pedestrians=pedestrians,
                       save_logs=save_logs, size=wh, threads=threads, progress=progress)
    if as_json:
        print_json({"policy": doc["policy"], "settings": doc["settings"], "summary": doc["summary"],
                    "table": str(out / "table.md"), "results": str(out / "results.json")})
        return
    print((out / "table.md").read_text().split("\n\n")[1])
    print(f"wrote {out / 'table.md'} and {out / 'results.json'}"
          + (f"; logs in {out / 'logs'}" if save_logs else ""))
