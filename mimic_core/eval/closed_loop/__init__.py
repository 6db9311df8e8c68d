"""Closed-loop evaluation in the simulated world: a policy drives the simulated robot along seeded routes.

- :mod:`.network`: the sidewalk network of a world (ring lines and crosswalks) and shortest paths on it;
- :mod:`.routes`: seeded short (~20 m, a turn or a crossing) and long (~400 m) routes, each in its own world;
- :mod:`.safe_path`: the route shifted round the obstacles in the lane (the oracle's path, where
  interventions put the robot back);
- :mod:`.pedestrians`: people crossing the robot's path and walking along it;
- :mod:`.collision`: the robot's footprint against people, cars, buildings, poles; the walkable area;
- :mod:`.vehicle`: the unicycle at 20 Hz with a sidewalk robot's limits, and the pure-pursuit controller;
- :mod:`.policies`: the per-step policy interface and its adapters (checkpoints, cv, goal-line, test policies);
- :mod:`.runner`: one route driven at 5 Hz (:func:`run_route`); :mod:`.outcomes`: how a route ends;
- :mod:`.metrics`: goal reaching, pedestrian avoidance, SPL, interventions; :mod:`.logs`: a drive as an MCAP log;
- :mod:`.route_stats`: the goals and motion a policy is handed along seeded routes (``mimic distributions``);
- :mod:`.suite`: the whole evaluation (:func:`evaluate`, what ``mimic closed-loop`` runs).
"""

from mimic_core.eval.closed_loop.policies import BUILTIN_POLICIES, make_policy
from mimic_core.eval.closed_loop.routes import Route, make_route
from mimic_core.eval.closed_loop.runner import RobotCamera, RouteResult, run_route
from mimic_core.eval.closed_loop.suite import evaluate

__all__ = [
    "BUILTIN_POLICIES",
    "RobotCamera",
    "Route",
    "RouteResult",
    "evaluate",
    "make_policy",
    "make_route",
    "run_route",
]
