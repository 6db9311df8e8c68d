"""Closed-loop drives in the viewers: a saved drive read back (:func:`read_drive`), and a run's failures.

``mimic closed-loop --save-logs`` writes each drive as an MCAP log with the
policy's steps on ``/closed_loop/step`` and the route's results entry on
``/closed_loop/outcome`` (:mod:`mimic_core.eval.closed_loop.logs`).
:class:`ClosedLoopDrive` is what the figure (:mod:`mimic_viz.figures.closed_loop`),
the Rerun layer (:mod:`mimic_viz.rerun.closed_loop`) and the web UI
(:mod:`mimic_viz.web.logscene`) draw of such a log: every step's pose, goal,
final modes (ego frame), scores and the mode followed; the route (polyline,
waypoints, its safe path re-planned in the log's own world, as the runner
planned it) and the outcome.

:func:`failed_routes` lists the routes of a closed-loop run (``results.json``,
format ``mimic.closed_loop/1``) that did not reach their goal, with their saved
logs ``DIR/logs/route_NNN.mcap``; :func:`mimic_viz.failures.closed_loop_failures`
draws them. No matplotlib or Rerun is imported here.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError, LogError
from mimic_core.eval.hold import shown_one
from mimic_viz import style

#: the results.json format of a closed-loop run
RESULTS_FORMAT = "mimic.closed_loop/1"
#: the outcome that is not a failure
REACHED = "reached"


def is_closed_loop_log(log) -> bool:
    """Whether an open :class:`~mimic_core.io.Log` is a saved closed-loop drive (it has ``/closed_loop/step``)."""
    from mimic_core.eval.closed_loop.logs import STEP_TOPIC

    return any(c.topic == STEP_TOPIC and c.message_count for c in log.channels)


def route_log_name(index: int) -> str:
    """The file name of route ``index``'s log (and, with .png / .rrd, of its failure files)."""
    return f"route_{int(index):03d}.mcap"


def outcome_text(outcome: str | None, detail: str | None = None, time_s: float | None = None) -> str:
    """``collision: pole at 14.2 s``, ``stalled at 10.0 s``, ``reached at 15.6 s`` (``unfinished`` without one)."""
    if not outcome:
        return "unfinished"
    text = str(outcome) + (f": {str(detail).replace('_', ' ')}" if detail else "")
    return text + (f" at {float(time_s):.1f} s" if time_s is not None else "")


def mode_colors(scores, chosen: int) -> list:
    """One :class:`~mimic_viz.style.Color` per mode of a step: the mode followed ``chosen`` in
    :data:`~mimic_viz.style.BEST_MODE`, the others on the score ramp (:func:`~mimic_viz.style.mode_colors`)."""
    cols = style.mode_colors(scores)
    for k, c in enumerate(cols):
        if c == style.BEST_MODE and k != chosen:
            cols[k] = style.MODE_RAMP_HIGH
    if 0 <= chosen < len(cols):
        cols[chosen] = style.BEST_MODE
    return cols


