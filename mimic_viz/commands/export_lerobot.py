"""`mimic export-lerobot`: a catalog's samples (and corrective samples) as a LeRobotDataset v3.0 folder."""

from __future__ import annotations

from pathlib import Path

import typer

from mimic_core.errors import ConfigError
from mimic_viz.commands._common import parse_roles, per_log_progress, print_json, stdout_console


def register(app: typer.Typer) -> None:
    app.command(
        "export-lerobot",
        help="The catalog's samples as a LeRobotDataset (format v3.0, as LeRobot 0.4 reads it): one episode "
        "per log, at --fps frames a second over its catalog rows, with the camera as an H.264 video "
        "(observation.images.<camera>; --cameras adds the log's other cameras, one video feature each), "
        "observation.state (v, w, x, y, yaw), observation.goal (d, cos, sin), "
        "the future trajectory as the action (waypoints x, y, yaw every 0.2 s in the ego frame, flattened), "
        "the behaviour, split, keep and weight per frame, and a task text per behaviour. With --expansions, "
        "each corrective sample is an episode of its own (is_corrective). Open it with LeRobot's "
        "LeRobotDataset(repo_id, root=DIR), or with mimic info / mimic view (see docs/lerobot.md).\n\n"
        "Example: mimic export-lerobot recordings/catalog.parquet --out recordings/lerobot --fps 5",
    )(export_lerobot)


def _size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit():
        raise ConfigError(f"--size {text}: give WIDTHxHEIGHT, e.g. 480x270")
    return int(w), int(h)


def export_lerobot(
    catalog: Path = typer.Argument(..., metavar="CATALOG", help="A curation catalog (mimic curate)."),
    out: Path = typer.Option(..., "--out", metavar="DIR", help="The dataset folder to write (new or empty)."),
    expansions: Path | None = typer.Option(
        None, "--expansions", metavar="DIR", help="A mimic expand folder: its corrective samples as episodes."
    ),
    fps: int = typer.Option(5, "--fps", help="Frames per second (5: the catalog's and the policy's rate)."),
    camera: str | None = typer.Option(
        None,
        "--camera",
        metavar="NAME",
        help="The log's camera that is the first video feature, observation.images.NAME (default: the catalog's "
        "camera, else the log's default one).",
    ),
    cameras: str | None = typer.Option(
        None,
        "--cameras",
        metavar="all|NAME,NAME",
        help="Other cameras, each a video feature of its own (all: every camera of the log; default: none).",
    ),
    size: str | None = typer.Option(
        None, "--size", metavar="WxH", help="Frame size, even numbers (default: the first log's camera)."
    ),
    future: int = typer.Option(40, "--future", help="Waypoints in the action, 0.2 s apart (40: 8 s)."),
    logs: list[Path] | None = typer.Option(
        None, "--logs", help="Where the catalog's logs are (default: where they were curated from, then its folder)."
    ),
    role: list[str] = typer.Option([], "--role", help="Override a topic role, e.g. --role camera=/cam/image."),
    json_out: bool = typer.Option(False, "--json", help="Print what was written as one JSON object."),
) -> None:
    from mimic_core.lerobot.export import export_lerobot as export
    from mimic_core.lerobot.export import tolerance_ns

    with per_log_progress("exporting", disable=json_out) as bar:
        task = bar.add_task("", total=None)

        def progress(done: int, total: int, name: str) -> None:
            bar.update(task, completed=done, total=total, description=name)

        res = export(
            catalog,
            out,
            expansions=expansions,
            fps=fps,
            camera=camera,
            cameras=cameras,
            size=_size(size),
            future=future,
            logs=logs,
            roles=parse_roles(role),
            progress=progress,
        )
    if json_out:
        print_json(
            {
                "dataset": str(res.path),
                "fps": res.fps,
                "video_key": res.video_key,
                "video_keys": res.video_keys,
                "far_frames": res.far_frames,
                "width": res.width,
                "height": res.height,
                "episodes": res.episodes,
                "corrective_episodes": res.corrective_episodes,
                "frames": res.frames,
                "tasks": res.tasks,
                "splits": res.splits,
                "bytes": res.bytes,
                "seconds": round(res.seconds, 3),
            }
        )
        return
    corr = f" ({res.corrective_episodes} corrective)" if res.corrective_episodes else ""
    more = ", ".join(k.removeprefix("observation.images.") for k in res.video_keys[1:])
    more = f" (and {more})" if more else ""
    con = stdout_console()
    con.print(
        f"wrote {res.path}: {res.episodes} episodes{corr}, {res.frames} frames at {res.fps} fps, "
        f"{res.video_key} {res.width}x{res.height}{more}, {res.bytes / 1e6:.1f} MB in {res.seconds:.1f} s",
        highlight=False,
    )
    for name, n in res.far_frames.items():
        if n:
            con.print(
                f"  camera {name}: {n} frames had no frame of it within {tolerance_ns(res.fps) / 1e6:g} ms "
                f"(its nearest repeated; camera_dt_ms.{name} says how far)",
                highlight=False,
            )
