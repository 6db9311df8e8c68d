"""Shared by the policy commands' CLI tests (cache, anchors, train, predict, export)."""

from __future__ import annotations

from clihelpers import check_help_and_example

from mimic_viz.cli import main


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(err: str, start: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {start}"), err
    assert "Traceback" not in err


def help_has_example(capsys, name: str) -> None:
    """The help shows an example, and the example parses as the command's arguments."""
    check_help_and_example(capsys, name)
