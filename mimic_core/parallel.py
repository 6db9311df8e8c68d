"""Per-log work over a pool of workers: :func:`map_logs` yields one :class:`Outcome` per item.

Curation and expansion both do one independent piece of work per log. They
hand :func:`map_logs` a module-level function and the items; it runs them in
the calling process or in worker processes and yields an :class:`Outcome`
for every item as it finishes (in completion order; ``Outcome.index`` gives
the item's place). A failing item never stops the others: its exception
becomes ``Outcome.error``, one line that names the item. Warnings ``fn``
issues (e.g. a log's recovered damage, a
:class:`~mimic_core.errors.LogWarning`) travel back in ``Outcome.warnings``
and are issued again in the calling process as the outcome is yielded, so
a caller sees them wherever the work ran.

Where the work runs is a :class:`Backend`: ``serial`` (this process) and
``process`` (spawned worker processes, so no state leaks in from the
parent) are built in; :func:`register_backend` adds others (a cluster
scheduler, say) under a name that ``map_logs(..., backend=NAME)`` selects;
``ray`` (:mod:`mimic_core.parallel_ray`, the optional extra) registers itself
when first named.

Example::

    for o in map_logs(curate_one, paths, workers=4, name=lambda p: p.name):
        print(o.item, "ok" if o.ok else o.error)
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import multiprocessing as mp
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import (
    Any,
    Generic,
    Protocol,
    TypeVar,
)

from mimic_core.errors import ConfigError, MimicError

T = TypeVar("T")


@dataclass(frozen=True)
class Outcome(Generic[T]):
    """What became of one item: ``value`` (what ``fn`` returned) or ``error`` (one line naming the item).

    ``warnings``: (category, message) of every warning ``fn`` issued on the item, in order.
    """

    index: int
    item: Any
    value: T | None = None
    error: str | None = None
    warnings: tuple[tuple[type[Warning], str], ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None


def _one_line(exc: BaseException) -> str:
    first = (str(exc).strip().splitlines() or [""])[0]
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def describe_failure(label: str, exc: BaseException) -> str:
    """One line for a failed item: a toolkit error as it is (it names its file), anything else prefixed by ``label``."""
    return str(exc) if isinstance(exc, MimicError) else f"{label}: {_one_line(exc)}"


#: One unit of work as a backend sees it: (index, item, label).
Job = tuple[int, Any, str]


@dataclass(frozen=True)
class Task:
    """``fn`` wrapped so that calling it on a job never raises: it returns the job's :class:`Outcome`.

    Picklable when ``fn`` is a module-level function (what process backends need).
    """

    fn: Callable[[Any], Any]

    def __call__(self, job: Job) -> Outcome:
        index, item, label = job
        # Recorded, not shown: a worker process's stderr is not the caller's, and the caller's filters
        # decide what it shows when the outcome is yielded. The caller's filters apply here too (copied).
        with warnings.catch_warnings(record=True) as caught:
            try:
                value, error = self.fn(item), None
            except Exception as e:  # noqa: BLE001 - one item's failure is reported, the others go on
                value, error = None, describe_failure(label, e)
        return Outcome(
            index, item, value=value, error=error, warnings=tuple((w.category, str(w.message)) for w in caught)
        )

    @staticmethod
    def lost(job: Job, exc: BaseException) -> Outcome:
        """The outcome of a job the backend could not run (a worker that died, an argument that cannot be sent)."""
        index, item, label = job
        return Outcome(index, item, error=f"{label}: worker failed ({_one_line(exc)})")


class Backend(Protocol):
    """Runs a :class:`Task` on every job with up to ``workers`` in parallel.

    ``run`` yields one :class:`Outcome` per job, in any order, and never
    raises for a job: one it cannot run becomes ``Task.lost(job, exc)``.
    """

    def run(self, task: Task, jobs: Sequence[Job], workers: int) -> Iterator[Outcome]: ...


class SerialBackend:
    """Every job in this process, in order."""

    def run(self, task: Task, jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
        for job in jobs:
            yield task(job)


class ProcessBackend:
    """Jobs in up to ``workers`` spawned processes (fresh interpreters: nothing is inherited by fork)."""

    def run(self, task: Task, jobs: Sequence[Job], workers: int) -> Iterator[Outcome]:
        pool = cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(jobs))), mp_context=mp.get_context("spawn"))
        try:
            futures = {pool.submit(task, job): job for job in jobs}
            for fut in cf.as_completed(futures):
                try:
                    yield fut.result()
                except Exception as e:  # noqa: BLE001 - e.g. BrokenProcessPool when a worker dies
                    yield Task.lost(futures[fut], e)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


_BACKENDS: dict[str, Callable[[], Backend]] = {"serial": SerialBackend, "process": ProcessBackend}
#: backends of optional extras: their module is imported (and registers itself) when first named
_LAZY_BACKENDS = {"ray": "mimic_core.parallel_ray"}


def register_backend(name: str, factory: Callable[[], Backend]) -> None:
    """Make ``map_logs(..., backend=name)`` run on ``factory()``."""
    _BACKENDS[name] = factory


def _backend(spec: str | Backend | None, workers: int, n: int) -> Backend:
    if spec is None:
        spec = "process" if workers > 1 and n > 1 else "serial"
    if not isinstance(spec, str):
        return spec
    if spec not in _BACKENDS and spec in _LAZY_BACKENDS:
        importlib.import_module(_LAZY_BACKENDS[spec])
    factory = _BACKENDS.get(spec)
    if factory is None:
        raise ConfigError(f"worker backend must be one of {sorted(set(_BACKENDS) | set(_LAZY_BACKENDS))}, got {spec!r}")
    return factory()


def map_logs(
    fn: Callable[[Any], T],
    items: Iterable[Any],
    workers: int = 1,
    *,
    name: Callable[[Any], str] = str,
    progress: Callable[[Outcome[T]], None] | None = None,
    backend: str | Backend | None = None,
) -> Iterator[Outcome[T]]:
    """Run ``fn(item)`` for every item; yield each item's :class:`Outcome` as it finishes.

    fn: a module-level function (process workers import it by name);
    workers: how many run at once (1: all in this process);
    name(item): the label a failure message starts with (evaluated here, not in the worker);
    progress(outcome): called for each outcome before it is yielded;
    backend: ``serial``, ``process``, a registered name or a :class:`Backend`
    (default: ``process`` when ``workers > 1`` and there are several items, else ``serial``).
    """
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    jobs = [(i, item, name(item)) for i, item in enumerate(items)]
    runner = _backend(backend, workers, len(jobs))  # checked now, not at the first result
    return _outcomes(runner, Task(fn), jobs, workers, progress)


def _outcomes(runner: Backend, task: Task, jobs: list[Job], workers: int, progress) -> Iterator[Outcome]:
    if not jobs:
        return
    for outcome in runner.run(task, jobs, workers):
        for category, message in outcome.warnings:
            warnings.warn(message, category, stacklevel=2)
        if progress is not None:
            progress(outcome)
        yield outcome


__all__ = [
    "Backend",
    "Job",
    "Outcome",
    "ProcessBackend",
    "SerialBackend",
    "Task",
    "describe_failure",
    "map_logs",
    "register_backend",
]
