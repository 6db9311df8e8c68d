"""Shared CLI plumbing: error reporting, warnings on stderr, JSON output."""

from __future__ import annotations

import errno
import json
import os
import sys
import traceback
import warnings
from dataclasses import dataclass

import typer

from mimic_core.errors import NO_SUCH_FILE, LogWarning, MimicError


@dataclass
class _State:
    debug: bool = False


state = _State()


def warn(message: str) -> None:
    """Print a recovered problem as one line on stderr."""
    print(f"warning: {message}", file=sys.stderr)


def progress_display(*columns, **kwargs):
    """A :class:`rich.progress.Progress` (same arguments) for a command's progress on stdout.

    A transient one (cleared when done) is shown only on an interactive terminal: on a pipe, a file or a dumb
    terminal it shows nothing, and rich would still print a blank line on stdout when it stops, a stray line
    in the command's output. A lasting one (``transient=False``) still leaves its last frame there.
    """
    import rich
    from rich.progress import Progress

    console = kwargs.pop("console", None) or rich.get_console()
    if kwargs.get("transient") and not console.is_interactive:
        kwargs["disable"] = True
    return Progress(*columns, console=console, **kwargs)


def per_log_progress(verb: str, *, disable: bool = False):
    """The bar of the commands that work log by log (curate, expand, index): ``verb``, the bar, logs done of
    all, the time, and the log in hand (the task's description); transient, as :func:`progress_display`."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    return progress_display(
        TextColumn(verb),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        transient=True,
        disable=disable,
    )


def fail_if_every_log_failed(failed: list[tuple[str, str]], where, verb: str) -> None:
    """Every log failed (``failed``: (log, one-line reason) of each; the run then wrote nothing): an error,
    exit 1; the one log's own line, or a warning per log and one line naming ``where`` ("none of the 3 logs
    could be VERB")."""
    if len(failed) == 1:
        raise MimicError(failed[0][1])  # one line that names the log
    for name, why in failed:
        warn(f"skipped {name}: {why}")
    raise MimicError(f"{where}: none of the {len(failed)} logs could be {verb} (see the warnings above)")


#: the width a command's tables get when its output is not a terminal (a file, a pipe, a test's capture)
PIPED_WIDTH = 200


def stdout_console(width: int | None = None):
    """A rich Console for a command's stdout: a terminal's own width, or, piped, :data:`PIPED_WIDTH` (at least
    ``width``) with plain text never folded, so that a path or a sentence stays on one line for grep and for
    whoever reads the file."""
    from rich.console import Console

    if sys.stdout.isatty():
        return Console(width=width) if width else Console()
    return Console(width=max(PIPED_WIDTH, width or 0), soft_wrap=True)


def print_json(obj) -> None:
    """Print one JSON object on stdout (numpy scalars and paths allowed)."""
    print(json.dumps(obj, default=_json_default, allow_nan=False))


def _json_default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


class _WarningPrinter:
    """``warnings.showwarning`` during one command: a warning is one line on stderr, each text once.

    A log's recovered issues (:class:`LogWarning`, each naming its file) are issued by whatever
    reads the log, in this process or in a worker (:func:`mimic_core.parallel.map_logs` brings
    them back); a log read twice in one command would repeat them, so a text already printed is
    not printed again.
    """

    def __init__(self):
        self.seen: set[str] = set()

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        text = str(message) if issubclass(category, LogWarning) else f"{category.__name__}: {message}"
        if text not in self.seen:
            self.seen.add(text)
            warn(text)


def run_app(app: typer.Typer, argv: list[str]) -> int:
    """Run the typer app; turn failures into one line on stderr and an exit code.

    Usage errors keep click's own message (exit 2); toolkit errors and OS errors
    print ``error: <one line>`` (exit 1); anything else is a bug, still one line
    (exit 2) unless ``--debug``.
    """
    debug = "--debug" in argv
    try:
        with warnings.catch_warnings():
            # Every LogWarning reaches the printer, which shows each text once per command: Python's
            # own "once per code location" would hide it in a second command run by the same process.
            warnings.simplefilter("always", LogWarning)
            warnings.showwarning = _WarningPrinter()
            app(args=argv, prog_name="mimic")  # standalone: click handles usage errors and --help
        return 0
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except (MimicError, OSError) as e:
        if debug:
            traceback.print_exc()
        print(f"error: {_os_error_line(e) if isinstance(e, OSError) else e}", file=sys.stderr)
        return 1
    except Exception as e:  # a bug: still one line unless --debug
        if debug:
            traceback.print_exc()
        first = (str(e).strip().splitlines() or [""])[0]  # e.g. polars appends its query plan
        print(
            f"error: internal error ({type(e).__name__}: {first}); rerun with --debug for the traceback",
            file=sys.stderr,
        )
        return 2


def _os_error_line(e: OSError) -> str:
    """``<file>: <problem>`` for an OS error about a file, as the toolkit's own errors read; else its text.

    ``str(e)`` would give ``[Errno 17] File exists: 'out'``: the file last and quoted. A path that does not
    exist reads as the toolkit's own errors say it (:data:`~mimic_core.errors.NO_SUCH_FILE`).
    """
    if isinstance(e.filename, (str, bytes, os.PathLike)) and e.strerror:
        where = os.fsdecode(e.filename)
        if isinstance(e.filename2, (str, bytes, os.PathLike)):
            where += f" -> {os.fsdecode(e.filename2)}"
        return f"{where}: {NO_SUCH_FILE if e.errno == errno.ENOENT else e.strerror}"
    return str(e)


#: what ``--camera`` means, wherever a command uses one camera of a log
CAMERA_HELP = (
    "Which camera of the logs to use, by the name `mimic info` lists (front, left, right, rear, or a topic's own "
    "name); default: the front one. Its image and calibration topics play the camera and calibration roles."
)


def camera_option():
    """The ``--camera NAME`` option (one definition for every command that uses one camera of a log): None
    (the default) leaves each log's front camera; a name a log does not have is an error naming the log and
    the cameras it has (:class:`~mimic_core.errors.ConfigError`, raised when the log is opened)."""
    return typer.Option(None, "--camera", metavar="NAME", help=CAMERA_HELP)


def parse_roles(pairs: list[str]) -> dict[str, str]:
    """``["camera=/cam", ...]`` -> ``{"camera": "/cam"}`` (a bad pair is a usage error)."""
    out = {}
    for p in pairs:
        role, sep, topic = p.partition("=")
        if not sep or not role or not topic:
            raise typer.BadParameter(f"expected ROLE=TOPIC, got {p!r}", param_hint="--role")
        out[role.strip()] = topic.strip()
    return out
