"""`mimic figure`: publication panels of chosen camera frames."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.rerun.options import CatalogOpt


def register(app: typer.Typer) -> None:
    app.command(
        "figure",
        help="Publication-quality panels of camera frames: the fisheye image with the ground-truth future "
        "projected through the calibrated camera (dots at 1, 2, 4, 8 s), the catalog's goal, a bird's-eye "
        "inset and a caption (log, time, behaviour); several frames make a grid.\n\n"
        "Example: mimic figure recordings/sample/log_000.mcap --frames 200,400,600,800 --out figs/log_000.pdf",
    )(figure)


def figure(
    log_path: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    frames: str = typer.Option(..., "--frames", metavar="F1,F2,...", help="Camera frame numbers."),
    out: Path = typer.Option(..., "--out", metavar="FIG.png|pdf|svg", help="Output figure."),
    catalog: CatalogOpt = None,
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
    path = frame_figure(log_path, ks, out, catalog=catalog, cols=cols or None, inset=not no_inset)
    print(f"wrote {path}")
