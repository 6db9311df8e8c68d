"""Per-log work as Ray tasks: a :class:`~mimic_core.parallel.Backend` for a Ray cluster (the optional extra ``ray``).

Each job becomes one Ray task that runs the same :class:`~mimic_core.parallel.Task`
as the local pool does, on whichever node Ray picks; outcomes come back in
completion order (``ray.wait``), so a caller's progress bar moves as tasks
finish. At most ``workers`` tasks are in flight at once: a 3,000-log run does
not flood the scheduler, and ``workers=1`` really is one worker.

What travels:

- in: the job (a log's path, its settings, a content hash) and a reference
  to the module-level function; logs are opened by path, so they must be on
  storage every node sees, and every node needs the toolkit installed;
- out: plain values only: a polars DataFrame as parquet bytes, built-in
  types (str, int, float, bool, None, lists, tuples, dicts of them) as they
  are, warnings as (category name, message). Anything else is reported as
  that job's failure instead of being shipped as an arbitrary object.

:func:`ray_session` connects to a cluster (``address``) or starts a local Ray
for the run (``address=None``) and shuts down only what it started; a Ray
already initialised in this process (a notebook, a test) is used as it is.
``map_logs(..., backend="ray")`` runs on :class:`RayBackend` without an
address (the same rules).

Example::

    with ray_session("ray://head:10001") as backend:
        res = curate(["/shared/logs"], "/shared/catalog.parquet", workers=backend.cpus, backend=backend)
"""

from __future__ import annotations

import contextlib
import importlib
import io
import logging
import os
import socket
import types
from collections.abc import Iterator, Sequence
from typing import Any

from mimic_core.errors import ConfigError, MissingDependencyError
from mimic_core.parallel import Job, Outcome, Task, register_backend

#: the scalar types a task's value may hold (besides lists, tuples and dicts of them)
_PLAIN = (str, int, float, bool, type(None))


def import_ray() -> types.ModuleType:
    """The ``ray`` module, or a one-line :class:`MissingDependencyError` that says how to install it."""
    try:
        import ray
    except ImportError as e:
        raise MissingDependencyError(
            f"--ray needs Ray, which is not installed ({e}); install the extra: pip install 'mimic-toolkit[ray]'"
        ) from None
    return ray


# -- what a task sends back ------------------------------------------------------------------------


def _plain(value: Any, depth: int = 0) -> Any:
    """``value`` as built-in types (numpy scalars become Python numbers); TypeError if it holds anything else."""
    if isinstance(value, _PLAIN):
        return value
    if depth < 32:
        if isinstance(value, (list, tuple)):
            return type(value)(_plain(v, depth + 1) for v in value)
        if isinstance(value, dict):
            return {_plain(k, depth + 1): _plain(v, depth + 1) for k, v in value.items()}
        if type(value).__module__ == "numpy" and hasattr(value, "item") and getattr(value, "ndim", None) == 0:
            return value.item()
    raise TypeError(f"a {type(value).__name__} cannot be sent back from a Ray task (only rows and plain values)")


def encode_value(value: Any) -> tuple[str, Any]:
    """``(kind, payload)``: ``("parquet", bytes)`` for a polars DataFrame, ``("plain", value)`` for built-ins.

    Raises TypeError for anything else (it would have to be pickled).
    """
    import polars as pl

    if isinstance(value, pl.DataFrame):
        buf = io.BytesIO()
        value.write_parquet(buf, compression="lz4")
        return "parquet", buf.getvalue()
    return "plain", _plain(value)


def decode_value(kind: str, payload: Any) -> Any:
    if kind == "parquet":
        import polars as pl

        return pl.read_parquet(io.BytesIO(payload))
    return payload


def _category_name(cat: type[Warning]) -> str:
    return f"{cat.__module__}:{cat.__qualname__}"


def _category(name: str) -> type[Warning]:
    """A warning class back from its name; UserWarning for one this process cannot import."""
    module, _, qualname = name.partition(":")
    try:
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError, ValueError):
        return UserWarning
    return obj if isinstance(obj, type) and issubclass(obj, Warning) else UserWarning


