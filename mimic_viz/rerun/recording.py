"""Recordings of logs: pick layers, log them, send them where the user asked.

``record_log`` logs one log into a Rerun ``RecordingStream``; ``view_logs`` is
the whole of ``mimic view``: one recording per log (all with the application id
``mimic``, so a viewer lists them in its recording picker), written to .rrd
files, sent to a spawned native viewer, or served to a browser bound to
127.0.0.1. Every entry point takes the same :class:`Output`.
"""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from mimic_core.errors import ConfigError, MimicError
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_core.io.discover import FoundLog, find_logs_keyed, key_slug
from mimic_core.parsing import parse_list
from mimic_viz.excerpt import LogExcerpt, load_catalog
from mimic_viz.predictions import PolicyData, PolicyInputs
from mimic_viz.rerun import entities
from mimic_viz.rerun.registry import LAYERS, available_layers, default_layers

APPLICATION_ID = "mimic"


@dataclass(frozen=True)
class Output:
    """Where recordings go: ``save`` (.rrd file, or a folder for several logs), ``spawn`` a native viewer,
    ``serve_web`` a web viewer on ``bind:web_port`` (127.0.0.1 unless asked otherwise)."""

    save: Path | None = None
    spawn: bool = False
    serve_web: bool = False
    web_port: int = 9090
    bind: str = "127.0.0.1"

    def __post_init__(self) -> None:
        if not (self.save or self.spawn or self.serve_web):
            raise ConfigError("say where the recording goes: --save OUT.rrd, --spawn or --serve-web")
        if self.spawn and self.serve_web:
            raise ConfigError("choose one viewer: --spawn or --serve-web, not both")


@dataclass
class RecordResult:
    """What one recording holds: rows per layer, the layers skipped (and why), where it went."""

    log: str
    rows: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    path: Path | None = None
    seconds: float = 0.0


@contextlib.contextmanager
def recording_stream(recording_id: str, target: Path | None, blueprint, spawn: bool = False):
    """A recording of its own (not the thread's default) that goes to ``target`` (an .rrd written atomically:
    it appears whole or not at all; with ``spawn`` a viewer then opens it) or, without one, to a spawned
    viewer (``spawn``) or nowhere yet (a web viewer connects later); flushed when the block ends well,
    disconnected in any case."""
    import rerun as rr

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, make_default=False, make_thread_default=False)
    with atomic_write(target) if target else nullcontext() as tmp:
        if tmp is not None:
            rec.save(tmp, default_blueprint=blueprint)
        elif spawn:
            rec.spawn(default_blueprint=blueprint)
        try:
            yield rec
            rec.flush()
        finally:
            rec.disconnect()
    if spawn and target:  # saved and shown
        subprocess.Popen([_rerun_executable(), str(target)], start_new_session=True)


def parse_layers(spec, given=frozenset()) -> tuple[str, ...]:
    """``"image,pose"`` / ``["image", "pose"]`` / ``"all"`` / None (the defaults) -> layer names, checked.

    ``given``: the policy's inputs given (``{"predictions", "per_sample", "anchors"}``), which add the
    layers that are on by default with them.
    """
    items = list(parse_list(spec, what="--layers"))
    if not items or items == ["default"]:
        return default_layers(given)
    if items == ["all"]:
        return tuple(LAYERS)
    bad = [s for s in items if s not in LAYERS]
    if bad:
        raise ConfigError(f"unknown layer(s) {bad}; layers are: {', '.join(LAYERS)} (or 'all')")
    return tuple(dict.fromkeys(items))


def record_log(rec, excerpt: LogExcerpt, layers, opts=None, *, name: str | None = None) -> RecordResult:
    """Log ``layers`` of ``excerpt`` into the recording ``rec``; returns rows per layer.

    name: the recording's name (default the log's file name; ``mimic view`` gives the log's key)."""
    import rerun as rr

    from mimic_viz.rerun.layers import LayerOptions
    from mimic_viz.rerun.timeline import use_log_clock

    opts = opts or LayerOptions()
    use_log_clock(rec)
    t0 = time.perf_counter()
    res = RecordResult(name or excerpt.name)
    use, res.skipped = available_layers(excerpt, layers)
    rec.send_recording_name(res.log)
    rec.send_recording_start_time_nanos(int(excerpt.log_start_ns))
    rec.send_property(
        "log", rr.AnyValues(path=str(excerpt.log.path), duration_s=float(excerpt.log.duration_s), layers=",".join(use))
    )
    log_layers(rec, excerpt, use, opts, res.rows, res.skipped)
    res.seconds = time.perf_counter() - t0
    return res


def log_layers(rec, excerpt: LogExcerpt, use, opts, rows: dict[str, int], skipped: dict[str, str]) -> None:
    """Log the layers ``use`` of ``excerpt`` into ``rec``: the rows of each into ``rows``, a layer that had
    nothing in range into ``skipped`` (what ``mimic view`` and the hits recording both report)."""
    for name in use:
        n = LAYERS[name].log_function()(rec, excerpt, opts)
        if n:
            rows[name] = n
        else:
            skipped[name] = "nothing in range"