@dataclass
class ClosedLoopDrive:
    """One saved closed-loop drive (see the module docstring); :func:`read_drive` builds it.

    Per step k (S steps, 5 Hz): ``t_ns`` (S,), ``pose`` (S, 3) world x, y, yaw, ``goal_xy`` (S, 2) the
    waypoint it headed for, ``modes[k]`` (M, T, 3) the final modes in that step's ego frame,
    ``scores[k]`` (M,), ``chosen`` (S,) the mode followed. ``route``: the route's description
    (``results.json``'s ``route``); ``outcome``: the route's results entry (None in a log cut short).
    ``odometry_t_ns`` (N,) and ``odometry`` (N, 3) x, y, yaw: every control tick.
    """

    path: Path
    policy: str
    route: dict
    outcome: dict | None
    t_ns: np.ndarray
    pose: np.ndarray
    goal_xy: np.ndarray
    modes: list
    scores: list
    chosen: np.ndarray
    start_ns: int
    odometry_t_ns: np.ndarray
    odometry: np.ndarray
    scene: object = field(default=None, repr=False)

    # -- what it is ---------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.path.name

    @property
    def index(self) -> int:
        return int(self.route.get("index", 0))

    @property
    def kind(self) -> str:
        return str(self.route.get("kind", "route"))

    @property
    def outcome_name(self) -> str | None:
        return None if self.outcome is None else str(self.outcome.get("outcome"))

    @property
    def detail(self) -> str | None:
        return None if self.outcome is None else self.outcome.get("detail")

    @property
    def time_s(self) -> float | None:
        return None if self.outcome is None else float(self.outcome.get("time_s"))

    @property
    def failed(self) -> bool:
        return self.outcome_name != REACHED

    @property
    def end_ns(self) -> int:
        """When the route ended (its outcome), on the log's clock (the last tick without an outcome)."""
        if self.time_s is not None:
            return self.start_ns + int(round(self.time_s * 1e9))
        return int(self.odometry_t_ns[-1]) if len(self.odometry_t_ns) else self.start_ns

    def outcome_text(self) -> str:
        """``collision: pole at 14.2 s`` (see :func:`outcome_text`)."""
        return outcome_text(self.outcome_name, self.detail, self.time_s)

    def title(self) -> str:
        """``route 003 · turn · collision``."""
        return f"route {self.index:03d}  \u00b7  {self.kind}  \u00b7  {self.outcome_name or 'unfinished'}"

    def __len__(self) -> int:
        return len(self.t_ns)

    # -- the route ----------------------------------------------------------------------------
    @cached_property
    def polyline(self) -> np.ndarray:
        """(K, 2) the route's polyline, world metres."""
        return np.asarray(self.route.get("polyline", np.zeros((0, 2))), np.float64).reshape(-1, 2)

    @cached_property
    def waypoints(self) -> np.ndarray:
        """(W, 2) the goals handed to the policy in turn (the last is the goal)."""
        from mimic_core.eval.closed_loop.routes import waypoints_of

        return waypoints_of(self.polyline)[0] if len(self.polyline) >= 2 else self.polyline

    @cached_property
    def collider(self):
        """The world's solids and walkable ground (:class:`~mimic_core.eval.closed_loop.collision.Collider`)."""
        from mimic_core.eval.closed_loop.collision import Collider

        return Collider(self.scene)

    @cached_property
    def safe_path(self) -> np.ndarray | None:
        """(N, 2) the route's safe path in the log's world (None without the world, or where there is none)."""
        if self.scene is None or len(self.polyline) < 2:
            return None
        from mimic_core.eval.closed_loop.safe_path import plan_safe_path

        p = plan_safe_path(self.polyline, self.collider)
        return None if p is None else p.xy

    # -- the steps ----------------------------------------------------------------------------
    def step_at(self, t_ns: int, hold_s: float | None = None) -> int | None:
        """The step shown at ``t_ns`` (the latest at or before it; None before the first, or more than
        ``hold_s`` after it: :func:`~mimic_core.eval.hold.shown_at`)."""
        return shown_one(self.t_ns, int(t_ns), hold_s)

    def modes_world(self, k: int) -> np.ndarray:
        """(M, T + 1, 2) step ``k``'s final modes from the robot (the origin prepended), world metres."""
        from mimic_core.io.futures import ego_to_world, with_origin

        m = np.asarray(self.modes[k], np.float64)
        if m.ndim != 3 or not len(m):
            return np.zeros((0, 1, 2))
        x, y, yaw = (float(v) for v in self.pose[k])
        return ego_to_world(with_origin(m[:, :, :2]), x, y, yaw)

    def colors(self, k: int) -> list:
        """Step ``k``'s mode colours (:func:`mode_colors`)."""
        return mode_colors(self.scores[k], int(self.chosen[k]))

    def people_at(self, t_ns: int) -> tuple[np.ndarray, list[str]]:
        """The world's people at ``t_ns``: positions (P, 2) and kinds (``across``: crossing the route)."""
        if self.scene is None or not self.scene.pedestrians:
            return np.zeros((0, 2)), []
        st = self.scene.pedestrian_states(int(t_ns))
        return st[:, :2], [str(p.kind) for p in self.scene.pedestrians]

    def end_pose(self) -> np.ndarray:
        """(3,) x, y, yaw where the robot was when the route ended."""
        if len(self.odometry):
            j = int(np.searchsorted(self.odometry_t_ns, self.end_ns, "right")) - 1
            return self.odometry[int(np.clip(j, 0, len(self.odometry) - 1))]
        return self.pose[-1] if len(self.pose) else np.zeros(3)

    @property
    def interventions(self) -> list[dict]:
        return list((self.outcome or {}).get("interventions") or [])


