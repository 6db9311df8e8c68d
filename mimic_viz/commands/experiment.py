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
        "(Tab. III); data: no expansion, sensor augmentation, corrective expansion, both (Tab. IV). Resumable: "
        "finished runs are skipped, interrupted ones resumed. Scales: tiny (main, one seed, minutes on 2 CPU "
        "cores), small, paper (the paper's model; for a GPU).\n\n"
        "Example: mimic experiment main --scale tiny --out runs/experiment-main",
    )(experiment_cmd)


def experiment_cmd(
    name: str = typer.Argument(..., metavar="EXPERIMENT", help="main, heads or data."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="Output folder (data/, runs/, table.md, results.json)."),
    scale_name: str = typer.Option("tiny", "--scale", help="tiny, small or paper."),
    seeds: int = typer.Option(None, "--seeds", min=1, help="Training seeds per row (default: the scale's)."),
    logs: list[Path] = typer.Option(None, "--logs", metavar="DIR", help="Use these logs instead of simulating."),
    preset: str = typer.Option(None, "--preset", help="Override the scale's model preset (paper, cpu-small, tiny)."),
    max_steps: int = typer.Option(None, "--max-steps", min=1, help="Override the scale's training steps."),
    batch_size: int = typer.Option(None, "--batch-size", min=1, help="Override the scale's batch size."),
    threads: int = typer.Option(1, "--threads", min=1, help="torch CPU threads."),
    device: str = typer.Option("cpu", "--device", help="cpu, cuda or auto."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end (no progress lines)."),
) -> None:
    from mimic_core.experiment import run_experiment, scale, variants
    from mimic_core.model import preset as model_preset

    variants(name)  # an unknown experiment or scale fails before any work
    sc = scale(scale_name)
    changes = {k: v for k, v in (("preset", preset), ("max_steps", max_steps), ("batch_size", batch_size))
               if v is not None}
    if preset is not None:
        model_preset(preset)
    sc = sc.replace(**changes)
    command = "mimic " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["experiment"] else None

    def say(text: str) -> None:
        if not as_json:
            print(text, flush=True)

    res = run_experiment(name, out, sc, seeds=seeds, logs=logs or None, threads=threads, device=device,
                         command=command, progress=say)
    if as_json:
        print_json({"experiment": name, "table": str(res.table), "results": str(res.results),
                    "trained": res.trained, "wall_s": res.wall_s})
        return
    print(res.table.read_text())
    print(f"wrote {res.table} and {res.results} ({res.wall_s:.0f} s; trained now: {len(res.trained)} run(s))")
