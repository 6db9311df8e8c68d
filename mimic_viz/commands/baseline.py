"""`mimic baseline`: analytic baselines' predictions (constant velocity, goal line) through the contract."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    app.command(
        "baseline",
        help="Predict with an analytic baseline and write PREDICTIONS.parquet for `mimic eval`: cv (constant "
        "speed and yaw rate from the current ego state, the unicycle arc) or goal-line (a straight line to the "
        "goal at the recorded speed). Needs SAMPLES' optional columns v, w (cv) or v, goal_d, goal_cos, "
        "goal_sin (goal-line).\n\n"
        "Example: mimic baseline cv runs/SAMPLES.parquet --out runs/cv/PREDICTIONS.parquet",
    )(baseline_cmd)


def baseline_cmd(
    kind: str = typer.Argument(..., metavar="KIND", help="cv or goal-line."),
    samples: Path = typer.Argument(..., metavar="SAMPLES.parquet", help="The samples to predict for."),
    out: Path = typer.Option(..., "--out", metavar="PREDICTIONS.parquet", help="Where to write the predictions."),
) -> None:
    from mimic_core.eval.baselines import BASELINES, write_baseline

    if kind not in BASELINES:
        raise typer.BadParameter(f"expected one of {', '.join(BASELINES)}, got {kind!r}", param_hint="KIND")
    path = write_baseline(kind, samples, out)
    print(f"wrote {path} (baseline {kind})")
