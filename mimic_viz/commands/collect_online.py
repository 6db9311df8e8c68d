"""`mimic collect-online`: a trained policy drives seeded routes; every step relabelled by the privileged expert."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.parsing import parse_size
from mimic_viz.commands._common import print_json, progress_display


def register(app: typer.Typer) -> None:
    app.command(
        "collect-online",
        help="Online corrections (DAgger-style): the policy (a run or checkpoint directory) drives N seeded "
        "short or long routes with pedestrians in the closed-loop simulator, interventions on, and at every "
        "5 Hz step the privileged expert (the route's safe path, yielding to the people it reads from the scene) "
        "labels the state the policy put the robot in. Writes OUT/collect.json, OUT/index.parquet and one "
        "OUT/drives/route_NNN.npz per route; `mimic train --online OUT` mixes them in. Choose a route seed "
        "the closed-loop table does not report on.\n\n"
        "Example: mimic collect-online runs/cpu_small --routes 40 --seed 500 --out runs/online",
    )(collect_online_cmd)


def collect_online_cmd(
    policy: str = typer.Argument(..., metavar="RUN_DIR", help="A run or checkpoint directory."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Where collect.json, index.parquet, drives/ go."),
    routes: int = typer.Option(40, "--routes", min=1, help="Number of routes."),
    length: str = typer.Option("short", "--length", help="short (~20 m) or long (~400 m)."),
    seed: int = typer.Option(500, "--seed", min=0, help="Route seed (not one the closed-loop table reports)."),
    beta: float = typer.Option(
        0.0, "--beta", min=0.0, max=1.0, help="Share of steps the expert drives instead of the policy."
    ),
    expert_yields: bool = typer.Option(
        False,
        "--expert-yields",
        help="The expert also drives every step where it yields to someone (a safety driver letting people pass), "
        "so the drives hold waiting and setting-off states.",
    ),
    expert_foresight: str = typer.Option(
        "truth",
        "--expert-foresight",
        help="What the expert knows of the people: truth (their true future) or observed (only how they move "
        "now, going on or turning back), so that its choice to yield is one the policy could make from what it sees.",
    ),
    crossing_share: float = typer.Option(
        0.5,
        "--crossing-share",
        help="Share of the short routes with someone crossing the robot's path (the closed-loop suites' 0.5; "
        "1 meets twice the crossers in the same drives).",
    ),
    size: str = typer.Option("480x270", "--size", help="Rendered camera size WIDTHxHEIGHT."),
    workers: int = typer.Option(1, "--workers", min=1, help="Routes driven at once (processes)."),
    threads: int = typer.Option(1, "--threads", min=1, help="Torch threads per process."),
    as_json: bool = typer.Option(False, "--json", help="Print collect.json's summary as one JSON object."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    from mimic_core.eval.closed_loop.online import CollectConfig, collect_online

    if length not in ("short", "long"):
        raise typer.BadParameter(f"expected short or long, got {length!r}", param_hint="--length")
    cfg = CollectConfig(
        routes=routes,
        length=length,
        seed=seed,
        size=parse_size(size, what="--size"),
        beta=beta,
        threads=threads,
        expert_yields=expert_yields,
        expert_foresight=expert_foresight,
        crossing_share=crossing_share,
    )
    with progress_display(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
    ) as bar:
        task = bar.add_task("routes", total=routes)
        doc = collect_online(
            policy,
            out,
            cfg,
            workers=workers,
            progress=lambda done, total, o: bar.update(task, completed=done, description=f"routes ({o['outcome']})"),
        )
    s = doc["summary"]
    if as_json:
        print_json({"samples": doc["samples"], "summary": s, "out": str(out)})
        return
    print(
        f"{doc['samples']} samples from {s['routes']} routes of seed {seed}: {s['reached_without_intervention']} "
        f"driven without an intervention, {s['interventions']} interventions ({s['interventions_per_400m']} per "
        f"400 m); labels by the privileged expert"
    )
    print(f"wrote {out / 'collect.json'}, {out / 'index.parquet'} and {out / 'drives'}")
