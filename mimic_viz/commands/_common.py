"""Shared CLI plumbing: error reporting, warnings on stderr, JSON output."""

from __future__ import annotations

import json
import sys
import traceback
import warnings
from dataclasses import dataclass

import click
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
    """Run the typer app; turn failures into one line and an exit code."""
    warnings.showwarning = _show_warning
    debug = "--debug" in argv
    try:
        app(args=argv, prog_name="mimic", standalone_mode=False)
        return 0
    except click.exceptions.Exit as e:
        return e.exit_code
    except click.ClickException as e:  # usage errors: click's own message
        e.show()
        return e.exit_code
    except click.exceptions.Abort:
        print("error: aborted", file=sys.stderr)
        return 130
    except MimicError as e:
        if debug:
            traceback.print_exc()
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (OSError, ValueError) as e:
        if debug:
            traceback.print_exc()
        print(f"error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # a bug: still one line unless --debug
        if debug:
            traceback.print_exc()
        print(f"error: internal error ({type(e).__name__}: {e}); rerun with --debug", file=sys.stderr)
        return 2
