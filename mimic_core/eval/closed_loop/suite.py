"""A closed-loop evaluation end to end: N seeded routes, one policy, DIR/table.md and DIR/results.json.

:func:`evaluate` makes routes ``0 .. N-1`` of ``seed`` (:func:`~.routes.make_route`,
with their people if ``pedestrians``), drives each with the policy
(:func:`~.runner.run_route`), optionally writes each drive as
``DIR/logs/route_NNN.mcap``, and writes the metrics (:mod:`.metrics`).
results.json: ``{"format": "mimic.closed_loop/1", "policy", "settings",
"summary", "routes": [per-route entries]}``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from mimic_core.errors import ConfigError
from mimic_core.eval.closed_loop.logs import RouteLog
from mimic_core.eval.closed_loop.metrics import summarize, table_markdown
from mimic_core.eval.closed_loop.pedestrians import CROSSING_SHARE, PEOPLE_VERSION, add_pedestrians
from mimic_core.eval.closed_loop.policies import ClosedLoopPolicy, make_policy
from mimic_core.eval.closed_loop.routes import LENGTHS, Route, make_route
from mimic_core.eval.closed_loop.runner import DEFAULT_RENDER_SIZE, RobotCamera, run_route
from mimic_core.io.atomic import atomic_write_text

RESULTS_FORMAT = "mimic.closed_loop/1"


def check_suite(routes: object, length: object, seed: object, what: str) -> None:
    """A suite's route count, length class and seed, or a one-line :class:`ConfigError` naming ``what``."""
    if not isinstance(routes, int) or routes < 1:
        raise ConfigError(f"{what}: --routes must be an integer >= 1, got {routes!r}")
    if length not in LENGTHS:
        raise ConfigError(f"{what}: --length must be short or long, got {length!r}")
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{what}: --seed must be an integer >= 0, got {seed!r}")


def suite_route(seed: int, index: int, length: str, pedestrians: bool, crossing_share: float = CROSSING_SHARE) -> Route:
    """Route ``index`` of a suite of ``seed``, with its people if ``pedestrians``: the one rule every
    consumer of a suite (the evaluation, ``mimic distributions``, a release's check) builds routes by.
    ``crossing_share``: see :func:`~.pedestrians.add_pedestrians` (only collections change it)."""
    route = make_route(seed, index, length)
    if pedestrians:
        add_pedestrians(route, seed, crossing_share)
    return route


def evaluate(
    policy_spec: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    routes: int = 20,
    length: str = "short",
    seed: int = 0,
    pedestrians: bool = False,
    save_logs: bool = False,
    size: tuple[int, int] = DEFAULT_RENDER_SIZE,
    threads: int | None = None,
    progress: Callable[[int, int, object], None] | None = None,
    policy: ClosedLoopPolicy | None = None,
    speed_head: str | None = None,
    caution: float | None = None,
) -> dict:
    """Run the suite and write ``out``/table.md and results.json; returns the results document.

    policy_spec: ``cv``, ``goal-line``, ``oracle``, ``straight``, ``stationary`` or a run /
    checkpoint directory (``policy``: an already built policy object instead); ``speed_head``: a trained
    policy's near-term speed from a shorter head; ``caution``: its followed mode driven at the pace of the
    slowest plausible mode (both: :class:`~.policies.CheckpointPolicy`).
    progress(done, total, last RouteResult or None).
    """
    check_suite(routes, length, seed, "closed loop")
    out = Path(out)
    if policy is None:
        policy = make_policy(policy_spec, threads=threads, speed_head=speed_head, caution=caution)
    camera = RobotCamera(size)
    results = []
    if progress is not None:
        progress(0, routes, None)
    for i in range(routes):
        route = suite_route(seed, i, length, pedestrians)
        log = RouteLog(out / "logs" / f"route_{i:03d}.mcap") if save_logs else None
        res = run_route(policy, route, camera=camera, log=log)
        results.append(res)
        if progress is not None:
            progress(i + 1, routes, res)
    summary = summarize(results)
    settings = {
        "routes": routes,
        "length": length,
        "seed": seed,
        "pedestrians": bool(pedestrians),
        "people_version": PEOPLE_VERSION if pedestrians else None,
        "render_size": f"{size[0]}x{size[1]}",
        "policy_image_size": policy.image_size,
        "speed_head": speed_head,
        "caution": getattr(policy, "caution", None),
    }
    doc = {
        "format": RESULTS_FORMAT,
        "policy": str(policy.name),
        "settings": settings,
        "summary": summary,
        "routes": [r.describe() for r in results],
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    atomic_write_text(out / "table.md", table_markdown(str(policy.name), length, summary, settings))
    return doc


__all__ = ["RESULTS_FORMAT", "check_suite", "evaluate"]
