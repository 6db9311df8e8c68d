"""`--ray [ADDRESS]` of the per-log commands (curate, expand): where their per-log work runs.

Without ``--ray`` the work runs in this process or in local worker processes
(``--workers``); with it, each log is a Ray task, on the cluster at ADDRESS or
on a local Ray started for the run. ``--ray`` takes an optional value, which
the CLI's parser cannot express, so :func:`fill_optional_ray_address` gives a
bare ``--ray`` the value ``local`` before parsing: the token after ``--ray``
is its address only if it reads as one (``auto``, ``local``, ``HOST:PORT``,
``ray://HOST:PORT``), never a log path.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

LOCAL = "local"
_ADDRESS = re.compile(r"^(auto|local|(ray://)?[A-Za-z0-9_.\-]+:\d+)$")

RAY_HELP = (
    "Run each log as a Ray task: on the Ray cluster at ADDRESS (HOST:PORT of its head, ray://HOST:10001 "
    "or auto), or without ADDRESS on a local Ray started for the run. Logs are opened by path, so they "
    "must be on storage every node sees. Needs the extra: pip install 'mimic-toolkit[ray]'."
)
WORKERS_HELP = "Worker processes (default 1); with --ray, Ray tasks at once (default: all the cluster's CPUs)."


def fill_optional_ray_address(argv: list[str]) -> list[str]:
    """``argv`` with every bare ``--ray`` followed by ``local`` (see the module docstring)."""
    out: list[str] = []
    for i, a in enumerate(argv):
        out.append(a)
        if a == "--ray" and (i + 1 == len(argv) or not _ADDRESS.match(argv[i + 1])):
            out.append(LOCAL)
    return out


@contextlib.contextmanager
def per_log_backend(ray: str | None, workers: int | None) -> Iterator[tuple[object | None, int]]:
    """``(backend, workers)`` for ``curate``/``expand``: (None, workers or 1) without Ray; with Ray a
    :class:`~mimic_core.parallel_ray.RayBackend` held for the block and, by default, one task per cluster CPU."""
    if ray is None:
        yield None, workers or 1
        return
    from mimic_core.parallel_ray import ray_session  # process pools (multiprocessing), only with --ray

    with ray_session(None if ray == LOCAL else ray, num_cpus=workers) as backend:
        yield backend, workers or backend.cpus
