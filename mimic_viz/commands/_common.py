"""Shared CLI plumbing: error reporting, warnings on stderr, JSON output."""

from __future__ import annotations

import json
import sys
import traceback
import warnings
from dataclasses import dataclass

import typer

from mimic_core.errors import LogWarning, MimicError


@dataclass
class _State:
    debug: bool = False


state = _State()


def warn(message: str) -> None:
    """Print a recovered problem as one line on stderr."""
    print(f"warning: {message}", file=sys.stderr)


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


def _show_warning(message, category, filename, lineno, file=None, line=None):
    # Library warnings (LogWarning) are one line each on stderr, no source line.
    if issubclass(category, LogWarning):
        warn(str(message))
    else:
        print(f"warning: {category.__name__}: {message}", file=sys.stderr)


def run_app(app: typer.Typer, argv: list[str]) -> int:
    """Run the typer app; turn failures into one line on stderr and an exit code.

    Usage errors keep click's own message (exit 2); toolkit errors and OS errors
    print ``error: <one line>`` (exit 1); anything else is a bug, still one line
    (exit 2) unless ``--debug``.
    """
    warnings.showwarning = _show_warning
    debug = "--debug" in argv
    try:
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
        print(f"error: internal error ({type(e).__name__}: {first}); rerun with --debug for the traceback",
              file=sys.stderr)
        return 2


def _os_error_line(e: OSError) -> str:
    """``<file>: <problem>`` for an OS error about a file, as the toolkit's own errors read; else its text.

    ``str(e)`` would give ``[Errno 17] File exists: 'out'``: the file last and quoted.
    """
    import os

    if isinstance(e.filename, (str, bytes, os.PathLike)) and e.strerror:
        where = os.fsdecode(e.filename)
        if isinstance(e.filename2, (str, bytes, os.PathLike)):
            where += f" -> {os.fsdecode(e.filename2)}"
        return f"{where}: {e.strerror}"
    return str(e)


def parse_roles(pairs: list[str]) -> dict[str, str]:
    """``["camera=/cam", ...]`` -> ``{"camera": "/cam"}`` (a bad pair is a usage error)."""
    out = {}
    for p in pairs:
        role, sep, topic = p.partition("=")
        if not sep or not role or not topic:
            raise typer.BadParameter(f"expected ROLE=TOPIC, got {p!r}", param_hint="--role")
        out[role.strip()] = topic.strip()
    return out
