"""Pedestrians keep clear of the recorded robot: :func:`keep_clear`.

The scripted pedestrians of :mod:`mimic_core.sim.world` walk their paths as
functions of time and know nothing of the robot; the driver yields to them and
sidesteps, but a person overtaking it from behind or meeting it where the
sidewalk leaves no room walked straight through it (the true view was then
from inside a body). Real people step aside. Once a log's drive is known,
every pedestrian that would come within ``clearance`` metres of the robot's
centre gets a smooth sidestep (a :class:`~mimic_core.sim.scene.Pedestrian`
detour) perpendicular to where it walks (a standing person: to the robot's
heading), away from the robot, large enough to keep the clearance, eased in
and out at a walking person's lateral pace. The detours are part of the scene,
so re-rendering from any pose at any time (the audit, recovery samples) sees
the same people. The drive is not re-run: the robot slowed and sidestepped for
the people on their paths, and they step aside as well, as both do on a real
sidewalk.

Recorded logs only: in the closed-loop simulator the robot's path is the
policy's, unknown in advance, and a pedestrian on the path is the test of
whether the policy avoids a person; people who dodged whatever the robot does
would hide exactly the collisions it is there to count.
"""

from __future__ import annotations

import math

import numpy as np

from mimic_core.sim.driver import SimulatedDrive
from mimic_core.sim.scene import Pedestrian, Scene

PED_CLEARANCE_M = 1.2
"""Closest a pedestrian's centre comes to the recorded robot's centre (m): the robot's half length
(0.35), a person's half width (0.25) and about 0.6 m of personal space between them."""
LATERAL_SPEED_MPS = 0.7
"""Peak sideways speed of a sidestep (m/s); sets how early a person starts to step aside."""
MIN_RAMP_S = 1.0
"""Shortest easing in or out of a sidestep (s)."""
MERGE_S = 2.0
"""Close encounters less than this apart (s) are one sidestep (a person does not step back in between)."""
_MARGIN_M = 0.03
_MAX_ROUNDS = 8


def _smooth(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def path_positions(p: Pedestrian, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :meth:`Pedestrian.path_state`: (positions (N, 2) m, headings (N,) rad) at times (N,) s."""
    t_s = np.asarray(t_s, np.float64)
    L = p.length
    if L < 1e-6:
        return np.repeat(p.path[:1], len(t_s), 0), np.zeros(len(t_s))
    s = np.mod(p.phase + p.speed * t_s, 2.0 * L)
    back = s > L
    s = np.where(back, 2.0 * L - s, s)
    xy = np.column_stack([np.interp(s, p._cum, p.path[:, 0]), np.interp(s, p._cum, p.path[:, 1])])
    i = np.clip(np.searchsorted(p._cum, s, side="right") - 1, 0, len(p._cum) - 2)
    d = p.path[i + 1] - p.path[i]
    d = np.where(back[:, None], -d, d)
    return xy, np.arctan2(d[:, 1], d[:, 0])


def offsets(p: Pedestrian, t_s: np.ndarray) -> np.ndarray:
    """Vectorised :meth:`Pedestrian.offset`: (N, 2) metres at times (N,) s."""
    t_s = np.asarray(t_s, np.float64)
    out = np.zeros((len(t_s), 2))
    for t0, t1, ramp, ox, oy in p.detours:
        w = np.minimum(_smooth((t_s - (t0 - ramp)) / ramp), _smooth(((t1 + ramp) - t_s) / ramp))
        out += w[:, None] * (ox, oy)
    return out


def _runs(mask: np.ndarray, merge: int) -> list[tuple[int, int]]:
    """[start, end) runs of True in ``mask``, runs less than ``merge`` samples apart joined."""
    idx = np.flatnonzero(mask)
    if not idx.size:
        return []
    runs = [[int(idx[0]), int(idx[0]) + 1]]
    for i in idx[1:]:
        if i - runs[-1][1] < merge:
            runs[-1][1] = int(i) + 1
        else:
            runs.append([int(i), int(i) + 1])
    return [tuple(r) for r in runs]


def _sidestep(
    p: Pedestrian, t_s: np.ndarray, robot: np.ndarray, robot_yaw: np.ndarray, a: int, b: int, clearance: float
) -> list[float]:
    """One detour [t0, t1, ramp, dx, dy] that keeps ``p`` ``clearance`` m from the robot over samples [a, b)."""
    xy, heading = path_positions(p, t_s[a:b])
    pos = xy + offsets(p, t_s[a:b])
    q = robot[a:b] - pos  # ped -> robot
    j = int(np.argmin(np.hypot(q[:, 0], q[:, 1])))
    ang = heading[j] if p.speed > 0 and p.length > 1e-6 else robot_yaw[a + j]
    n = np.array([-math.sin(ang), math.cos(ang)])
    side = q @ n
    lean = float(np.mean(side)) if abs(float(np.mean(side))) > 1e-6 else float(side[j])
    n = -n if lean > 0 else n  # step away from the side the robot passes on
    along = q @ n  # the robot's position along the step direction (<= 0 mostly)
    across2 = np.maximum(np.sum(q * q, 1) - along * along, 0.0)
    c = clearance + _MARGIN_M
    need = np.where(across2 < c * c, along + np.sqrt(np.maximum(c * c - across2, 0.0)), 0.0)
    d = max(float(need.max()), 0.05)
    ramp = max(MIN_RAMP_S, 1.5 * d / LATERAL_SPEED_MPS)  # smoothstep's peak slope is 1.5 / ramp
    return [float(t_s[a]), float(t_s[b - 1]), ramp, float(d * n[0]), float(d * n[1])]


def keep_clear(scene: Scene, traj: SimulatedDrive, clearance: float = PED_CLEARANCE_M) -> int:
    """Give every pedestrian of ``scene`` (in place) the detours that keep it ``clearance`` m from the
    robot's centre at every frame of ``traj``; returns the number of detours added.

    Rounds of: find the frames still too close, step aside over each encounter (the easing of one
    sidestep can bring a person nearer elsewhere; the next round sees that). Deterministic.
    """
    t_s = (np.asarray(traj.t_ns, np.int64) - int(scene.t0_ns)) * 1e-9
    robot = np.column_stack([traj.x, traj.y])
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.05
    merge = max(int(round(MERGE_S / dt)), 1)
    added = 0
    for p in scene.pedestrians:
        for _ in range(_MAX_ROUNDS):
            xy, _ = path_positions(p, t_s)
            dist = np.hypot(*(xy + offsets(p, t_s) - robot).T)
            runs = _runs(dist < clearance, merge)
            if not runs:
                break
            new = [_sidestep(p, t_s, robot, traj.yaw, a, b, clearance) for a, b in runs]
            p.detours = p.detours + new
            added += len(new)
    return added


def closest_approach(scene: Scene, traj: SimulatedDrive) -> np.ndarray:
    """(Np,) the smallest distance (m) between each pedestrian's centre and the robot's over ``traj``."""
    t_s = (np.asarray(traj.t_ns, np.int64) - int(scene.t0_ns)) * 1e-9
    robot = np.column_stack([traj.x, traj.y])
    out = []
    for p in scene.pedestrians:
        xy, _ = path_positions(p, t_s)
        out.append(float(np.min(np.hypot(*(xy + offsets(p, t_s) - robot).T))) if len(t_s) else math.inf)
    return np.array(out)


__all__ = ["LATERAL_SPEED_MPS", "PED_CLEARANCE_M", "closest_approach", "keep_clear", "offsets", "path_positions"]
