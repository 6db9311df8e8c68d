"""The simulated robot: a unicycle at 20 Hz with a sidewalk robot's limits, and a pure-pursuit controller.

Every policy step (5 Hz) hands the controller a plan: a trajectory (T, 3)
``[x, y, psi]`` at 0.2 s steps in the ego frame of the pose the robot had at
that step. Between steps the controller tracks it at 20 Hz:

- speed: the plan's own speed at the time elapsed since it was made, its mean
  over the next ``SPEED_WINDOW_S`` (so a plan that stops, stops the robot);
- steering: pure pursuit to the plan point ``lookahead`` metres further
  along the plan than the robot's nearest point (``0.5 + 0.6 v``, 0.6-2 m),
  curvature ``2 sin(alpha) / d``; a target behind the robot (``|alpha| > pi/2``)
  turns it in place.

The unicycle then moves with speed in [0, ``V_MAX``] (no reversing), yaw rate
within ``+-W_MAX``, and acceleration limits on both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CONTROL_HZ = 20
CONTROL_DT = 1.0 / CONTROL_HZ
V_MAX = 1.6  # m/s
A_MAX = 1.0  # m/s^2 speeding up
D_MAX = 2.0  # m/s^2 braking
W_MAX = 1.2  # rad/s
W_ACC = 4.0  # rad/s^2
PLAN_DT = 0.2
SPEED_WINDOW_S = 0.6


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class RobotState:
    """True state of the robot: pose in the world (m, rad) and forward speed / yaw rate (m/s, rad/s)."""

    x: float
    y: float
    yaw: float
    v: float = 0.0
    w: float = 0.0

    def ego(self) -> np.ndarray:
        """(5,) ``[v, w, x, y, yaw]``: the ego state the policy reads."""
        return np.array([self.v, self.w, self.x, self.y, self.yaw], np.float64)


def step_unicycle(st: RobotState, v_cmd: float, w_cmd: float, dt: float = CONTROL_DT) -> RobotState:
    """One control tick: rate-limited speed and yaw rate, then the pose (midpoint heading)."""
    v_cmd = float(np.clip(v_cmd, 0.0, V_MAX))
    w_cmd = float(np.clip(w_cmd, -W_MAX, W_MAX))
    v = st.v + float(np.clip(v_cmd - st.v, -D_MAX * dt, A_MAX * dt))
    w = st.w + float(np.clip(w_cmd - st.w, -W_ACC * dt, W_ACC * dt))
    yaw_mid = st.yaw + 0.5 * w * dt
    return RobotState(
        x=st.x + v * math.cos(yaw_mid) * dt, y=st.y + v * math.sin(yaw_mid) * dt, yaw=wrap(st.yaw + w * dt), v=v, w=w
    )


class PurePursuit:
    """Tracks one plan at a time (see the module docstring)."""

    def __init__(self):
        self.world = np.zeros((1, 2))  # plan points in the world, the plan's origin first
        self.cum = np.zeros(1)  # their arc length
        self.times = np.zeros(1)  # and their times after the plan was made
        self.age = 0.0

    def set_plan(self, traj_ego: np.ndarray, pose: RobotState) -> None:
        """A new plan (T, 3) in the ego frame of ``pose`` (where the robot was when it was made)."""
        traj = np.asarray(traj_ego, np.float64).reshape(-1, 3)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        wx = pose.x + c * traj[:, 0] - s * traj[:, 1]
        wy = pose.y + s * traj[:, 0] + c * traj[:, 1]
        self.world = np.concatenate([[[pose.x, pose.y]], np.stack([wx, wy], 1)])
        self.cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.world, axis=0), axis=1))])
        self.times = PLAN_DT * np.arange(len(self.world))
        self.age = 0.0

    def command(self, st: RobotState) -> tuple[float, float]:
        """(v_cmd m/s, w_cmd rad/s) for this tick; advances the plan's clock by one tick."""
        t0, t1 = self.age, self.age + SPEED_WINDOW_S
        self.age += CONTROL_DT
        v_ref = (np.interp(t1, self.times, self.cum) - np.interp(t0, self.times, self.cum)) / SPEED_WINDOW_S
        if self.cum[-1] < 0.05 or v_ref < 0.02:
            return 0.0, 0.0
        s_near = self._nearest_s(st.x, st.y)
        look = float(np.clip(0.5 + 0.6 * max(st.v, v_ref), 0.6, 2.0))
        tx, ty = self._point_at(s_near + look)
        dx, dy = tx - st.x, ty - st.y
        d = math.hypot(dx, dy)
        if d < 1e-3:
            return 0.0, 0.0
        alpha = wrap(math.atan2(dy, dx) - st.yaw)
        if abs(alpha) > math.pi / 2:
            return 0.0, math.copysign(W_MAX, alpha)
        v_cmd = v_ref * max(math.cos(alpha), 0.3)  # slow down while the heading is far off
        return v_cmd, max(v_cmd, st.v) * 2.0 * math.sin(alpha) / d

    def _nearest_s(self, x: float, y: float) -> float:
        a, b = self.world[:-1], self.world[1:]
        ab = b - a
        L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
        u = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / L2, 0.0, 1.0)
        q = a + ab * u[:, None]
        i = int(np.argmin(np.sum((q - (x, y)) ** 2, axis=1)))
        return float(self.cum[i] + u[i] * math.sqrt(L2[i]))

    def _point_at(self, s: float) -> tuple[float, float]:
        if s <= self.cum[-1]:
            return float(np.interp(s, self.cum, self.world[:, 0])), float(np.interp(s, self.cum, self.world[:, 1]))
        return float(self.world[-1, 0]), float(self.world[-1, 1])  # past the end: aim at the plan's end


__all__ = [
    "A_MAX",
    "CONTROL_DT",
    "CONTROL_HZ",
    "D_MAX",
    "PurePursuit",
    "RobotState",
    "V_MAX",
    "W_ACC",
    "W_MAX",
    "step_unicycle",
    "wrap",
]
