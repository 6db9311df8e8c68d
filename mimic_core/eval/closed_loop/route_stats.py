"""What the closed loop hands a policy: the goals and motion at every 5 Hz step of seeded routes.

:func:`drive_routes` drives routes ``0 .. N-1`` of a suite seed (as
``mimic closed-loop`` makes them, :func:`~.routes.make_route`, with their
people if asked) with a policy (the scripted ``oracle`` by default: it reads
no image, so no frame is rendered and a short route takes a fraction of a
second) wrapped in a :class:`RecordingPolicy`, which keeps the ego state and
goal :func:`~.runner.run_route` passes to every ``policy.step``. Two frames come back:

- steps, one row per policy step: the route, the step's time, the goal's
  waypoint, and the columns the training side has too
  (:data:`mimic_core.curation.goal_stats.QUANTITIES`): ``goal_d_m``,
  ``goal_bearing_deg`` (``atan2(sin, cos)`` of the goal handed to the policy:
  0 ahead, + left), ``speed_mps`` and ``yaw_rate_dps`` (the ego state's ``v``
  and ``w``), ``turn_8s_deg`` (the robot's heading change over the next 8 s
  of the drive, up to where the route ended or the next intervention: the
  robot stands at the goal after it);
- routes, one row per route: its kind, length, waypoints, outcome, its
  corners' turn angles (``turns_deg``: the polyline's heading changes over
  0.3 rad, as :attr:`~.routes.Route.n_turns` counts them, + left) and the
  heading change the drive made (``heading_change_deg``).

:func:`route_goal_summary` summarises them as the training side is
(:func:`~mimic_core.curation.goal_stats.distribution_summary`), with the
routes' kinds, outcomes and turns.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np
import polars as pl

from mimic_core.curation.goal_stats import TURN_HORIZON_S, distribution_summary
from mimic_core.eval.closed_loop.policies import ClosedLoopPolicy, make_policy
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.runner import RouteResult, run_route
from mimic_core.eval.closed_loop.suite import check_suite, suite_route

#: a polyline corner counts as a turn above this heading change (rad), as Route.n_turns counts it
TURN_MIN_RAD = 0.3


class RecordingPolicy:
    """A closed-loop policy that records what it is given and otherwise is ``inner``.

    ``records``: per ``step`` call, (t_ns, ego (5,), goal (3,), number of
    resets so far); the policy's answer is ``inner``'s, unchanged.
    """

    def __init__(self, inner: ClosedLoopPolicy):
        self.inner = inner
        self.records: list[tuple[int, np.ndarray, np.ndarray, int]] = []
        self.resets = 0

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def needs_image(self) -> bool:
        return self.inner.needs_image

    @property
    def image_size(self) -> int | None:
        return self.inner.image_size

    def reset(self, route: Route | None = None) -> None:
        self.resets += 1
        self.inner.reset(route)

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        self.records.append((int(t_ns), np.array(ego, np.float64), np.array(goal, np.float64), self.resets))
        return self.inner.step(image, t_ns, ego, goal, camera)

    def clear(self) -> None:
        self.records = []
        self.resets = 0


def corner_turns(polyline: np.ndarray, min_rad: float = TURN_MIN_RAD) -> list[float]:
    """Signed heading changes (deg, + left) at the polyline's corners that turn more than ``min_rad``."""
    d = np.diff(np.asarray(polyline, np.float64), axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 1e-9]
    a = np.arctan2(d[:, 1], d[:, 0])
    turn = (np.diff(a) + math.pi) % (2 * math.pi) - math.pi
    return [round(float(np.degrees(t)), 3) for t in turn if abs(t) > min_rad]


