"""The `mimic` command line: thin commands over library functions.

Each command lives in ``mimic_viz/commands/<name>.py`` and exposes
``register(app)``. Problems that stop a command become one line on stderr and
a non-zero exit code (``--debug`` shows the traceback); damage a command
recovers from is a warning on stderr and the command exits 0.
"""

from __future__ import annotations

import gc
import importlib
import sys

import typer

from mimic_core import __version__  # the one place the version is stated
from mimic_viz.commands import COMMANDS, module_name
from mimic_viz.commands._common import run_app, state
from mimic_viz.commands._ray import fill_optional_ray_address

app = typer.Typer(
    name="mimic",
    help="MIMIC toolkit: read, simulate, curate and show sidewalk-robot MCAP logs.\n\n"
    "Example: mimic info recordings/sample/log_000.mcap",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _show_version(value: bool) -> None:
    if value:
        print(f"mimic-toolkit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show the full traceback when a command fails."),
    version: bool = typer.Option(
        False, "--version", is_eager=True, callback=_show_version, help="Show the toolkit's version and exit."
    ),
) -> None:
    state.debug = debug


for _name in COMMANDS:
    importlib.import_module(f"mimic_viz.commands.{module_name(_name)}").register(app)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    ``argv`` None: the process's own command line, and the process ends with the command.
    """
    rc = run_app(app, fill_optional_ray_address(sys.argv[1:] if argv is None else list(argv)))
    if argv is None:
        # The interpreter's exit would walk every object left (Rerun's SDK alone holds hundreds of thousands) in
        # its garbage collections, a tenth of a second. Frozen, they are not walked: the command has closed its
        # outputs, and what is left is freed with the process.
        gc.freeze()
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