def read_drive(log, scene: bool = True) -> ClosedLoopDrive:
    """The :class:`ClosedLoopDrive` of an open closed-loop log (``log``: a :class:`~mimic_core.io.Log` or a
    path); ``scene``: read its world too (``/sim/scene``). A log without steps is a :class:`LogError`."""
    from mimic_core.io import Log, open_log

    if not isinstance(log, Log):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_log(log) as opened:
                return read_drive(opened, scene=scene)
    from mimic_core.eval.closed_loop.logs import STEP_TOPIC, read_outcome, read_steps

    if not is_closed_loop_log(log):
        raise LogError(
            log.path, f"not a closed-loop drive (no {STEP_TOPIC} messages; mimic closed-loop --save-logs writes them)"
        )
    steps = read_steps(log)
    outcome = read_outcome(log)
    meta = log.metadata.get("mimic.closed_loop", {})
    route = (outcome or {}).get("route")
    if route is None:
        try:
            route = json.loads(meta.get("route", "{}"))
        except ValueError:
            route = {}
    world = None
    if scene:
        from mimic_core.sim.simulate import load_scene

        try:
            world = load_scene(log)
        except ConfigError:
            world = None
    tr = log.trajectory
    odo = np.column_stack([tr.x, tr.y, tr.yaw]).astype(np.float64) if len(tr) else np.zeros((0, 3))
    start = int(world.t0_ns) if world is not None else int(steps[0]["t_ns"]) if steps else int(log.start_ns)
    return ClosedLoopDrive(
        path=Path(log.path),
        policy=str(meta.get("policy", "")),
        route=route or {},
        outcome=outcome,
        t_ns=np.array([s["t_ns"] for s in steps], np.int64),
        pose=np.array([s["pose"] for s in steps], np.float64).reshape(-1, 3),
        goal_xy=np.array([s["goal_xy"] for s in steps], np.float64).reshape(-1, 2),
        modes=[np.asarray(s["modes"], np.float64) for s in steps],
        scores=[np.asarray(s["scores"], np.float64).reshape(-1) for s in steps],
        chosen=np.array([s["chosen"] for s in steps], np.int64),
        start_ns=start,
        odometry_t_ns=np.asarray(tr.t_ns, np.int64) if len(tr) else np.zeros(0, np.int64),
        odometry=odo,
        scene=world,
    )


# -- a run's failures ---------------------------------------------------------------------------


def is_closed_loop_results(path) -> bool:
    """Whether ``path`` is a closed-loop run's folder: it holds a results.json of format ``mimic.closed_loop/1``."""
    f = Path(path) / "results.json"
    if not f.is_file():
        return False
    try:
        return json.loads(f.read_text()).get("format") == RESULTS_FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def read_results(results_dir) -> dict:
    """A closed-loop run's results.json (a :class:`ConfigError` when the folder has none, or another format)."""
    f = Path(results_dir) / "results.json"
    try:
        doc = json.loads(f.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{results_dir}: no results.json (not a mimic closed-loop folder)") from None
    except ValueError as e:
        raise ConfigError(f"{f}: not JSON ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != RESULTS_FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else None
        raise ConfigError(f"{f}: not a closed-loop result (format {found!r}, expected {RESULTS_FORMAT})")
    return doc


def failed_routes(results_dir, logs_dir=None) -> list[dict]:
    """The routes of a closed-loop run that did not reach their goal, in route order: each
    ``{"index", "kind", "outcome", "detail", "time_s", "text", "log"}`` (``log``: its saved log, or None
    where ``logs_dir``, default ``results_dir/logs``, has none)."""
    doc = read_results(results_dir)
    logs_dir = Path(results_dir) / "logs" if logs_dir is None else Path(logs_dir)
    out = []
    for entry in doc.get("routes", []):
        if entry.get("outcome") == REACHED:
            continue
        index = int(entry["route"]["index"])
        log = logs_dir / route_log_name(index)
        out.append(
            {
                "index": index,
                "kind": entry["route"].get("kind"),
                "outcome": entry.get("outcome"),
                "detail": entry.get("detail"),
                "time_s": entry.get("time_s"),
                "text": outcome_text(entry.get("outcome"), entry.get("detail"), entry.get("time_s")),
                "log": log if log.is_file() else None,
            }
        )
    return out


def keep_failed_logs(doc: dict, logs_dir) -> list[Path]:
    """Delete the logs of the routes of ``doc`` (a results document) that reached their goal from ``logs_dir``
    (and the folder, if that empties it); returns the logs kept. What ``--failures`` without
    ``--save-logs`` leaves: the logs its figures were drawn from."""
    logs_dir = Path(logs_dir)
    kept = []
    for entry in doc.get("routes", []):
        log = logs_dir / route_log_name(int(entry["route"]["index"]))
        if entry.get("outcome") == REACHED:
            log.unlink(missing_ok=True)
        elif log.is_file():
            kept.append(log)
    if logs_dir.is_dir() and not any(logs_dir.iterdir()):
        logs_dir.rmdir()
    return kept


__all__ = [
    "REACHED",
    "RESULTS_FORMAT",
    "ClosedLoopDrive",
    "failed_routes",
    "is_closed_loop_log",
    "is_closed_loop_results",
    "keep_failed_logs",
    "mode_colors",
    "outcome_text",
    "read_drive",
    "read_results",
    "route_log_name",
]
