"""`mimic view`: logs in the Rerun viewer (or an .rrd file), one recording per log."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from mimic_core.errors import ConfigError
from mimic_core.lerobot.format import is_lerobot_folder
from mimic_core.parsing import parse_list
from mimic_viz.commands._common import camera_option, print_json
from mimic_viz.rerun.options import (
    AnchorsOpt,
    BindOpt,
    CatalogOpt,
    EndOpt,
    LayersOpt,
    PerSampleOpt,
    PredictionsOpt,
    SamplesOpt,
    SaveOpt,
    ServeWebOpt,
    SpawnOpt,
    StartOpt,
    WebPortOpt,
)
from mimic_viz.rerun.registry import LAYERS, layers_help


def register(app: typer.Typer) -> None:
    app.command(
        "view",
        help="Show logs in Rerun: the fisheye image (JPEG passed through), depth and semantics, the robot in 3-D "
        "with its camera frustum, odometry and GPS paths, the ground-truth future (also projected into the "
        "image), the point cloud, speed / yaw rate / GPS-odometry series, and curation labels beside the "
        "simulator's truth. A folder gives one recording per log (the viewer's recording picker switches). "
        "With a policy's --predictions and --samples: its modes in 3-D and in the image, each head's modes, "
        "the errors per sample over time; with --anchors, its anchor sets. A LeRobot dataset folder "
        "(meta/info.json, e.g. from mimic export-lerobot) gives one recording per episode (or --episode N): "
        "its camera frames, the state as series and, for the toolkit's exports, the pose and each frame's future "
        "in 3-D.\n\n"
        f"{layers_help()}\n\n"
        "Example: mimic view recordings/sample/log_000.mcap --catalog recordings/catalog.parquet "
        "--save recordings/log_000.rrd --start 10 --end 40",
    )(view)


def view(
    logs: list[Path] = typer.Argument(
        ..., metavar="LOG_OR_DIR...", help="MCAP logs or folders of them (searched recursively)."
    ),
    save: SaveOpt = None,
    spawn: SpawnOpt = False,
    serve_web: ServeWebOpt = False,
    start: StartOpt = None,
    end: EndOpt = None,
    layers: LayersOpt = None,
    catalog: CatalogOpt = None,
    predictions: PredictionsOpt = None,
    samples: SamplesOpt = None,
    per_sample: PerSampleOpt = None,
    anchors: AnchorsOpt = None,
    web_port: WebPortOpt = 9090,
    bind: BindOpt = "127.0.0.1",
    cloud_every: int = typer.Option(10, "--cloud-every", help="A point cloud every N camera frames."),
    aux_every: int | None = typer.Option(
        None, "--aux-every", help="Depth and semantic images every N frames (default: about 5 Hz)."
    ),
    depth_stride: int = typer.Option(2, "--depth-stride", help="Depth keeps every Nth pixel each way (1: all)."),
    video: str | None = typer.Option(
        None,
        "--video",
        metavar="h264|jpeg",
        help="The camera as H.264 (a Rerun VideoStream, a tenth of the JPEGs' size; default where PyAV is "
        "installed) or the log's JPEGs passed through.",
    ),
    episode: list[int] | None = typer.Option(
        None, "--episode", metavar="N", help="A LeRobot dataset's episode to show (repeatable; default: all)."
    ),
    camera: str = camera_option(),
    as_json: bool = typer.Option(False, "--json", help="Print what each recording holds as JSON."),
) -> None:

    from mimic_viz.predictions import PolicyInputs
    from mimic_viz.rerun.layers import LayerOptions
    from mimic_viz.rerun.recording import Output, view_logs
    from mimic_viz.rerun.video import resolve_video  # numpy

    video = resolve_video(video)  # a bad name or a missing PyAV: one line before anything is read
    policy = PolicyInputs(predictions or (), samples or (), per_sample, anchors)
    out = Output(save=save, spawn=spawn, serve_web=serve_web, web_port=web_port, bind=bind)
    # a skipped layer is worth a line when it was named, or its policy input was given
    named = set(parse_list(layers, what="--layers")) & set(LAYERS)
    named |= {n for n, layer in LAYERS.items() if policy.given & set(layer.default_with)}

    def report(res) -> None:
        if as_json:
            return
        where = f" -> {res.path}" if res.path else ""
        rows = ", ".join(f"{k} {v}" for k, v in res.rows.items())
        print(f"{res.log}: {rows} ({res.seconds:.1f} s){where}", file=sys.stderr)
        for k, why in res.skipped.items():
            if k in named or why == "nothing in range":
                print(f"  skipped {k}: {why}", file=sys.stderr)

    if any(is_lerobot_folder(p) for p in logs):  # a LeRobot dataset: its episodes play the part of logs
        from mimic_viz.commands._lerobot import dataset_alone
        from mimic_viz.rerun.lerobot import view_dataset

        results = view_dataset(dataset_alone(logs), out, episode or None, progress=report)
    else:
        if episode:
            raise ConfigError("--episode picks an episode of a LeRobot dataset folder; the paths given are logs")
        results = view_logs(
            logs,
            out,
            layers=layers,
            start_s=start,
            end_s=end,
            catalog=catalog,
            opts=LayerOptions(cloud_every=cloud_every, aux_every=aux_every, depth_stride=depth_stride, video=video),
            progress=report,
            policy=policy,
            camera=camera,
        )
    if as_json:
        print_json(
            [
                {"log": r.log, "path": r.path, "rows": r.rows, "skipped": r.skipped, "seconds": r.seconds}
                for r in results
            ]
        )
    elif save and not serve_web:
        paths = " ".join(str(r.path) for r in results)
        print(f"open with: rerun {paths}")
