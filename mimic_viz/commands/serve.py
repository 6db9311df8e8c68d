"""`mimic serve`: the viser web UI over a folder of logs (blocks until Ctrl-C)."""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import typer

from mimic_core.errors import NO_SUCH_FILE, ConfigError, LogError
from mimic_viz.commands._common import camera_option, warn
from mimic_viz.rerun.options import AnchorsOpt, CatalogOpt, PerSampleOpt, PredictionsOpt, SamplesOpt


def register(app: typer.Typer) -> None:
    app.command(
        "serve",
        help="Serve the web UI (viser) over the .mcap logs under a folder (a log file serves its folder, opened "
        "on that log): pick a log, scrub its frames (slider, play / pause, speed, one frame back / forward) with "
        "the time, behaviour and abnormal flags shown; a 3-D scene with the frame's coloured point cloud, the "
        "robot and its camera frustum carrying the image (a log with several cameras: a frustum and an image "
        "of each; --camera picks the one the panel and the projections use), the driven path, the goal, the "
        "ground-truth future, "
        "the policy's final modes (best in green) and each horizon's anchors, every layer toggleable. With "
        "--per-sample (or --predictions): a failure browser (sort by any error, filter by behaviour, subset, "
        "split; a click jumps to the frame). Given a fleet index (mimic index) and --query: a hit browser of the "
        "query's events (mimic query --events; a click opens the hit's log at its peak frame), over the folder "
        "its logs were indexed under (or --logs DIR). The 'What if' panel shifts the current window sideways, "
        "re-synthesises its views and shows the recovery label; with --checkpoint the policy runs on the "
        "shifted history and its modes are drawn. Each browser tab has a session of its own (log, frame, "
        "layers, what-if). Nothing outside the folder can be opened. Binds 127.0.0.1 "
        "unless --host says otherwise; Ctrl-C stops it and frees the port.\n\n"
        "Example: mimic serve recordings/sample --catalog recordings/catalog.parquet --port 8080",
    )(serve)


def serve(
    log_or_dir: Path = typer.Argument(
        ..., metavar="LOG_OR_DIR|FLEET_DIR", help="A folder of .mcap logs, one log, or a fleet index (with --query)."
    ),
    catalog: CatalogOpt = None,
    predictions: PredictionsOpt = None,
    samples: SamplesOpt = None,
    per_sample: PerSampleOpt = None,
    anchors: AnchorsOpt = None,
    checkpoint: Path | None = typer.Option(
        None,
        "--checkpoint",
        metavar="RUN_DIR",
        help="A trained policy (run or checkpoint folder): the 'What if' "
        "panel runs it on the shifted history; its anchors are shown unless --anchors names others.",
    ),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to bind (a warning when it is not loopback)."),
    port: int = typer.Option(8080, "--port", min=0, max=65535, help="Port to bind (the next free one if taken)."),
    query: str | None = typer.Option(
        None, "--query", metavar="QUERY", help="With a fleet index: the hits to browse (mimic query's forms)."
    ),
    logs: list[Path] = typer.Option(
        None, "--logs", metavar="DIR", help="With a fleet index: where its logs are now, if moved (repeatable)."
    ),
    depth: str = typer.Option(
        "auto",
        "--depth",
        metavar="PROVIDER",
        help="Depth for the point cloud and the "
        "'What if' views: auto (the log's depth, else flat ground), log, ground, mono:PATH.",
    ),
    camera: str = camera_option(),
) -> None:

    from mimic_viz.predictions import PolicyInputs
    from mimic_viz.web.app import ServeOptions, WebApp, is_loopback

    if not is_loopback(host):
        warn(
            f"--host {host} is not a loopback address: anyone who can reach this machine on port {port} can "
            f"browse the served logs"
        )
    policy = PolicyInputs(predictions or (), samples or (), per_sample, anchors)
    hits = None
    if (log_or_dir / "index.json").is_file():
        from mimic_viz.web.hits import FleetHits

        hits = FleetHits(log_or_dir, query or "true", list(logs) if logs else None)
        log_or_dir = hits.folder
    elif query is not None:
        if not log_or_dir.exists():
            raise LogError(log_or_dir, NO_SUCH_FILE)
        raise ConfigError(f"{log_or_dir}: --query needs a fleet index folder (mimic index --out), not a folder of logs")
    options = ServeOptions(
        catalog=catalog,
        policy=policy,
        checkpoint=checkpoint,
        host=host,
        port=port,
        depth=depth,
        hits=hits,
        camera=camera,
    )
    web = WebApp(log_or_dir, options)
    try:
        if port and web.port != port:
            warn(f"port {port} is taken: serving on {web.port}")
        if hits is not None:
            print(f"{hits.events.height} hit(s) of {hits.query!r} in the 'Hits' panel", file=sys.stderr, flush=True)
        print(
            f"serving {web.root.folder} ({len(web.root.logs)} log(s)) at {web.url} - Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        _wait_for_interrupt()
    finally:
        web.stop()
    print(f"stopped; port {web.port} is free", file=sys.stderr, flush=True)


def _wait_for_interrupt() -> None:
    """Sleep until Ctrl-C (SIGINT) or, in the main thread, SIGTERM."""

    def on_term(signum, frame):
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_term) if main else None
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