def _rerun_executable() -> str:
    exe = Path(sys.executable).with_name("rerun")
    if exe.exists():
        return str(exe)
    found = shutil.which("rerun")
    if not found:
        raise MimicError("the `rerun` viewer executable is not installed (pip install rerun-sdk)")
    return found


def _save_targets(logs: list[FoundLog], save: Path | None) -> list[Path]:
    """Where each log's recording is saved: ``save`` itself for one log and an ``.rrd`` path, else the log's
    key under the folder ``save`` (``robot1/d/log_000.mcap`` -> ``save/robot1/d/log_000.rrd``)."""
    if save is None:
        return []
    save = Path(save)
    if len(logs) == 1 and save.suffix == ".rrd":
        return [save]
    if save.suffix == ".rrd":
        raise ConfigError(f"{save}: several logs give several recordings; --save a folder instead")
    return [save / PurePosixPath(f.key).with_suffix(".rrd") for f in logs]


def policy_data(policy):
    """A :class:`~mimic_viz.predictions.PolicyData` from PolicyInputs, PolicyData or None (None: nothing given)."""
    if policy is None or isinstance(policy, PolicyData):
        return policy
    if not isinstance(policy, PolicyInputs):
        raise ConfigError(f"policy must be PolicyInputs or PolicyData, got {type(policy).__name__}")
    return PolicyData(policy) if policy else None


def view_logs(
    paths,
    output: Output,
    *,
    layers=None,
    start_s: float | None = None,
    end_s: float | None = None,
    catalog=None,
    opts=None,
    progress=None,
    policy=None,
    marks: Sequence[tuple[int, str]] = (),
    camera: str | None = None,
) -> list[RecordResult]:
    """``mimic view`` as a function: one recording per log, sent to ``output``.

    ``camera``: the camera shown as the log's camera (image, frustum, projections); the log's other cameras
    are the cameras layer (default: the front one is the log's camera).

    ``policy``: the policy's files (:class:`~mimic_viz.predictions.PolicyInputs`, or a
    :class:`~mimic_viz.predictions.PolicyData` already read) for the policy layers.
    ``marks``: ``(t_ns, text)`` moments to mark in every recording, as warnings on
    :data:`~.entities.MARKS` at the frame shown then (Rerun cannot be told where to put
    its time cursor, so a mark is how a reader finds the moment).
    """

    from mimic_viz.rerun.blueprint import make_blueprint

    found = find_logs_keyed(paths)  # two logs of one key are refused: they would share a recording
    logs = [f.path for f in found]
    policy = policy_data(policy)
    layers = parse_layers(layers, policy.inputs.given if policy is not None else frozenset())
    if catalog is not None:
        catalog = load_catalog(catalog)
    if policy is not None:
        policy.load(layers)
    targets = _save_targets(found, output.save)
    tmpdir = None
    if output.serve_web and not targets:
        tmpdir = Path(tempfile.mkdtemp(prefix="mimic_view_"))
        targets = [tmpdir / f"{key_slug(f.key)}.rrd" for f in found]
    results = []
    for i, path in enumerate(logs):
        with open_log(path, camera=camera) as log:
            excerpt = LogExcerpt(log, start_s, end_s, catalog=catalog, policy=policy)
            use, _ = available_layers(excerpt, layers)
            bp = make_blueprint(use, cameras=log.other_cameras)
            with recording_stream(key_slug(found[i].key), targets[i] if targets else None, bp, output.spawn) as rec:
                res = record_log(rec, excerpt, layers, opts, name=found[i].key)
                log_marks(rec, excerpt, marks)
            if targets:
                res.path = targets[i]
            results.append(res)
        if progress:
            progress(res)
    if output.serve_web:
        serve_web(targets, bind=output.bind, web_port=output.web_port)
    return results


def log_marks(rec, excerpt, marks: Sequence[tuple[int, str]]) -> None:
    """Each ``(t_ns, text)`` as a warning on :data:`~.entities.MARKS` at ``t_ns`` (and the frame shown then)."""
    import rerun as rr

    from mimic_viz.rerun.timeline import set_time

    for t_ns, text in marks:
        set_time(rec, excerpt, int(t_ns))
        rec.log(entities.MARKS, rr.TextLog(text, level=rr.TextLogLevel.WARN))


def serve_web(rrd_paths, *, bind: str = "127.0.0.1", web_port: int = 9090) -> None:
    """Serve .rrd recordings to a browser (blocks until interrupted); binds ``bind`` only."""
    cmd = [
        _rerun_executable(),
        "--web-viewer",
        "--bind",
        bind,
        "--web-viewer-port",
        str(web_port),
        *[str(p) for p in rrd_paths],
    ]
    print(f"serving {len(rrd_paths)} recording(s) at http://{bind}:{web_port} (Ctrl-C to stop)", file=sys.stderr)
    with contextlib.suppress(KeyboardInterrupt):  # pragma: no cover - interactive
        subprocess.run(cmd, check=False)
