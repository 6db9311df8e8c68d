"""`mimic figure`: publication panels of chosen camera frames."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import warn
from mimic_viz.rerun.options import CatalogOpt, PredictionsOpt, SamplesOpt


def register(app: typer.Typer) -> None:
    app.command(
        "figure",
        help="Publication-quality panels of camera frames: the fisheye image with the ground-truth future "
        "projected through the calibrated camera (dots at 1, 2, 4, 8 s), the catalog's goal, a bird's-eye "
        "inset and a caption (log, time, behaviour); several frames make a grid. With a policy's --predictions and "
        "--samples, the final modes of the samples at those frames too (the best green).\n\n"
        "Example: mimic figure recordings/sample/log_000.mcap --frames 200,400,600,800 --out figs/log_000.pdf",
    )(figure)


def figure(
    log_path: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    frames: str = typer.Option(..., "--frames", metavar="F1,F2,...", help="Camera frame numbers."),
    out: Path = typer.Option(..., "--out", metavar="FIG.png|pdf|svg", help="Output figure."),
    catalog: CatalogOpt = None,
    predictions: PredictionsOpt = None,
    samples: SamplesOpt = None,
    cols: int = typer.Option(0, "--cols", help="Panels per row (0: automatic)."),
    no_inset: bool = typer.Option(False, "--no-inset", help="Leave out the bird's-eye inset."),
    augmentation: bool = typer.Option(False, "--augmentation", help="The augmentation comparison instead: original, "
                                      "perturbed view, relit view, with trajectories (see mimic expand)."),
    alpha: float = typer.Option(0.5, "--alpha", help="With --augmentation: lateral shift, metres."),
    style: str = typer.Option("dusk", "--style", help="With --augmentation: relighting style."),
) -> None:
    from mimic_core.parsing import parse_list
    from mimic_viz.figures.panels import frame_figure

    ks = list(parse_list(frames, int, what="--frames"))
    if augmentation:
        from mimic_viz.figures.augmentation import augmentation_figure

        print(f"wrote {augmentation_figure(log_path, ks, out, alpha=alpha, style=style)}")
        return
    modes = _modes(log_path, ks, predictions, samples) if predictions or samples else None
    path = frame_figure(log_path, ks, out, catalog=catalog, cols=cols or None, inset=not no_inset, modes=modes)
    print(f"wrote {path}")


def _modes(log_path: Path, frames: list[int], predictions, samples) -> dict:
    """{frame: Modes} of the frames that are samples of this log in SAMPLES; a warning for the others."""
    from mimic_viz.figures.panels import Modes
    from mimic_viz.predictions import PolicyData, PolicyInputs

    policy = PolicyData(PolicyInputs(predictions or (), samples or ()))
    out = {}
    for k in frames:
        row = policy.sample_at_frame(log_path.name, k)
        if row is None:
            warn(f"{log_path}: frame {k} is no sample in {', '.join(map(str, policy.inputs.samples))}; "
                 f"its panel shows no modes")
            continue
        out[k] = Modes(*policy.final_modes_of(row))
    return out
