"""`mimic export-foxglove`: a companion MCAP that Foxglove and Lichtblick open beside the log."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.errors import ConfigError
from mimic_viz import style
from mimic_viz.commands._common import camera_option, parse_roles, print_json
from mimic_viz.rerun.options import CatalogOpt


def register(app: typer.Typer) -> None:
    app.command(
        "export-foxglove",
        help="A companion MCAP for Foxglove or Lichtblick, in Foxglove's protobuf schemas and on the log's clock: "
        "the robot's pose and the camera mount as frame transforms (/mimic/tf), the ground-truth future and the "
        "catalog's goal as 3-D lines in the ego frame (/mimic/future, /mimic/goal), the future projected into the "
        "camera image (/mimic/image/future, pairs with the camera topic's frames), the curation labels and "
        "abnormal flags (/mimic/curation as JSON, /mimic/events as log lines) and, with --predictions, the "
        "policy's final modes coloured by score, the best green (/mimic/modes, /mimic/image/modes). A log with "
        "several cameras: each other camera's annotations on /mimic/image/future/NAME (and .../modes/NAME), its "
        "mount in /mimic/tf; --camera picks the one on the plain topics. Open the log "
        "and the companion together (see docs/foxglove.md).\n\n"
        "Example: mimic export-foxglove recordings/sample/log_000.mcap --catalog recordings/sample/catalog.parquet "
        "--out recordings/sample/log_000.companion.mcap",
    )(export_foxglove)


def export_foxglove(
    log_path: Path = typer.Argument(..., metavar="LOG", help="An MCAP log file."),
    out: Path = typer.Option(..., "--out", metavar="COMPANION.mcap", help="The companion MCAP to write."),
    catalog: CatalogOpt = None,
    predictions: list[Path] | None = typer.Option(
        None,
        "--predictions",
        metavar="PREDICTIONS.parquet",
        help="A policy's predictions (repeatable): its final modes.",
    ),
    samples: list[Path] | None = typer.Option(
        None,
        "--samples",
        metavar="SAMPLES.parquet",
        help="The samples the predictions were made for (repeatable; "
        "default: the SAMPLES.parquet beside each PREDICTIONS file).",
    ),
    role: list[str] = typer.Option([], "--role", help="Override a topic role, e.g. --role camera=/cam/image."),
    camera: str = camera_option(),
    json_out: bool = typer.Option(False, "--json", help="Print what was written as one JSON object."),
) -> None:
    from mimic_core.foxglove import export_companion

    if samples and not predictions:
        raise ConfigError(
            f"{samples[0]}: --samples is read with --predictions; give the PREDICTIONS.parquet "
            f"made for these samples too"
        )
    res = export_companion(
        log_path,
        out,
        catalog=catalog,
        predictions=predictions or (),
        samples=samples or (),
        palette=palette(),
        roles=parse_roles(role),
        camera=camera,
    )
    if json_out:
        print_json(
            {
                "companion": str(res.path),
                "log": str(res.log),
                "start_ns": res.start_ns,
                "end_ns": res.end_ns,
                "frames": res.frames,
                "catalog_rows": res.catalog_rows,
                "samples": res.samples,
                "frame_ids": res.frame_ids,
                "messages": res.counts,
            }
        )
        return
    topics = ", ".join(f"{t} {n}" for t, n in res.counts.items())
    print(f"wrote {res.path}: {res.frames} frames of {res.log.name}; {topics}")


def palette():
    """The companion's colours and widths, from the viewers' palette (:mod:`mimic_viz.style`)."""
    from mimic_core.foxglove import CompanionPalette

    def rgba(c, alpha: float = 1.0):
        return (c.red, c.green, c.blue, alpha)

    return CompanionPalette(
        truth=rgba(style.TRUTH),
        goal=rgba(style.GOAL),
        best_mode=rgba(style.BEST_MODE),
        mode_low=rgba(style.MODE_RAMP_LOW),
        mode_high=rgba(style.MODE_RAMP_HIGH),
        text=rgba(style.WHITE),
        text_background=rgba(style.BLACK, 0.6),
    )
