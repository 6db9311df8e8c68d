"""`mimic simulate`: synthetic sidewalk teleoperation logs."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.parsing import parse_size
from mimic_viz.commands._common import print_json, progress_display


def register(app: typer.Typer) -> None:
    app.command(
        "simulate",
        help="Write synthetic sidewalk-robot logs (fisheye JPEG 20 Hz, calibration, depth, semantics, odometry, "
        "GPS, /sim/truth) as OUT_DIR/log_000.mcap ...; deterministic for a seed; logs already complete are "
        "skipped. --cameras front,left,right,rear adds side and rear fisheyes. --camera-hz 5 renders the camera "
        "only at the policy's 5 Hz (4x less rendering; the state "
        "stays 20 Hz); --workers renders several logs at once.\n\n"
        "Example: mimic simulate recordings/sample --logs 2 --seconds 60 --seed 0",
    )(simulate)


def simulate(
    out_dir: Path = typer.Argument(..., metavar="OUT_DIR", help="Folder for the logs (created if missing)."),
    logs: int = typer.Option(1, "--logs", min=1, help="Number of logs."),
    seconds: float = typer.Option(60.0, "--seconds", help="Length of each log in seconds."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the whole batch."),
    encoding: str = typer.Option("protobuf", "--encoding", help="protobuf (Foxglove) or ros2."),
    size: str = typer.Option("480x270", "--size", help="Image size WIDTHxHEIGHT (the Coco fisheye, scaled)."),
    lighting: str = typer.Option("day", "--lighting", help="day, dusk, night or mixed."),
    no_depth: bool = typer.Option(False, "--no-depth", help="Do not write depth and semantic images."),
    camera_hz: int = typer.Option(20, "--camera-hz", help="Camera rate, a divisor of 20 (5: the policy's rate)."),
    workers: int = typer.Option(1, "--workers", min=1, help="Logs rendered at once (processes)."),
    cameras: str = typer.Option(
        "front",
        "--cameras",
        help="Cameras to write, e.g. front,left,right,rear: each its own image and calibration topic and mount "
        "(left/right turned +-90 degrees, rear 180); depth and semantics are the front's only.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object (the logs written) at the end."),
) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    from mimic_core.sim.simulate import parse_cameras, simulate_logs

    names = parse_cameras(cameras)

    with progress_display(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=as_json
    ) as bar:
        tasks: dict[int, int] = {}

        def progress(i: int, done: int, total: int) -> None:
            if i not in tasks:
                tasks[i] = bar.add_task(f"log_{i:03d}", total=total)
            bar.update(tasks[i], completed=done)

        results = simulate_logs(
            out_dir,
            logs,
            seconds,
            seed=seed,
            encoding=encoding,
            size=parse_size(size, what="--size"),
            lighting=lighting,
            depth=not no_depth,
            progress=progress,
            camera_hz=camera_hz,
            workers=workers,
            cameras=names,
        )
    if as_json:
        print_json({"logs": [{"path": str(r.path), "frames": r.frames, "skipped": r.skipped} for r in results]})
    else:
        for r in results:
            print(f"{r.path}: {'already complete, skipped' if r.skipped else f'{r.frames} frames written'}")
