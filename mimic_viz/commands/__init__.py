"""CLI commands, one module each; every module has ``register(app)``.

A command's module is its name with ``-`` as ``_`` (``closed-loop``: ``closed_loop.py``), and so is
its test file (``tests/cli/test_cli_closed_loop.py``): see module_name()."""

# Import order is the order shown by `mimic --help`.
COMMANDS = [
    "info",
    "simulate",
    "curate",
    "index",
    "stats",
    "view",
    "figure",
    "clip",
    "expand",
    "audit",
    "cache",
    "anchors",
    "train",
    "predict",
    "export",
    "export-foxglove",
    "export-lerobot",
    "baseline",
    "eval",
    "failures",
    "probe",
    "experiment",
    "closed-loop",
    "collect-online",
    "yield-probe",
    "distributions",
    "serve",
    "query",
    "report",
]


def module_name(command: str) -> str:
    """The module of a command in this package: its name with ``-`` written ``_`` (``export-foxglove`` lives in
    ``export_foxglove.py``); its tests are ``tests/cli/test_cli_<module name>.py``."""
    return command.replace("-", "_")
