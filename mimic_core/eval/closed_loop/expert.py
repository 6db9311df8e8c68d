"""A privileged expert for the closed loop: what a careful driver who knows the route and sees every
person would do from any state (:class:`ExpertDriver`).

It labels the policy's own closed-loop states for "online corrections"
(DAgger-style relabelling, :mod:`.online`): from the robot's actual pose and
motion, the expert drives the simulated unicycle for the label's 8 s with the
closed loop's own pure-pursuit controller, re-planning at 5 Hz:

- *where*: the route's safe path ahead of the robot's nearest point on it (so a
  robot that drifted is led back to it at the pace the controller steers, and
  round the obstacles the safe path avoids), stopping at the goal;
- *how fast*: ``NOMINAL_SPEED``, capped for people: anyone who is, or within
  the next ``LOOK_AHEAD_S`` will be, within ``CORRIDOR_M`` of the path ahead,
  where the robot would be by then, makes the expert slow down to stop
  ``STOP_SHORT_M`` before that point of the path (the simulator's own driver
  yields the same way, :mod:`mimic_core.sim.driver`); someone who would walk
  into the robot's side (nearer than ``BODY_M``) is not stopped for: the robot
  goes on, out of their way.

The label is the rollout's 5 Hz poses in the ego frame of the starting pose:
dynamically feasible for the robot, and what the controller would make of it
reproduces the expert.

What the expert knows of the people (``foresight``):

- ``"truth"`` (the default): their true future positions, read from the
  scene. No camera gives these: a person walking along the yard side who will
  turn across the path in two seconds is stopped for before they turn, so the
  label's decision to yield is not a function of anything the policy can see.
- ``"observed"``: only where each person is and how they move now (their
  positions now and ``OBSERVE_DT`` earlier, as two consecutive camera frames
  show them), extrapolated both ways: going on at that velocity, and turning
  back (people who cross a sidewalk come back across it). Someone already
  close ahead of a robot that is (nearly) standing is stopped for too: it
  cannot get out of their way by going on. The decision to yield then depends
  only on what the robot could have seen; the label still drives on into the
  true future, so where people really go later shapes the rest of it.

Both are privileged (they read the people's positions from the scene, not from
pixels).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.eval.closed_loop.pedestrians import NOMINAL_SPEED
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.vehicle import PLAN_DT, PurePursuit, RobotState, step_unicycle

#: future steps of a label (5 Hz, 8 s: the policy's horizon)
LABEL_STEPS = 40
#: the people check looks this far ahead (s), at these steps
LOOK_AHEAD_S = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
#: a person whose centre is nearer the path than this (m) is in the way: half the footprint's width
#: (0.25) + the person's radius (0.25) + 0.15 m to spare; people walking at the side of the sidewalk
#: (0.8 m off the centre line) are passed
CORRIDOR_M = 0.65
#: the expert stops this far (m, along the path) before where someone is in the way
STOP_SHORT_M = 1.3
#: someone who will be in the way nearer than this (m along the path: the footprint's front half, 0.35,
#: + a person's radius + 0.1) would walk into the robot's side: stopping would not help, going on does
BODY_M = 0.7
#: deceleration of the speed cap with the distance left (1/s): v = gain * (gap - STOP_SHORT_M)
YIELD_GAIN = 0.45
#: the path ahead searched for people (m beyond what the robot covers by then)
REACH_M = 2.0
#: a label "yields" when the expert slows for someone within this long of its start (s)
YIELD_WITHIN_S = 2.0
_TICKS = round(PLAN_DT * 20)
#: what the expert may know of the people (see the module docstring)
FORESIGHTS = ("truth", "observed")
#: observed foresight: a person's velocity is their motion over this long (s): one 5 Hz policy step
OBSERVE_DT = 0.2
#: observed foresight: each person's extrapolations, as multiples of their velocity (on, and turning back)
OBSERVE_HYPOTHESES = (1.0, -1.0)
#: observed foresight: below this speed (m/s) the robot cannot get out of someone's way by going on, so
#: anyone in the way further ahead than SLOW_BODY_M (the footprint's front) is stopped for
SLOW_V = 0.3
SLOW_BODY_M = 0.3


class ExpertDriver:
    """The privileged expert on one route (see the module docstring)."""

    def __init__(self, route: Route, speed: float = NOMINAL_SPEED, foresight: str = "truth"):
        if foresight not in FORESIGHTS:
            raise ConfigError(f"expert: foresight must be one of {', '.join(FORESIGHTS)}, got {foresight!r}")
        self.route = route
        self.speed = float(speed)
        self.foresight = foresight
        self.path = route.path
        self.last_cap = self.speed
        self.last_yield = False

    def _people_ahead(self, t_ns: int) -> Callable[[float], np.ndarray]:
        """People's (x, y) the expert reckons with ``tau`` s after ``t_ns``: (P, 2) for the truth, (H P, 2)
        for the observed foresight's extrapolations."""
        scene = self.route.scene
        if self.foresight == "truth":
            return lambda tau: scene.pedestrian_states(int(t_ns) + int(tau * 1e9))[:, :2]
        now = scene.pedestrian_states(int(t_ns))[:, :2]
        vel = (now - scene.pedestrian_states(int(t_ns) - int(OBSERVE_DT * 1e9))[:, :2]) / OBSERVE_DT
        return lambda tau: np.concatenate([now + h * tau * vel for h in OBSERVE_HYPOTHESES])

    def speed_cap(self, s: float, t_ns: int, v: float | None = None) -> float:
        """m/s the expert allows itself at route arc length ``s`` (m) at ``t_ns`` with the robot at ``v``
        m/s (None: moving): the nominal speed, or less where someone is or will be in the way ahead."""
        scene = self.route.scene
        if not scene.pedestrians:
            return self.speed
        path = self.path
        lo = int(np.searchsorted(path.s, s))
        cap = self.speed
        people_at = self._people_ahead(t_ns)
        # nearer than this along the path, someone in the way walks into the robot's side: going on helps,
        # unless (observed foresight) the robot is too slow to get away
        slow = self.foresight == "observed" and v is not None and v < SLOW_V
        body = SLOW_BODY_M if slow else BODY_M
        for tau in LOOK_AHEAD_S:
            reach = s + self.speed * tau + REACH_M
            hi = int(np.searchsorted(path.s, reach))
            if hi <= lo:
                continue
            pts = path.xy[lo:hi]
            peds = people_at(tau)
            d2 = np.sum((peds[:, None, :] - pts[None, :, :]) ** 2, axis=-1)  # (P, n)
            near = np.argmin(d2, axis=1)
            gaps = path.s[lo + near] - s
            inside = (d2[np.arange(len(peds)), near] < CORRIDOR_M**2) & (gaps >= body)
            if not inside.any():
                continue
            gap = float(gaps[inside].min())
            cap = min(cap, max(0.0, YIELD_GAIN * (gap - STOP_SHORT_M)))
        return cap

    def plan(self, st: RobotState, t_ns: int, near: int | None = None) -> tuple[np.ndarray, int]:
        """One 5 Hz plan (LABEL_STEPS, 3) in the ego frame of ``st``: the safe path ahead of the robot's
        nearest point at the speed cap, as the oracle plans; and that nearest point's index. The cap is
        kept in ``last_cap``."""
        i = self.path.project(st.x, st.y, near)
        s0 = float(self.path.s[i])
        v = self.last_cap = self.speed_cap(s0, t_ns, st.v)
        return self.path.plan_ahead(st.x, st.y, st.yaw, s0, v, LABEL_STEPS, PLAN_DT), i

    def label(self, st: RobotState, t_ns: int, near: int | None = None) -> np.ndarray:
        """(LABEL_STEPS, 3) float32 ``[x, y, psi]``: the expert's drive from ``st`` at ``t_ns``, its pose
        every 0.2 s in the ego frame of ``st`` (see the module docstring). ``last_yield`` then says whether
        it slowed for someone in its first ``YIELD_WITHIN_S``."""
        self.last_yield = False
        controller = PurePursuit()
        cur = RobotState(st.x, st.y, st.yaw, st.v, st.w)
        out = np.zeros((LABEL_STEPS, 3), np.float64)
        t = int(t_ns)
        step_ns = int(round(PLAN_DT * 1e9))
        for k in range(LABEL_STEPS):
            plan, near = self.plan(cur, t, near)
            if k * PLAN_DT < YIELD_WITHIN_S and self.last_cap < self.speed:
                self.last_yield = True
            controller.set_plan(plan, cur)
            for _ in range(_TICKS):
                cur = step_unicycle(cur, *controller.command(cur))
            t += step_ns
            out[k] = (cur.x, cur.y, cur.yaw)
        c, sn = math.cos(st.yaw), math.sin(st.yaw)
        dx, dy = out[:, 0] - st.x, out[:, 1] - st.y
        psi = (out[:, 2] - st.yaw + math.pi) % (2 * math.pi) - math.pi
        return np.stack([c * dx + sn * dy, -sn * dx + c * dy, psi], -1).astype(np.float32)


__all__ = ["CORRIDOR_M", "FORESIGHTS", "LABEL_STEPS", "ExpertDriver", "STOP_SHORT_M"]