def _future_turn(poses: np.ndarray, t_q: np.ndarray, breaks: list[float], horizon_s: float) -> np.ndarray:
    """Heading change (deg) of a drive from each time in ``t_q`` to ``horizon_s`` later (clamped to the end
    of the piece of the drive it is in; ``breaks``: times of interventions, where the robot was moved)."""
    t, yaw = poses[:, 0], poses[:, 3]
    out = np.full(len(t_q), np.nan)
    edges = [-np.inf, *sorted(breaks), np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        # an intervention's new pose is logged 1 ns after the event: it belongs to the next piece
        m = (t > lo + 5e-10) & (t <= hi + 5e-10) if np.isfinite(lo) else (t <= hi + 5e-10)
        q = (t_q > lo) & (t_q <= hi) if np.isfinite(lo) else (t_q <= hi)
        if m.sum() < 1 or not q.any():
            continue
        tt, yy = t[m], np.unwrap(yaw[m])
        end = np.minimum(t_q[q] + horizon_s, tt[-1])
        out[q] = np.degrees(np.interp(end, tt, yy) - np.interp(t_q[q], tt, yy))
    return out


def route_steps(
    route: Route, rec: RecordingPolicy, result: RouteResult, horizon_s: float = TURN_HORIZON_S
) -> pl.DataFrame:
    """The steps frame (see the module docstring) of one driven route from its recorder and result."""
    t0 = int(route.scene.t0_ns)
    n = len(rec.records)
    t_s = np.array([(r[0] - t0) / 1e9 for r in rec.records], np.float64)
    ego = np.array([r[1] for r in rec.records], np.float64).reshape(n, 5)
    goal = np.array([r[2] for r in rec.records], np.float64).reshape(n, 3)
    # the goal back in the world, matched to the route's waypoints (which one the policy was heading for)
    c, s = np.cos(ego[:, 4]), np.sin(ego[:, 4])
    ex, ey = goal[:, 0] * goal[:, 1], goal[:, 0] * goal[:, 2]
    gx, gy = ego[:, 2] + c * ex - s * ey, ego[:, 3] + s * ex + c * ey
    dist = np.hypot(gx[:, None] - route.waypoints[None, :, 0], gy[:, None] - route.waypoints[None, :, 1])
    wp = dist.argmin(axis=1) if n else np.zeros(0, np.int64)
    breaks = [float(i["t_s"]) for i in result.interventions]
    turn = np.zeros(0)
    if n:
        if result.poses is None:
            raise ValueError("route_steps: the result has no poses (run_route's results have)")
        turn = _future_turn(result.poses, t_s, breaks, horizon_s)
    return pl.DataFrame(
        {
            "route": np.full(n, route.index, np.int64),
            "kind": [route.kind] * n,
            "step": np.arange(n, dtype=np.int64),
            "t_s": t_s,
            "waypoint": wp.astype(np.int64),
            "final_goal": wp == len(route.waypoints) - 1,
            "goal_d_m": goal[:, 0],
            "goal_bearing_deg": np.degrees(np.arctan2(goal[:, 2], goal[:, 1])),
            "speed_mps": ego[:, 0],
            "yaw_rate_dps": np.degrees(ego[:, 1]),
            "turn_8s_deg": turn,
            "x": ego[:, 2],
            "y": ego[:, 3],
            "yaw": ego[:, 4],
        },
        schema_overrides={"kind": pl.Utf8},
    )


def route_row(route: Route, result: RouteResult) -> dict[str, object]:
    """The routes frame's row of one driven route."""
    yaw = np.unwrap(result.poses[:, 3]) if result.poses is not None and len(result.poses) else np.zeros(1)
    spacing = np.diff(np.concatenate([[0.0], route.waypoint_s]))
    return {
        "route": int(route.index),
        "kind": route.kind,
        "world_seed": int(route.world_seed),
        "length_m": round(float(route.length), 3),
        "waypoints": int(len(route.waypoints)),
        "waypoint_spacing_max_m": round(float(spacing.max()), 3),
        "turns_deg": corner_turns(route.polyline),
        "heading_change_deg": round(float(np.degrees(yaw[-1] - yaw[0])), 3),
        "outcome": result.outcome,
        "steps": int(result.steps),
        "time_s": round(float(result.time_s), 3),
        "interventions": len(result.interventions),
    }


ROUTE_SCHEMA = {
    "route": pl.Int64,
    "kind": pl.Utf8,
    "world_seed": pl.Int64,
    "length_m": pl.Float64,
    "waypoints": pl.Int64,
    "waypoint_spacing_max_m": pl.Float64,
    "turns_deg": pl.List(pl.Float64),
    "heading_change_deg": pl.Float64,
    "outcome": pl.Utf8,
    "steps": pl.Int64,
    "time_s": pl.Float64,
    "interventions": pl.Int64,
}


def drive_routes(
    routes: int = 20,
    length: str = "short",
    seed: int = 0,
    *,
    pedestrians: bool = False,
    policy: str | os.PathLike[str] | ClosedLoopPolicy = "oracle",
    horizon_s: float = TURN_HORIZON_S,
    progress: Callable[[int, int, object], None] | None = None,
) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Drive routes ``0 .. routes-1`` of ``seed`` and record every step: (steps, routes) frames.

    policy: a :data:`~.policies.BUILTIN_POLICIES` name, a run or checkpoint
    directory, or a policy object (one that reads images gets frames rendered
    at the closed loop's default size, which is slow). progress(done, total,
    last RouteResult or None).
    """
    check_suite(routes, length, seed, "route stats")
    inner = make_policy(policy) if isinstance(policy, (str, os.PathLike)) else policy
    rec = RecordingPolicy(inner)
    steps, rows = [], []
    if progress is not None:
        progress(0, routes, None)
    for i in range(routes):
        route = suite_route(seed, i, length, pedestrians)
        rec.clear()
        res = run_route(rec, route)
        steps.append(route_steps(route, rec, res, horizon_s))
        rows.append(route_row(route, res))
        if progress is not None:
            progress(i + 1, routes, res)
    return pl.concat(steps, how="vertical"), pl.DataFrame(rows, schema=ROUTE_SCHEMA)


def route_goal_summary(steps: pl.DataFrame, routes: pl.DataFrame | None = None) -> dict:
    """:func:`~mimic_core.curation.goal_stats.distribution_summary` of the steps, with the share of steps
    heading for the route's final goal and (given the routes frame) the routes' kinds, outcomes and turns."""
    out = distribution_summary(steps)
    out["final_goal_share"] = (
        round(float(steps["final_goal"].mean()), 4) if steps.height and "final_goal" in steps.columns else None
    )
    if routes is not None and routes.height:
        turns = [t for ts in routes["turns_deg"].to_list() for t in ts]
        out["routes"] = int(routes.height)
        out["kinds"] = {k: int(n) for k, n in routes.group_by("kind").len().sort("kind").iter_rows()}
        out["outcomes"] = {k: int(n) for k, n in routes.group_by("outcome").len().sort("outcome").iter_rows()}
        out["length_m"] = {
            "mean": round(float(routes["length_m"].mean()), 3),
            "max": round(float(routes["length_m"].max()), 3),
        }
        out["waypoint_spacing_max_m"] = round(float(routes["waypoint_spacing_max_m"].max()), 3)
        out["turns_deg"] = turns
        out["abs_turn_deg_mean"] = round(float(np.mean(np.abs(turns))), 3) if turns else None
    return out


__all__ = [
    "ROUTE_SCHEMA",
    "RecordingPolicy",
    "corner_turns",
    "drive_routes",
    "route_goal_summary",
    "route_row",
    "route_steps",
]
