"""The command-line options every Rerun entry point shares (typer ``Annotated`` aliases).

A later command that shows something in Rerun (expansion, anchors, predictions)
takes the same ``--save / --spawn / --serve-web / --start / --end / --layers``
(and the policy's ``--predictions / --samples / --per-sample / --anchors``)
by annotating its parameters with these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

SaveOpt = Annotated[
    Path | None,
    typer.Option(
        "--save", metavar="OUT.rrd", help="Write the recording to this .rrd file (a folder for several logs)."
    ),
]
SpawnOpt = Annotated[bool, typer.Option("--spawn", help="Open the native Rerun viewer and stream to it.")]
ServeWebOpt = Annotated[
    bool,
    typer.Option("--serve-web", help="Serve a web viewer (binds --bind, 127.0.0.1 by default); blocks until Ctrl-C."),
]
StartOpt = Annotated[float | None, typer.Option("--start", metavar="S", help="Seconds from the log's start.")]
EndOpt = Annotated[float | None, typer.Option("--end", metavar="E", help="Seconds from the log's start.")]
LayersOpt = Annotated[
    str | None,
    typer.Option("--layers", metavar="L1,L2", help="Comma-separated layers, or 'all' (default: every default layer)."),
]
CatalogOpt = Annotated[
    Path | None,
    typer.Option("--catalog", metavar="CATALOG.parquet", help="Curation catalog (labels, kept/dropped, goals)."),
]
PredictionsOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--predictions",
        metavar="PREDICTIONS.parquet",
        help="A policy's predictions (repeatable; needs --samples): the modes, heads and errors layers.",
    ),
]
SamplesOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--samples", metavar="SAMPLES.parquet", help="The samples the predictions were made for (repeatable)."
    ),
]
PerSampleOpt = Annotated[
    Path | None,
    typer.Option(
        "--per-sample",
        metavar="ERRORS.parquet",
        help="Per-sample errors (mimic eval --per-sample) for the errors "
        "layer; without it the errors are computed from --predictions.",
    ),
]
AnchorsOpt = Annotated[
    Path | None,
    typer.Option(
        "--anchors", metavar="PATH", help="The policy's anchors.safetensors, or a run or checkpoint folder holding it."
    ),
]
WebPortOpt = Annotated[int, typer.Option("--web-port", help="Port of the web viewer (--serve-web).")]
BindOpt = Annotated[str, typer.Option("--bind", help="Address the web viewer binds (--serve-web).")]
