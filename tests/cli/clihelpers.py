"""Running `mimic` in-process in the CLI tests, and the checks every command shares."""

from __future__ import annotations

import importlib.util
import shlex
import sys
from pathlib import Path

import typer
import typer.main

from mimic_viz.cli import app, main


def run(capsys, *argv) -> tuple[int, str, str]:
    """``mimic ARGV...`` through the console script's entry point: (exit code, stdout, stderr)."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(err: str, path) -> None:
    """stderr is exactly one ``error: <path>: <problem>`` line, no traceback."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: "), err
    assert "Traceback" not in err


def example_argv(help_text: str | None, name: str) -> list[str]:
    """The argv of the one ``Example: mimic NAME ...`` line of a help text (without ``mimic``)."""
    lines = [ln for ln in (help_text or "").splitlines() if ln.strip().startswith("Example:")]
    assert len(lines) == 1, f"{name}: expected one 'Example:' line in its help, got {lines}"
    argv = shlex.split(lines[0].split("Example:", 1)[1])
    assert argv[:2] == ["mimic", name], f"{name}: the example runs {argv[:2]}"
    return argv[1:]


def example_of(name: str) -> list[str]:
    """The argv of the ``Example: mimic NAME ...`` line in the command's help text (without ``mimic``)."""
    return example_argv(typer.main.get_command(app).commands[name].help, name)


#: the usage error of the click that typer runs on (its own copy of click since typer 0.28, not ``click``'s)
UsageError = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")


def parse_example(command, name: str):
    """Parse the example of ``command``'s help as its arguments, without running it: every option name, type
    and range, the required arguments and their count (a broken example raises :data:`UsageError`).
    Returns the click context."""
    argv = example_argv(command.help, name)
    return command.make_context(name, argv[1:])


def check_help_and_example(capsys, name: str) -> None:
    """``mimic NAME --help`` exits 0 and shows the example, and the example parses as NAME's arguments."""
    rc, out, err = run(capsys, name, "--help")
    assert rc == 0, err
    assert f"Example: mimic {name}" in " ".join(out.split())  # rich may wrap the line
    parse_example(typer.main.get_command(app).commands[name], name)


def _viz_module(name: str):
    """A helper module of tests/viz, imported by path, since only the test's own folder is on ``sys.path``."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).parents[1] / "viz" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def viz_helpers():
    """tests/viz/vizhelpers.py, whose hand-made policy files (PREDICTIONS, SAMPLES, errors, anchors) the CLI
    tests share."""
    return _viz_module("vizhelpers")


def rrd_rows(path, entity: str, column: str) -> list:
    """tests/viz/rrd.py's :func:`rrd_rows`: (frame, value) of every row of one entity's column."""
    return _viz_module("rrd").rrd_rows(path, entity, column)


def best_mode_pixels(png) -> int:
    """How many pixels of a figure are the best mode's green (within 40 of it in every channel)."""
    import cv2
    import numpy as np

    from mimic_viz import style

    img = cv2.imread(str(png)).astype(int)
    return int((np.abs(img - np.array(style.BEST_MODE.bgr)).max(axis=2) < 40).sum())
