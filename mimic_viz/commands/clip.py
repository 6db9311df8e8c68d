"""`mimic clip`: the camera stream with overlays, as MP4."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_viz.commands._common import progress_display
from mimic_viz.rerun.options import CatalogOpt, EndOpt, StartOpt


def register(app: typer.Typer) -> None:
    app.command(
        "clip",
        help="An MP4 of the camera stream with the figure overlays (ground-truth future, goal) and a small "
        "bird's-eye inset, from --start to --end seconds.\n\n"
        "Example: mimic clip recordings/sample/log_000.mcap --start 10 --end 25 --out clips/log_000.mp4",
    )(clip)


def clip(
    log_path: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    out: Path = typer.Option(..., "--out", metavar="CLIP.mp4", help="Output video."),
    start: StartOpt = None,
    end: EndOpt = None,
    catalog: CatalogOpt = None,
    scale: float = typer.Option(2.0, "--scale", help="Upscale the camera image by this factor."),
) -> None:
    from mimic_viz.figures.clip import render_clip

    with progress_display(transient=True) as bar:
        task = bar.add_task("clip", total=None)
        path = render_clip(
            log_path,
            out,
            start_s=start,
            end_s=end,
            catalog=catalog,
            scale=scale,
            progress=lambda i, n: bar.update(task, completed=i, total=n),
        )
    print(f"wrote {path}")