def run_job(task: Task, job: Job) -> dict:
    """Body of one Ray task: ``task(job)`` as a dict of plain values (see the module docstring)."""
    outcome = task(job)
    result: dict[str, Any] = {
        "error": outcome.error,
        "kind": "plain",
        "value": None,
        "warnings": [(_category_name(c), m) for c, m in outcome.warnings],
    }
    if outcome.ok:
        try:
            result["kind"], result["value"] = encode_value(outcome.value)
        except TypeError as e:
            result["error"] = f"{job[2]}: {e}"
    return result


def decode_outcome(job: Job, result: dict) -> Outcome:
    index, item, _label = job
    value = decode_value(result["kind"], result["value"]) if result["error"] is None else None
    return Outcome(
        index,
        item,
        value=value,
        error=result["error"],
        warnings=tuple((_category(c), m) for c, m in result["warnings"]),
    )


# -- the backend -----------------------------------------------------------------------------------


class RayBackend:
    """Jobs as Ray tasks on the Ray this process is connected to (see :func:`ray_session`).

    address: used only when Ray is not initialised yet (None: a local Ray for the run);
    cpus_per_task: Ray CPUs each task reserves.
    """

    def __init__(self, address: str | None = None, cpus_per_task: float = 1.0):
        self.address = address
        self.cpus_per_task = cpus_per_task

    @property
    def cpus(self) -> int:
        """CPUs the connected cluster has (how many tasks can run at once with one CPU each)."""
        ray = import_ray()
        return max(1, int(ray.cluster_resources().get("CPU", 1) // self.cpus_per_task))

    def run(self, task: Task, jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
        with ray_session(self.address, num_cpus=workers):
            yield from self._run(task, jobs, workers)

    def _run(self, task: Task, jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
        ray = import_ray()
        remote = ray.remote(run_job).options(num_cpus=self.cpus_per_task, name="mimic-log")
        task_ref = ray.put(task)  # the function reference, sent once
        todo = iter(jobs)
        pending: dict[Any, Job] = {}

        def submit() -> None:
            job = next(todo, None)
            if job is not None:
                pending[remote.remote(task_ref, job)] = job

        for _ in range(max(1, workers)):
            submit()
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    job = pending.pop(ref)
                    submit()  # keep the cluster busy while this result is handled
                    try:
                        result = ray.get(ref)
                    except Exception as e:  # noqa: BLE001 - a worker that died, a node lost: this job only
                        yield Task.lost(job, _ray_cause(e))
                    else:
                        yield decode_outcome(job, result)
        finally:
            for ref in pending:  # the caller stopped early (an interrupt): do not leave work running
                ray.cancel(ref, force=True)


def _ray_cause(e: BaseException) -> BaseException:
    """The error inside a Ray wrapper (e.g. WorkerCrashedError), so the one-line message says what happened."""
    cause = getattr(e, "cause", None)
    return cause if isinstance(cause, BaseException) else e


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """ConfigError at once when a ``HOST:PORT`` head does not answer (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # auto, ray://...: Ray resolves those itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ConfigError(f"--ray {address}: no Ray head answers there ({e.strerror or e})") from None


@contextlib.contextmanager
def ray_session(address: str | None = None, *, num_cpus: int | None = None) -> Iterator[RayBackend]:
    """Connect to Ray for a block, yielding a :class:`RayBackend`.

    address: a cluster (``HOST:PORT`` of a head started with ``ray start --head``, ``ray://HOST:10001``
    for Ray Client, or ``auto``); None starts a local Ray with ``num_cpus`` CPUs (default: this
    machine's), shut down when the block ends. A Ray already initialised here is used as it is.
    """
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {
            "include_dashboard": False,
            "logging_level": logging.WARNING,
            "log_to_driver": False,
            "configure_logging": True,
        }
        if address is None:
            kw.update(address="local", num_cpus=num_cpus or os.cpu_count() or 1)
        else:
            check_reachable(address)
            kw.update(address=address)
        try:
            ray.init(**kw)
        except (ConnectionError, ValueError, RuntimeError) as e:
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise ConfigError(f"--ray {address or 'local'}: cannot connect to Ray ({first})") from None
        started = True
    try:
        yield RayBackend(address)
    finally:
        if started:
            ray.shutdown()


register_backend("ray", RayBackend)

__all__ = ["RayBackend", "check_reachable", "decode_outcome", "encode_value", "import_ray", "ray_session", "run_job"]
