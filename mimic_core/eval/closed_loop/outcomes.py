"""How a closed-loop route ends, and the progress bookkeeping that decides it.

Outcomes (checked every 20 Hz control tick, in this order):

- ``collision``: the footprint overlaps a person, a car, a building, a pole or
  another obstacle (:mod:`.collision`);
- ``left_walkable``: the robot's centre is off the walkable ground;
- ``reached``: within ``GOAL_RADIUS_M`` of the goal;
- ``stalled``: no ``PROGRESS_M`` of progress along the route for ``STALL_S``;
- ``time_out``: the route's time limit (``time_limit_s``) has passed.

A short route ends at its first event. A long route treats a collision, a
departure from the walkable area or a stall as an *intervention*: the robot is
put back on the nearest pose of the route's safe path that is clear
of people, and goes on; it ends when it reaches the goal or times out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mimic_core.curation.route_goals import WAYPOINT_REACHED_M
from mimic_core.eval.closed_loop.safe_path import SafePath

GOAL_RADIUS_M = WAYPOINT_REACHED_M
STALL_S = 10.0
PROGRESS_M = 0.5
OUTCOMES = ("reached", "collision", "left_walkable", "stalled", "time_out")
INTERVENTION_CAUSES = ("collision", "left_walkable", "stalled")


def time_limit_s(length_m: float, nominal_speed: float) -> float:
    """Twice the time at the nominal speed, plus 20 s."""
    return 20.0 + 2.0 * length_m / nominal_speed


@dataclass
class Progress:
    """The robot's progress along a route: route arc length of its nearest safe-path point.

    ``index`` is searched near the last one (so a route that passes near
    itself does not jump); ``best_s`` and ``best_t`` are the furthest progress
    and when it was last improved by ``PROGRESS_M``.
    """

    path: SafePath
    index: int = 0
    best_s: float = 0.0
    best_t: float = 0.0
    passed: set = field(default_factory=set)

    @property
    def s(self) -> float:
        return float(self.path.s[self.index])

    def update(self, x: float, y: float, t_s: float) -> None:
        self.index = self.path.project(x, y, self.index)
        if self.s > self.best_s + PROGRESS_M:
            self.best_s, self.best_t = self.s, t_s

    def stalled(self, t_s: float) -> bool:
        return t_s - self.best_t >= STALL_S

    def restart_clock(self, t_s: float) -> None:
        """After an intervention: progress is measured afresh from here."""
        self.best_s, self.best_t = max(self.best_s, self.s), t_s


__all__ = ["GOAL_RADIUS_M", "INTERVENTION_CAUSES", "OUTCOMES", "PROGRESS_M", "Progress", "STALL_S", "time_limit_s"]
