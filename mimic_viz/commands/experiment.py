"""`mimic experiment`: the paper's tables (main, heads, data) on simulated data, resumable."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from mimic_viz.commands._common import print_json


def register(app: typer.Typer) -> None:
    app.command(
        "experiment",
        help="Reproduce one of the paper's tables end to end: simulate logs (or use --logs), curate, expand "
        "where a row needs it, train every row's policy per seed, predict the test split (regular and recovery "
        "samples), evaluate, and write OUT/table.md (mean ± std over seeds) and OUT/results.json. main: CV, goal "
        "line, ViNT*, CityWalker*, MIMIC (Tab. I/II); heads: QF only, S only, L only, I+S+M+L, I+S+M+L+QF "
        "(Tab. III); data: no expansion, sensor augmentation, corrective expansion, both (Tab. IV); closed-loop: "
        "CV, goal line, ViNT*, CityWalker* and MIMIC with each data variant, trained alike and then driven on "
        "the closed-loop simulator's seeded routes (Tab. V: goal reaching, pedestrian avoidance, SPL, "
        "interventions per 400 m; the open-loop scores of the same runs below it). Resumable: "
        "finished runs are skipped, interrupted ones resumed. Scales: tiny (main, one seed, minutes on 2 CPU "
        "cores), small, paper (the paper's model; for a GPU).\n\n"
        "Example: mimic experiment main --scale tiny --out runs/experiment-main",
    )(experiment_cmd)


def experiment_cmd(
    name: str = typer.Argument(..., metavar="EXPERIMENT", help="main, heads, data or closed-loop."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Output folder (data/, runs/, table.md, results.json)."),
    scale_name: str = typer.Option("tiny", "--scale", help="tiny, small or paper."),
    seeds: int = typer.Option(None, "--seeds", min=1, help="Training seeds per row (default: the scale's)."),
    logs: list[Path] = typer.Option(None, "--logs", metavar="DIR", help="Use these logs instead of simulating."),
    preset: str = typer.Option(
        None,
        "--preset",
        help="Override the scale's model preset (paper, cpu-small, cpu-small-hg, cpu-small-hg8, tiny).",
    ),
    max_steps: int = typer.Option(None, "--max-steps", min=1, help="Override the scale's training steps."),
    batch_size: int = typer.Option(None, "--batch-size", min=1, help="Override the scale's batch size."),
    route_seeds: str = typer.Option(
        None, "--route-seeds", metavar="S,S", help="closed-loop: the route seeds to report (default: the scale's, 0,1)."
    ),
    short_routes: int = typer.Option(None, "--short-routes", min=0, help="closed-loop: short routes per seed."),
    long_routes: int = typer.Option(None, "--long-routes", min=0, help="closed-loop: long routes per seed."),
    drive_workers: int = typer.Option(
        None, "--drive-workers", min=1, help="closed-loop: processes that drive routes at once (default 2)."
    ),
    online_routes: int = typer.Option(
        None,
        "--online-routes",
        min=1,
        help="closed-loop, row online: routes per collection seed the base row drives (default 40).",
    ),
    online_steps: int = typer.Option(
        None, "--online-steps", min=1, help="closed-loop, row online: fine-tuning steps (default 1000)."
    ),
    only: str = typer.Option(
        None,
        "--rows",
        metavar="KEY,KEY",
        help="Run only these rows (keys as in the run folders: cv, goal-line, vint, "
        "citywalker, mimic, relight, corrective, relight-corrective, online, ...).",
    ),
    threads: int = typer.Option(1, "--threads", min=1, help="torch CPU threads."),
    device: str = typer.Option("cpu", "--device", help="cpu, cuda or auto."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end (no progress lines)."),
) -> None:
    from mimic_core.experiment import run_experiment, scale, variants
    from mimic_core.model import preset as model_preset

    variants(name)  # an unknown experiment or scale fails before any work
    sc = scale(scale_name)
    if route_seeds is not None:
        try:
            seeds_t = tuple(int(x) for x in route_seeds.split(",") if x.strip())
        except ValueError:
            raise typer.BadParameter(
                f"expected integers separated by commas, got {route_seeds!r}", param_hint="--route-seeds"
            ) from None
        if not seeds_t or min(seeds_t) < 0:
            raise typer.BadParameter(f"expected seeds >= 0, got {route_seeds!r}", param_hint="--route-seeds")
        route_seeds = seeds_t
    changes = {
        k: v
        for k, v in (
            ("preset", preset),
            ("max_steps", max_steps),
            ("batch_size", batch_size),
            ("route_seeds", route_seeds),
            ("short_routes", short_routes),
            ("long_routes", long_routes),
            ("drive_workers", drive_workers),
            ("online_routes", online_routes),
            ("online_steps", online_steps),
        )
        if v is not None
    }
    if preset is not None:
        model_preset(preset)
    sc = sc.replace(**changes)
    command = "mimic " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["experiment"] else None

    def say(text: str) -> None:
        if not as_json:
            print(text, flush=True)

    res = run_experiment(
        name,
        out,
        sc,
        seeds=seeds,
        logs=logs or None,
        threads=threads,
        device=device,
        command=command,
        progress=say,
        only=[k.strip() for k in only.split(",") if k.strip()] if only else None,
    )
    if as_json:
        print_json(
            {
                "experiment": name,
                "table": str(res.table),
                "results": str(res.results),
                "trained": res.trained,
                "wall_s": res.wall_s,
            }
        )
        return
    print(res.table.read_text())
    print(f"wrote {res.table} and {res.results} ({res.wall_s:.0f} s; trained now: {len(res.trained)} run(s))")
